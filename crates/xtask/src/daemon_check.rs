//! `cargo xtask daemon-check`: the daemon's acceptance measurement in one command.
//!
//! In the same minute it runs cyclictest (the reference for wake-up latency on this
//! machine), `ehsd --config CONFIG --duration S --summary ...` on the simulated joint and
//! `ehs-sim compare` on the same case offline, then prints the three comparisons: RMS
//! tracking error against the offline simulation (at most 1.5x), missed deadlines (0),
//! wake-up latency p99 against cyclictest's (at most 1.2x). It fails if one fails. It is
//! a measurement, not a test: timing on a shared machine varies run to run.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context as _, bail};

use crate::{Workspace, host};

/// Options of `cargo xtask daemon-check`.
#[derive(Debug, clap::Args)]
pub struct Options {
    /// The daemon configuration (a `sim` backend).
    #[arg(long, default_value = "config/sim.toml")]
    config: PathBuf,
    /// Seconds of each run.
    #[arg(long, default_value_t = 10)]
    duration: u32,
    /// Where the summary, the offline metrics and cyclictest's histogram go.
    #[arg(long, default_value = "out/daemon-check")]
    out: PathBuf,
}

/// Latency quantiles in µs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Quantiles {
    p50: f64,
    p99: f64,
    max: f64,
    /// Wake-ups later than one 1 ms period: deadlines cyclictest itself would miss.
    late: u64,
}

/// Quantiles from cyclictest's `-h` histogram output (lines `<us> <count>`; `#` lines
/// are comments, `# Max Latencies: <us>` gives the maximum past the histogram).
fn cyclictest_quantiles(text: &str) -> anyhow::Result<Quantiles> {
    let mut bins: Vec<(f64, u64)> = Vec::new();
    let mut max = None;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max = rest.split_whitespace().next().and_then(|v| v.parse().ok());
            continue;
        }
        if line.starts_with('#') {
            continue;
        }
        let mut f = line.split_whitespace();
        if let (Some(us), Some(n)) = (f.next(), f.next())
            && let (Ok(us), Ok(n)) = (us.parse::<f64>(), n.parse::<u64>())
        {
            bins.push((us, n));
        }
    }
    let total: u64 = bins.iter().map(|b| b.1).sum();
    if total == 0 {
        bail!("cyclictest printed no histogram");
    }
    let quantile = |q: f64| {
        let want = (total as f64 * q).ceil() as u64;
        let mut seen = 0;
        bins.iter()
            .find(|(_, n)| {
                seen += n;
                seen >= want
            })
            .map_or(f64::NAN, |b| b.0)
    };
    Ok(Quantiles {
        p50: quantile(0.5),
        p99: quantile(0.99),
        max: max.context("cyclictest printed no maximum")?,
        late: bins.iter().filter(|b| b.0 >= 1000.0).map(|b| b.1).sum(),
    })
}

fn json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))
}

fn number(v: &serde_json::Value, what: &str) -> anyhow::Result<f64> {
    v.as_f64()
        .with_context(|| format!("{what} is missing or null: {v}"))
}

