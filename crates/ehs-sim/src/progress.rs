//! Progress on stderr: a line per finished run.

use std::io::IsTerminal;

use crate::study::RunRecord;

/// A progress callback for [`crate::study::Plan::execute`].
pub fn printer() -> impl Fn(usize, usize, &RunRecord) + Sync {
    let tty = std::io::stderr().is_terminal();
    move |done, total, r| {
        let rmse = r
            .metrics
            .rmse_deg
            .map_or_else(|| "-".into(), |v| format!("{v:.4}"));
        let line = format!(
            "[{done}/{total}] {} {} delay {:.3} s: rmse {rmse} deg{}",
            r.controller.name(),
            r.trajectory,
            r.delay_s,
            if r.metrics.stable { "" } else { " (unstable)" }
        );
        if tty {
            eprintln!("\x1b[2K{line}");
        } else {
            eprintln!("{line}");
        }
    }
}
