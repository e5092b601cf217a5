//! `cargo xtask daemon-check`: the daemon's acceptance measurement in one command.
//!
//! In the same minute it runs cyclictest (the reference for wake-up latency on this
//! machine), `ehsd --config CONFIG --duration S --summary ...` on the simulated joint and
//! the e-stop latency benchmark on the real loop (`crates/ehsd/benches/estop_latency.rs`:
//! 1000 e-stops per path at random points of the cycle, `ehsctl estop` and a CAN e-stop
//! frame), then `ehs-sim compare` on the same case offline, and prints the comparisons:
//! RMS tracking error against the offline simulation (at most 1.5x), missed deadlines
//! (0), wake-up latency p99 against cyclictest's (at most 1.2x), and per e-stop path the
//! latency (p50/p99/max, trials within one period) with the part beyond the loop's
//! scheduled check against cyclictest's wake-up latency (p99 at most 1.2x plus the
//! daemon's exec p99). It fails if one fails. It is a measurement, not a test: timing on
//! a shared machine varies run to run. With `--sinks` the daemon's run has the MCAP
//! recording and the live UDP stream on (`daemon_sinks.rs`). With `--joints 2` the
//! daemon drives both hips of `config/sim-bilateral.toml` in its one loop: each joint's
//! RMS error is compared with the offline simulation's, and the command skew (first to
//! last joint's send) is checked (p99 at most 50 µs).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context as _, bail};

use crate::daemon_sinks::Sinks;
use crate::{Workspace, host};

/// Options of `cargo xtask daemon-check`.
#[derive(Debug, clap::Args)]
pub struct Options {
    /// The daemon configuration (a `sim` backend; default `config/sim.toml`, with
    /// `--joints 2` `config/sim-bilateral.toml`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Joints the daemon drives: 1, or 2 (both hips in one loop).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    joints: u8,
    /// Seconds of each run.
    #[arg(long, default_value_t = 10)]
    duration: u32,
    /// Where the summary, the offline metrics, cyclictest's histogram and the e-stop
    /// figures go.
    #[arg(long, default_value = "out/daemon-check")]
    out: PathBuf,
    /// E-stop trials per path (the socket and the CAN frame) on the real loop.
    #[arg(long, default_value_t = 1000)]
    estop_trials: u32,
    /// Run the daemon with both telemetry sinks on: the MCAP recording (OUT/run.mcap)
    /// and the live UDP stream (to a listener of this check on the loopback).
    #[arg(long)]
    sinks: bool,
}