/// Runs the check.
pub fn run(workspace: &Workspace, options: &Options) -> anyhow::Result<()> {
    host::ensure_tools(&[("cyclictest", "rt-tests")])?;
    let config = workspace.root.join(&options.config);
    let out = workspace.root.join(&options.out);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    println!("daemon-check: building ehsd and ehs-sim (release)");
    let status = workspace
        .cargo()
        .args(["build", "--release", "-p", "ehsd", "-p", "ehs-sim"])
        .status()
        .context("cannot run cargo build")?;
    if !status.success() {
        bail!("cargo build failed ({status})");
    }
    let bin = |name: &str| workspace.target_dir.join("release").join(name);
    let duration = options.duration.to_string();

    println!("daemon-check: cyclictest -m -p 80 -i 1000 for {duration} s");
    let ct = host::run_captured(Command::new("cyclictest").args([
        "-m", "-p", "80", "-i", "1000", "-q", "-h", "20000", "-D", &duration,
    ]))?;
    let ct_text = String::from_utf8_lossy(&ct.stdout);
    std::fs::write(out.join("cyclictest.txt"), ct_text.as_bytes())?;
    let cyclic = cyclictest_quantiles(&ct_text)?;

    println!(
        "daemon-check: ehsd --config {} --duration {duration}",
        options.config.display()
    );
    let summary_path = out.join("summary.json");
    let status = Command::new(bin("ehsd"))
        .current_dir(&workspace.root)
        .arg("--config")
        .arg(&config)
        .args(["--duration", &duration, "--summary"])
        .arg(&summary_path)
        .status()
        .context("cannot run ehsd")?;
    if !status.success() {
        bail!("ehsd failed ({status})");
    }
    let summary = json(&summary_path)?;

    println!("daemon-check: ehs-sim compare (the same case offline)");
    let dead_time = number(&summary["dead_time_s"], "the summary's dead_time_s")?;
    let status = Command::new(bin("ehs-sim"))
        .current_dir(&workspace.root)
        .arg("compare")
        .arg("--config")
        .arg(&config)
        .args(["--controllers", "smc-sp", "--duration", &duration])
        .args(["--delays", &dead_time.to_string(), "--out"])
        .arg(out.join("offline"))
        .status()
        .context("cannot run ehs-sim")?;
    if !status.success() {
        bail!("ehs-sim compare failed ({status})");
    }
    let offline = json(&out.join("offline/metrics.json"))?;
    let offline_rmse = number(&offline["runs"][0]["rmse_deg"], "offline rmse_deg")?;

    let rmse = number(
        &summary["rmse_deg"],
        "the daemon's rmse_deg (did the run fault?)",
    )?;
    let overruns = number(&summary["overruns"], "overruns")?;
    let p99 = number(&summary["wakeup_latency_us"]["p99"], "wake-up p99")?;
    let max = number(&summary["wakeup_latency_us"]["max"], "wake-up max")?;
    let checks = [
        (
            "rmse vs offline",
            format!(
                "{rmse:.4} deg vs {offline_rmse:.4} deg ({:.2}x, <= 1.5x)",
                rmse / offline_rmse
            ),
            rmse <= 1.5 * offline_rmse,
        ),
        (
            "overruns",
            format!(
                "{overruns} (0); cyclictest woke over 1 ms late {} times; max {:.0} us \
                 (ehsd {max:.0} us)",
                cyclic.late, cyclic.max
            ),
            overruns == 0.0,
        ),
        (
            "wake-up p99",
            format!(
                "{p99:.1} us vs cyclictest {:.1} us ({:.2}x, <= 1.2x); p50 {:.1} vs {:.1} us",
                cyclic.p99,
                p99 / cyclic.p99,
                number(&summary["wakeup_latency_us"]["p50"], "wake-up p50")?,
                cyclic.p50
            ),
            p99 <= 1.2 * cyclic.p99,
        ),
    ];
    println!();
    for (what, text, ok) in &checks {
        println!("{:<6} {what:<18} {text}", if *ok { "PASS" } else { "FAIL" });
    }
    println!(
        "final state {}, faults {}; files in {}",
        summary["final_state"],
        summary["faults"],
        out.display()
    );
    let failed: Vec<&str> = checks.iter().filter(|c| !c.2).map(|c| c.0).collect();
    if !failed.is_empty() {
        bail!("daemon-check: {} failed", failed.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_come_from_the_histogram_and_the_maximum_line() {
        let text = "# /dev/cpu_dma_latency set to 0us\n# Histogram\n000010 000050\n\
                    000011 000049\n000020 000001\n# Total: 000000100\n# Max Latencies: 04783\n";
        let q = cyclictest_quantiles(text).unwrap();
        assert_eq!(q.p50, 10.0);
        assert_eq!(q.p99, 11.0);
        assert_eq!(q.max, 4783.0);
        assert_eq!(q.late, 0);
        assert!(cyclictest_quantiles("# nothing\n").is_err());
    }
}
