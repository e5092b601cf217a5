//! Writing the identified config: the input config's text (or the built-in nominal
//! `[plant]`) with the identified keys replaced and commented, every other key, comment
//! and section as it was; checked with `ehs_config::Config::parse` before it is written.

use std::path::Path;

use anyhow::{Context, Result, bail};
use ehs_model::PlantParams;
use serde::Serialize;
use toml_edit::{DocumentMut, Item, Value};

use super::update::Update;

/// The built-in nominal set as a `[plant]` table.
#[derive(Serialize)]
struct PlantOnly<'a> {
    plant: &'a PlantParams,
}

/// The text of the config to start from: the input file's, or the nominal `[plant]`.
pub fn base_text(config: Option<&Path>, plant: &PlantParams) -> Result<String> {
    match config {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))
        }
        None => Ok(format!(
            "# The built-in nominal set (as config/ehsd.toml); every other section takes its \
             defaults.\n{}",
            toml::to_string(&PlantOnly { plant }).context("cannot write the nominal [plant]")?
        )),
    }
}

/// `text` with the keys of `update` written into `[plant]`, each with its comment, and
/// `header` (comment lines) on top.
pub fn render(text: &str, origin: &Path, update: &Update, header: &[String]) -> Result<String> {
    let mut doc: DocumentMut = text
        .parse()
        .with_context(|| format!("{}: not TOML", origin.display()))?;
    let item = doc.entry("plant").or_insert(toml_edit::table());
    if let Some(inline) = item.as_inline_table_mut() {
        let table = std::mem::take(inline).into_table();
        *item = Item::Table(table);
    }
    let Some(table) = item.as_table_mut() else {
        bail!("{}: [plant] is not a table", origin.display());
    };
    for c in &update.changes {
        let mut v = toml_value(c.new);
        v.decor_mut().set_prefix(" ");
        v.decor_mut()
            .set_suffix(format!("  # identified (was {:e}): {}", c.old, c.note));
        table.insert(c.key, Item::Value(v));
    }
    let mut out: String = header.iter().map(|l| format!("# {l}\n")).collect();
    out.push('\n');
    out.push_str(&doc.to_string());
    Ok(out)
}

/// A float as TOML, in exponent form where plain digits would be long.
fn toml_value(x: f64) -> Value {
    let text = if x != 0.0 && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x:?}")
    };
    text.parse().unwrap_or_else(|_| Value::from(x))
}

/// Checks that `text` loads and validates as a config, then writes it to `path`
/// (through a temporary file beside it, so a failed write leaves no half file).
pub fn write(path: &Path, text: &str) -> Result<()> {
    ehs_config::Config::parse(text, path)
        .map_err(|e| anyhow::anyhow!("the identified config would not load: {e}"))?;
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// `secs` since the Unix epoch as an RFC 3339 UTC date and time.
pub fn utc_date_time(secs: u64) -> String {
    let at = std::time::UNIX_EPOCH + std::time::Duration::from_secs(secs);
    humantime::format_rfc3339_seconds(at).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::update::Change;

    fn update() -> Update {
        let plant = PlantParams {
            J: 1.2,
            ..PlantParams::default()
        };
        Update {
            plant,
            dead_time_fractional_s: 0.0,
            changes: vec![Change {
                key: "J",
                old: 1.0,
                new: 1.2,
                note: "A1R/J".into(),
            }],
            warnings: Vec::new(),
        }
    }

    #[test]
    fn keeps_other_sections_and_comments_and_replaces_the_key() {
        let text = "# mine\n[plant]\nJ = 1.0 # old\nB = 6.0\n\n[controller]\nkind = \"smc\"\n";
        let out = render(text, Path::new("in.toml"), &update(), &["header".into()]).unwrap();
        assert!(out.starts_with("# header\n"), "{out}");
        assert!(
            out.contains("# mine") && out.contains("B = 6.0") && out.contains("kind = \"smc\"")
        );
        assert!(
            out.contains("J = 1.2  # identified (was 1e0): A1R/J"),
            "{out}"
        );
        let c = ehs_config::Config::parse(&out, Path::new("out.toml")).unwrap();
        assert_eq!((c.plant.J, c.plant.B), (1.2, 6.0));
    }

    #[test]
    fn the_nominal_base_is_complete_and_inline_tables_become_tables() {
        let text = base_text(None, &PlantParams::default()).unwrap();
        let out = render(&text, Path::new("-"), &update(), &[]).unwrap();
        let c = ehs_config::Config::parse(&out, Path::new("out.toml")).unwrap();
        assert_eq!(c.plant, update().plant);
        let out = render("plant = { J = 2.0 }\n", Path::new("-"), &update(), &[]).unwrap();
        assert!(
            ehs_config::Config::parse(&out, Path::new("o"))
                .unwrap()
                .plant
                .J
                == 1.2
        );
        assert!(render("plant = 3\n", Path::new("x.toml"), &update(), &[]).is_err());
    }

    #[test]
    fn dates_are_civil_utc() {
        assert_eq!(utc_date_time(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_date_time(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc_date_time(1_700_000_000), "2023-11-14T22:13:20Z");
    }
}
