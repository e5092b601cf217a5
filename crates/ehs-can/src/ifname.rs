use core::fmt;

/// Longest Linux interface name in bytes (`IFNAMSIZ` minus the NUL).
const MAX_LEN: usize = 15;

/// A network interface name stored inline (`Copy`, no heap), so that
/// per-cycle errors can name their interface without allocating.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct IfName {
    bytes: [u8; MAX_LEN],
    len: u8,
}

impl IfName {
    /// Validates `name` as Linux does: 1 to 15 bytes, not `.` or `..`, and no
    /// `/`, `:`, whitespace or NUL.
    pub fn new(name: &str) -> Option<Self> {
        let valid = !name.is_empty()
            && name.len() <= MAX_LEN
            && name != "."
            && name != ".."
            && !name
                .chars()
                .any(|c| c == '/' || c == ':' || c == '\0' || c.is_whitespace());
        if !valid {
            return None;
        }
        let mut bytes = [0; MAX_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Some(Self {
            bytes,
            len: name.len() as u8,
        })
    }

    /// A fixed name known to be valid (an ASCII literal of at most 15 bytes;
    /// longer names are cut).
    pub(crate) const fn fixed(name: &str) -> Self {
        let mut bytes = [0; MAX_LEN];
        let mut len = 0;
        while len < name.len() && len < MAX_LEN {
            bytes[len] = name.as_bytes()[len];
            len += 1;
        }
        Self {
            bytes,
            len: len as u8,
        }
    }

    /// The name as a string slice.
    pub fn as_str(&self) -> &str {
        // Only ever built from a `&str`, so this is valid UTF-8.
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("?")
    }
}

impl fmt::Display for IfName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for IfName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

#[cfg(test)]
mod tests {
    use super::IfName;

    #[test]
    fn accepts_linux_names() {
        for name in ["vcan0", "can1", "a", "fifteen-chars-x"] {
            let ifname = IfName::new(name).expect("valid name");
            assert_eq!(ifname, IfName::fixed(name));
            assert_eq!(ifname.as_str(), name);
            assert_eq!(ifname.to_string(), name);
        }
    }

    #[test]
    fn rejects_what_linux_rejects() {
        for name in [
            "",
            ".",
            "..",
            "sixteen-chars-xx",
            "a/b",
            "a:b",
            "a b",
            "a\tb",
            "a\0",
        ] {
            assert_eq!(IfName::new(name), None, "{name:?}");
        }
    }
}
