//! Where a key is written in a configuration file: the line and column an error points at.

use toml_edit::{Document, Item};

/// 1-based line and column of byte offset `offset` in `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |nl| before.len() - nl - 1)
        + 1;
    (line, col)
}

/// Where `[section] key` (key possibly dotted, e.g. `smc.K`) is written in `text`: the
/// value's position if present, else its table header's, else unknown. The protocol's
/// keys (`bus.ids.sensor`) are looked up where the file writes them, under
/// `[bus.protocol]`.
pub(crate) fn locate(text: &str, section: &str, key: &str) -> Option<(usize, usize)> {
    let doc = Document::parse(text).ok()?;
    let item = doc.as_table().get(section)?;
    let key = match (section, key.strip_prefix("bus.")) {
        ("bus", Some(rest)) => format!("protocol.{rest}"),
        _ => key.to_owned(),
    };
    descend(item, &key).map(|offset| line_col(text, offset))
}

/// Where `key` of `[joint.<section>]` of the `index`-th (0-based) `[[joint]]` table is
/// written in `text` (`section` `joint`: a key of the joint table itself): the value's
/// position if present, else the nearest table header's on the way there, else the
/// `[[joint]]` header's.
pub(crate) fn locate_joint(
    text: &str,
    index: usize,
    section: &str,
    key: &str,
) -> Option<(usize, usize)> {
    let doc = Document::parse(text).ok()?;
    let joint = doc
        .as_table()
        .get("joint")?
        .as_array_of_tables()?
        .get(index)?;
    let header = joint.span().map(|s| s.start);
    let found = if section == "joint" {
        key.split('.')
            .next()
            .and_then(|first| joint.get(first))
            .and_then(|item| descend(item, key.split_once('.').map_or("", |(_, r)| r)))
    } else {
        joint.get(section).and_then(|item| descend(item, key))
    };
    found.or(header).map(|offset| line_col(text, offset))
}

/// The name of the `[[joint]]` table (or one of its `[joint.*]` tables) that byte
/// `offset` of `text` is in, if any (`#n` for a table without a string `name`).
pub(crate) fn joint_at(text: &str, offset: usize) -> Option<String> {
    let doc = Document::parse(text).ok()?;
    // The header before `offset` nearest to it decides: a joint's, or another table's.
    let mut nearest: Option<(usize, Option<String>)> = None;
    let mut consider = |start: Option<usize>, joint: Option<String>| {
        if let Some(start) = start.filter(|&s| s <= offset)
            && nearest.as_ref().is_none_or(|(best, _)| start > *best)
        {
            nearest = Some((start, joint));
        }
    };
    for (key, item) in doc.as_table().iter() {
        match item.as_array_of_tables().filter(|_| key == "joint") {
            Some(joints) => {
                for (i, joint) in joints.iter().enumerate() {
                    let name = joint.get("name").and_then(|n| n.as_str());
                    let name = name.map_or_else(|| format!("#{}", i + 1), str::to_owned);
                    consider(joint.span().map(|s| s.start), Some(name));
                }
            }
            None => consider(item.span().map(|s| s.start), None),
        }
    }
    nearest.and_then(|(_, joint)| joint)
}

/// The offset of the dotted `key` inside `item` (empty: `item` itself), or of the
/// deepest item with a position on the way.
fn descend(mut item: &Item, key: &str) -> Option<usize> {
    let mut best = item.span();
    for part in key.split('.').filter(|p| !p.is_empty()) {
        match item.get(part) {
            Some(next) => {
                item = next;
                best = item.span().or(best);
            }
            None => break,
        }
    }
    best.map(|s| s.start)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "[plant]\nJ = 1.0\n\n[bus.protocol.ids]\nsensor = 0x110\n\n\
                        [[joint]]\nname = \"left\"\n\n[[joint]]\nname = \"right\"\nnode_id = 2\n\
                        [joint.controller.smc]\nK = 3.0\n[joint.sim]\nplant_file = \"p.toml\"\n";

    #[test]
    fn top_level_keys_and_the_protocols_keys_are_found() {
        assert_eq!(locate(TEXT, "plant", "J"), Some((2, 5)));
        assert_eq!(locate(TEXT, "plant", "B"), Some((1, 1)));
        assert_eq!(locate(TEXT, "bus", "bus.ids.sensor").map(|l| l.0), Some(5));
        assert_eq!(locate(TEXT, "limits", "current_max_a"), None);
    }

    #[test]
    fn a_key_of_the_second_joint_is_found_in_its_table() {
        assert_eq!(locate_joint(TEXT, 1, "joint", "node_id"), Some((12, 11)));
        assert_eq!(locate_joint(TEXT, 0, "joint", "name").map(|l| l.0), Some(8));
        assert_eq!(
            locate_joint(TEXT, 1, "controller", "smc.K").map(|l| l.0),
            Some(14)
        );
        // Not written: the nearest header, else the joint's own.
        assert_eq!(
            locate_joint(TEXT, 1, "controller", "smc.phi").map(|l| l.0),
            Some(13)
        );
        assert_eq!(
            locate_joint(TEXT, 0, "limits", "current_max_a").map(|l| l.0),
            Some(7)
        );
        assert_eq!(locate_joint(TEXT, 1, "joint", "sim").map(|l| l.0), Some(15));
        assert_eq!(
            locate_joint(TEXT, 1, "sim", "plant_file").map(|l| l.0),
            Some(16)
        );
        assert_eq!(locate_joint(TEXT, 2, "joint", "name"), None);
    }

    #[test]
    fn an_offset_inside_a_joints_tables_names_the_joint() {
        let at = |line: &str| joint_at(TEXT, TEXT.find(line).unwrap());
        assert_eq!(at("J = 1.0"), None);
        assert_eq!(at("sensor = 0x110"), None);
        assert_eq!(at("name = \"left\""), Some("left".into()));
        assert_eq!(at("K = 3.0"), Some("right".into()));
        assert_eq!(at("plant_file"), Some("right".into()));
        let after = format!("{TEXT}[plant]\nB = 2.0\n");
        assert_eq!(joint_at(&after, after.find("B = 2.0").unwrap()), None);
        let unnamed = "[[joint]]\nnode_id = 1\n";
        assert_eq!(joint_at(unnamed, 12), Some("#1".into()));
    }
}
