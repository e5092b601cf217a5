//! Text from the daemon made safe for a terminal: no control character from a reply
//! reaches it raw (an escape sequence could rewrite the screen or spoof a line).

use std::borrow::Cow;
use std::fmt::Write as _;

/// `text` with every control character (C0, DEL, C1) written as an escape: `\x1b`,
/// `\x0a`, `\u{9b}`.
pub fn printable(text: &str) -> Cow<'_, str> {
    escape(text, |c, out| {
        // Writing to a String cannot fail.
        let _ = if u32::from(c) < 0x80 {
            write!(out, "\\x{:02x}", u32::from(c))
        } else {
            write!(out, "\\u{{{:x}}}", u32::from(c))
        };
    })
}

/// A JSON line with no raw control character and the same meaning: tab, carriage
/// return and newline (JSON whitespace, raw only outside strings) become spaces, the
/// others (raw only inside strings: DEL, C1) become `\u00XX` escapes.
pub fn printable_json(line: &str) -> Cow<'_, str> {
    escape(line, |c, out| {
        if matches!(c, '\t' | '\r' | '\n') {
            out.push(' ');
        } else {
            let _ = write!(out, "\\u{:04x}", u32::from(c));
        }
    })
}

fn escape(text: &str, mut write: impl FnMut(char, &mut String)) -> Cow<'_, str> {
    if !text.chars().any(char::is_control) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len() + 8);
    for c in text.chars() {
        if c.is_control() {
            write(c, &mut out);
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_and_the_rest_kept() {
        assert!(matches!(printable("state ok, 20 °C"), Cow::Borrowed(_)));
        assert_eq!(
            printable("\u{1b}[2Jfault\nstate: running\r\u{7f}\u{9b}31m"),
            "\\x1b[2Jfault\\x0astate: running\\x0d\\x7f\\u{9b}31m"
        );
    }

    #[test]
    fn a_json_line_stays_the_same_json() {
        let line = "{\"ok\":false,\t\"error\":\"a\u{7f}b\u{9b}c\"}\r";
        let safe = printable_json(line);
        assert!(!safe.chars().any(char::is_control), "{safe}");
        let before: serde_json::Value = serde_json::from_str(line).unwrap();
        let after: serde_json::Value = serde_json::from_str(&safe).unwrap();
        assert_eq!(before, after);
    }
}