/// The e-stop latency benchmark of `ehsd` (`crates/ehsd/benches`).
const ESTOP_BENCH: &str = "estop_latency";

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
    let config = workspace
        .root
        .join(options.config.clone().unwrap_or_else(|| {
            PathBuf::from(if options.joints == 2 {
                "config/sim-bilateral.toml"
            } else {
                "config/sim.toml"
            })
        }));
    let out = workspace.root.join(&options.out);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    build(workspace)?;
    let duration = options.duration.to_string();
    // The timing measurements back to back, in the same minute; the offline
    // simulation (no timing) after them.
    let cyclic = cyclictest(&out, &duration)?;
    let sinks = options
        .sinks
        .then(|| Sinks::start(&config, &out))
        .transpose()?;
    let summary = daemon(workspace, options, sinks.as_ref(), &config, &out)?;
    let sinks = sinks.map(|s| s.finish(&summary, f64::from(options.duration)));
    let estop = estop_latency(workspace, options.estop_trials, &out)?;
    let offline_rmse = offline(workspace, &config, &summary, &duration, &out)?;

    let mut checks = daemon_checks(&summary, offline_rmse, &cyclic)?;
    let exec_p99 = number(&summary["exec_time_us"]["p99"], "exec p99")?;
    for (name, key) in [
        ("e-stop ehsctl", "socket"),
        ("e-stop CAN frame", "bus_frame"),
    ] {
        checks.push(estop_check(name, &estop[key], &cyclic, exec_p99)?);
    }
    println!();
    for (what, text, ok) in &checks {
        println!("{:<6} {what:<18} {text}", if *ok { "PASS" } else { "FAIL" });
    }
    let client = &estop["socket_client_to_valve_us"];
    println!(
        "{:<6} {:<18} ehsctl to valve (through the kernel and the socket thread): p50 {:.0} / \
         p99 {:.0} / max {:.0} us, {} within one period",
        "",
        "e-stop client",
        number(&client["p50"], "client p50")?,
        number(&client["p99"], "client p99")?,
        number(&client["max"], "client max")?,
        estop["socket_client_within_period"]
    );
    if let Some(line) = sinks {
        println!("{:<6} {:<18} {line}", "", "sinks");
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

/// Builds the release binaries and the e-stop latency benchmark.
fn build(workspace: &Workspace) -> anyhow::Result<()> {
    println!("daemon-check: building ehsd, ehs-sim and the e-stop benchmark (release)");
    let builds: [&[&str]; 2] = [
        &["build", "--release", "-p", "ehsd", "-p", "ehs-sim"],
        &["bench", "--no-run", "-p", "ehsd", "--bench", ESTOP_BENCH],
    ];
    for args in builds {
        let status = workspace
            .cargo()
            .args(args)
            .status()
            .context("cannot run cargo")?;
        if !status.success() {
            bail!("cargo {} failed ({status})", args.join(" "));
        }
    }
    Ok(())
}

fn bin(workspace: &Workspace, name: &str) -> PathBuf {
    workspace.target_dir.join("release").join(name)
}

/// cyclictest's wake-up latency on this machine now.
fn cyclictest(out: &Path, duration: &str) -> anyhow::Result<Quantiles> {
    println!("daemon-check: cyclictest -m -p 80 -i 1000 for {duration} s");
    let ct = host::run_captured(Command::new("cyclictest").args([
        "-m", "-p", "80", "-i", "1000", "-q", "-h", "20000", "-D", duration,
    ]))?;
    let ct_text = String::from_utf8_lossy(&ct.stdout);
    std::fs::write(out.join("cyclictest.txt"), ct_text.as_bytes())?;
    cyclictest_quantiles(&ct_text)
}

/// The daemon's timed run on the simulated joint: its summary.
fn daemon(
    workspace: &Workspace,
    options: &Options,
    sinks: Option<&Sinks>,
    config: &Path,
    out: &Path,
) -> anyhow::Result<serde_json::Value> {
    let duration = options.duration.to_string();
    let config = sinks.map_or(config, |s| s.config.as_path());
    println!(
        "daemon-check: ehsd --config {} --duration {duration}{}",
        config.display(),
        sinks.map_or(String::new(), |s| format!(" --mcap {}", s.mcap.display()))
    );
    let summary_path = out.join("summary.json");
    let mut ehsd = Command::new(bin(workspace, "ehsd"));
    if let Some(s) = sinks {
        ehsd.arg("--mcap").arg(&s.mcap);
    }
    let status = ehsd
        .current_dir(&workspace.root)
        .arg("--config")
        .arg(config)
        .args(["--duration", &duration, "--summary"])
        .arg(&summary_path)
        .status()
        .context("cannot run ehsd")?;
    if !status.success() {
        // docs/daemon.md#exit-status: 3 faulted, 4 a telemetry sink lost, 78 refused.
        bail!("ehsd failed ({status}; docs/daemon.md#exit-status)");
    }
    let summary = json(&summary_path)?;
    if summary["schema_version"] != SUMMARY_SCHEMA_VERSION {
        bail!(
            "ehsd's summary has schema_version {}, this check reads {SUMMARY_SCHEMA_VERSION}",
            summary["schema_version"]
        );
    }
    let joints = summary["joints"].as_array().map_or(0, Vec::len);
    if joints != usize::from(options.joints) {
        bail!(
            "{} drives {joints} joints, --joints asks for {}",
            config.display(),
            options.joints
        );
    }
    Ok(summary)
}

/// The `schema_version` of ehsd's summary this check reads (`wakeup_latency_us` etc. as
/// `{"p50", "p99", "p999", "max"}`; 4: `joints` and `command_skew_us`): a copy of
/// `ehsd::supervisor::summary::SUMMARY_SCHEMA_VERSION`, which the test
/// `the_summary_schema_is_ehsds` keeps equal.
const SUMMARY_SCHEMA_VERSION: u32 = 4;

/// The e-stop latency benchmark on the real loop: its JSON report.
fn estop_latency(
    workspace: &Workspace,
    trials: u32,
    out: &Path,
) -> anyhow::Result<serde_json::Value> {
    let trials = trials.to_string();
    println!(
        "daemon-check: e-stop latency, {trials} trials per path (cargo bench -p ehsd --bench {ESTOP_BENCH})"
    );
    let path = out.join("estop.json");
    let status = workspace
        .cargo()
        .args(["bench", "-q", "-p", "ehsd", "--bench", ESTOP_BENCH, "--"])
        .args(["--trials", &trials, "--json"])
        .arg(&path)
        .stdout(Stdio::null())
        .status()
        .context("cannot run cargo bench")?;
    if !status.success() {
        bail!("the e-stop benchmark failed ({status})");
    }
    json(&path)
}

/// `ehs-sim compare` of the same case offline: its RMS tracking error, deg.
fn offline(
    workspace: &Workspace,
    config: &Path,
    summary: &serde_json::Value,
    duration: &str,
    out: &Path,
) -> anyhow::Result<f64> {
    println!("daemon-check: ehs-sim compare (the same case offline)");
    let dead_time = number(&summary["dead_time_s"], "the summary's dead_time_s")?;
    let status = Command::new(bin(workspace, "ehs-sim"))
        .current_dir(&workspace.root)
        .arg("compare")
        .arg("--config")
        .arg(config)
        .args(["--controllers", "smc-sp", "--duration", duration])
        .args(["--delays", &dead_time.to_string(), "--out"])
        .arg(out.join("offline"))
        .status()
        .context("cannot run ehs-sim")?;
    if !status.success() {
        bail!("ehs-sim compare failed ({status})");
    }
    let offline = json(&out.join("offline/metrics.json"))?;
    number(&offline["runs"][0]["rmse_deg"], "offline rmse_deg")
}

/// A check: its name, its figures, and whether it passed.
type Check = (&'static str, String, bool);

/// Tracking against the offline simulation, deadlines, wake-up latency.
fn daemon_checks(
    summary: &serde_json::Value,
    offline_rmse: f64,
    cyclic: &Quantiles,
) -> anyhow::Result<Vec<Check>> {
    let rmse = number(
        &summary["rmse_deg"],
        "the daemon's rmse_deg (did the run fault?)",
    )?;
    let overruns = number(&summary["overruns"], "overruns")?;
    let p99 = number(&summary["wakeup_latency_us"]["p99"], "wake-up p99")?;
    let max = number(&summary["wakeup_latency_us"]["max"], "wake-up max")?;
    let mut checks = joint_checks(summary, offline_rmse)?;
    checks.extend([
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
    ]);
    Ok(checks)
}

/// With several joints: each joint's RMS error against the offline simulation's, and
/// the command skew (p99 at most 50 µs).
fn joint_checks(summary: &serde_json::Value, offline_rmse: f64) -> anyhow::Result<Vec<Check>> {
    let joints = summary["joints"].as_array().cloned().unwrap_or_default();
    if joints.len() < 2 {
        return Ok(Vec::new());
    }
    let mut checks = Vec::new();
    for joint in &joints {
        let name = joint["name"].as_str().unwrap_or("?");
        let rmse = number(&joint["rmse_deg"], &format!("joint {name}'s rmse_deg"))?;
        checks.push((
            "rmse of a joint",
            format!(
                "{name}: {rmse:.4} deg vs {offline_rmse:.4} deg ({:.2}x, <= 1.5x)",
                rmse / offline_rmse
            ),
            rmse <= 1.5 * offline_rmse,
        ));
    }
    let skew = &summary["command_skew_us"];
    let p99 = number(&skew["p99"], "command skew p99")?;
    checks.push((
        "command skew",
        format!(
            "p50 {:.1} / p99 {p99:.1} / max {:.1} us from the first joint's send to the last \
             (p99 <= 50 us)",
            number(&skew["p50"], "command skew p50")?,
            number(&skew["max"], "command skew max")?
        ),
        p99 <= 50.0,
    ));
    Ok(checks)
}

/// One e-stop path: the part of the reaction beyond the loop's scheduled check is its
/// wake-up latency and the work before the command, so its p99 may be at most the
/// wake-up check's 1.2x cyclictest's p99 plus one period's work (the daemon's exec
/// p99 in the same minute).
fn estop_check(
    name: &'static str,
    path: &serde_json::Value,
    cyclic: &Quantiles,
    exec_p99_us: f64,
) -> anyhow::Result<Check> {
    let q = |key: &str, p: &str| number(&path[key][p], &format!("{name} {key} {p}"));
    let beyond_p99 = q("beyond_check_us", "p99")?;
    let text = format!(
        "p50 {:.0} / p99 {:.0} / max {:.0} us, {} of {} within one period; beyond its \
         check p99 {beyond_p99:.1} us vs cyclictest p99 {:.1} us ({:.2}x; <= 1.2x + exec \
         p99 {exec_p99_us:.1} us), max {:.0} vs {:.0} us",
        q("latency_us", "p50")?,
        q("latency_us", "p99")?,
        q("latency_us", "max")?,
        path["within_period"],
        path["trials"],
        cyclic.p99,
        beyond_p99 / cyclic.p99,
        q("beyond_check_us", "max")?,
        cyclic.max,
    );
    Ok((name, text, beyond_p99 <= 1.2 * cyclic.p99 + exec_p99_us))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_schema_is_ehsds() {
        // xtask does not build ehsd's library: its source is the reference.
        let ehsd = include_str!("../../ehsd/src/supervisor/summary.rs");
        let line = format!("pub const SUMMARY_SCHEMA_VERSION: u32 = {SUMMARY_SCHEMA_VERSION};");
        assert!(
            ehsd.contains(&line),
            "ehsd's summary schema is not {SUMMARY_SCHEMA_VERSION}"
        );
    }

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
