//! The joints of a daemon telemetry CSV of several joints (its `joint` column): which
//! rows `identify` reads (`--joint NAME`), and the refusal of such a log without one.

use std::path::Path;

use anyhow::{Result, bail};

/// The joints' names a telemetry CSV's rows name, in their order.
#[derive(Default)]
pub(super) struct Joints {
    names: Vec<String>,
}

impl Joints {
    /// Whether the row at `line` of the joint `name` is read: refuses a second joint
    /// without `wanted` (once the first period has named every joint).
    pub(super) fn take(
        &mut self,
        path: &Path,
        line: u64,
        name: &str,
        wanted: Option<&str>,
    ) -> Result<bool> {
        let known = self.names.iter().any(|n| n == name);
        if !known {
            self.names.push(name.to_owned());
        }
        match wanted {
            Some(w) => Ok(w == name),
            None if self.names.len() == 1 => Ok(true),
            // The first period names every joint; its second row is refused then.
            None if known => bail!(
                "{}:{line}: rows of several joints ({}): give --joint NAME",
                path.display(),
                self.list()
            ),
            None => Ok(false),
        }
    }

    /// Refuses a `wanted` joint the log has no row of, and a log of several joints read
    /// without one.
    pub(super) fn finish(&self, path: &Path, wanted: Option<&str>) -> Result<()> {
        match wanted {
            Some(w) if !self.names.iter().any(|n| n == w) => bail!(
                "{}: no row of joint '{w}' (its joints: {})",
                path.display(),
                if self.names.is_empty() {
                    "none".to_owned()
                } else {
                    self.list()
                }
            ),
            None if self.names.len() > 1 => bail!(
                "{}: rows of several joints ({}): give --joint NAME",
                path.display(),
                self.list()
            ),
            _ => Ok(()),
        }
    }

    fn list(&self) -> String {
        self.names.join(", ")
    }
}
