//! `cargo xtask fuzz`: every cargo-fuzz target of the workspace (the `fuzz/` projects
//! under `crates/`), one after another for a fixed time each, and the figures libFuzzer
//! reports (executions, speed, coverage, corpus, crashes). Not part of `ci`: each
//! target needs minutes to be worth running.
//!
//! cargo-fuzz is installed with `cargo install cargo-fuzz` when missing. It needs
//! nightly compiler flags (the sanitizers); the workspace's own stable toolchain is used
//! with `RUSTC_BOOTSTRAP=1`, so no nightly toolchain has to exist.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context as _, bail};

use crate::Workspace;
use crate::host::{describe, run_captured};

/// Options of `fuzz`.
#[derive(Debug, clap::Args)]
pub struct Options {
    /// Minutes each target runs.
    #[arg(long, default_value_t = 1.0)]
    pub minutes: f64,
    /// Run only this target (repeatable); default: every target.
    #[arg(long = "target", value_name = "NAME")]
    pub targets: Vec<String>,
}

/// One target of one cargo-fuzz project.
struct Target {
    /// The project's directory (`crates/<crate>/fuzz`).
    dir: PathBuf,
    name: String,
}

/// What libFuzzer reported for one run.
#[derive(Debug, Default, PartialEq)]
struct Figures {
    execs: u64,
    execs_per_s: u64,
    /// Edges covered (libFuzzer's `cov:`).
    coverage: u64,
    /// Coverage features (`ft:`).
    features: u64,
    /// Inputs written as crash, timeout or out-of-memory artifacts.
    artifacts: Vec<String>,
}

/// Runs the selected targets for `options.minutes` each; fails if any crashed.
pub fn run(workspace: &Workspace, options: &Options) -> anyhow::Result<()> {
    if !(options.minutes.is_finite() && options.minutes > 0.0) {
        bail!("--minutes must be > 0, got {}", options.minutes);
    }
    ensure_cargo_fuzz(workspace)?;
    let mut targets = find_targets(workspace)?;
    if !options.targets.is_empty() {
        for wanted in &options.targets {
            if !targets.iter().any(|t| &t.name == wanted) {
                let names: Vec<&str> = targets.iter().map(|t| t.name.as_str()).collect();
                bail!("no fuzz target {wanted}; targets: {}", names.join(", "));
            }
        }
        targets.retain(|t| options.targets.contains(&t.name));
    }
    let logs = workspace.target_dir.join("fuzz-logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let seconds = (options.minutes * 60.0).round().max(1.0) as u64;
    let mut rows = Vec::new();
    for target in &targets {
        println!(
            "fuzz: {} ({}) for {seconds} s",
            target.name,
            relative(&workspace.root, &target.dir)
        );
        let log = logs.join(format!("{}.log", target.name));
        let figures = run_target(workspace, target, seconds, &log)?;
        let corpus = count_files(&target.dir.join("corpus").join(&target.name));
        rows.push((target, figures, corpus, log));
    }
    println!();
    println!("| target | s | execs | execs/s | cov | ft | corpus | crashes |");
    println!("|---|---|---|---|---|---|---|---|");
    for (target, f, corpus, _) in &rows {
        println!(
            "| {} | {seconds} | {} | {} | {} | {} | {corpus} | {} |",
            target.name,
            f.execs,
            f.execs_per_s,
            f.coverage,
            f.features,
            f.artifacts.len()
        );
    }
    let crashed: Vec<String> = rows
        .iter()
        .filter(|(_, f, _, _)| !f.artifacts.is_empty())
        .map(|(t, f, _, log)| {
            format!(
                "{}: {} (log {})",
                t.name,
                f.artifacts.join(", "),
                log.display()
            )
        })
        .collect();
    if !crashed.is_empty() {
        bail!("fuzz: crashes found:\n{}", crashed.join("\n"));
    }
    println!("fuzz: no crash in {} targets", rows.len());
    Ok(())
}

/// Installs cargo-fuzz through cargo unless `cargo fuzz` already runs.
fn ensure_cargo_fuzz(workspace: &Workspace) -> anyhow::Result<()> {
    let present = workspace
        .cargo()
        .args(["fuzz", "--version"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if present {
        return Ok(());
    }
    println!("fuzz: cargo install cargo-fuzz --locked");
    let status = workspace
        .cargo()
        .args(["install", "cargo-fuzz", "--locked"])
        .status()
        .context("cannot run cargo install")?;
    if !status.success() {
        bail!("cargo install cargo-fuzz failed ({status})");
    }
    Ok(())
}

/// A cargo command in a fuzz project, with nightly flags allowed on stable.
fn fuzz_command(workspace: &Workspace, dir: &Path) -> Command {
    let mut command = workspace.cargo();
    command.current_dir(dir).env("RUSTC_BOOTSTRAP", "1");
    command
}

/// Every target of every cargo-fuzz project under `crates/`, in path order.
fn find_targets(workspace: &Workspace) -> anyhow::Result<Vec<Target>> {
    let crates = workspace.root.join("crates");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&crates)
        .with_context(|| format!("cannot list {}", crates.display()))?
        .filter_map(|entry| entry.ok().map(|e| e.path().join("fuzz")))
        .filter(|dir| {
            std::fs::read_to_string(dir.join("Cargo.toml"))
                .is_ok_and(|text| text.contains("cargo-fuzz = true"))
        })
        .collect();
    dirs.sort();
    let mut targets = Vec::new();
    for dir in dirs {
        let output = run_captured(fuzz_command(workspace, &dir).args(["fuzz", "list"]))?;
        let names = String::from_utf8_lossy(&output.stdout);
        targets.extend(names.split_whitespace().map(|name| Target {
            dir: dir.clone(),
            name: name.to_owned(),
        }));
    }
    if targets.is_empty() {
        bail!("no cargo-fuzz project under {}", crates.display());
    }
    Ok(targets)
}

/// Builds and runs one target for `seconds`, its output in `log`. The corpus is the
/// project's `corpus/<target>`; `seeds/<target>`, if present, is read as well.
fn run_target(
    workspace: &Workspace,
    target: &Target,
    seconds: u64,
    log: &Path,
) -> anyhow::Result<Figures> {
    let build = fuzz_command(workspace, &target.dir)
        .args(["fuzz", "build", &target.name])
        .status()
        .context("cannot run cargo fuzz build")?;
    if !build.success() {
        bail!("cargo fuzz build {} failed ({build})", target.name);
    }
    let corpus = target.dir.join("corpus").join(&target.name);
    std::fs::create_dir_all(&corpus)
        .with_context(|| format!("cannot create {}", corpus.display()))?;
    let mut command = fuzz_command(workspace, &target.dir);
    command.args(["fuzz", "run", &target.name]).arg(&corpus);
    let seeds = target.dir.join("seeds").join(&target.name);
    if seeds.is_dir() {
        command.arg(&seeds);
    }
    command.args([
        "--".to_owned(),
        format!("-max_total_time={seconds}"),
        "-print_final_stats=1".to_owned(),
        // A hang is a finding, not a stall of the whole run.
        "-timeout=10".to_owned(),
    ]);
    let out = File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    let status = command
        .stdout(out.try_clone()?)
        .stderr(out)
        .status()
        .with_context(|| format!("cannot run `{}`", describe(&command)))?;
    let text =
        std::fs::read_to_string(log).with_context(|| format!("cannot read {}", log.display()))?;
    let figures = parse(&text);
    if !status.success() && figures.artifacts.is_empty() {
        bail!(
            "`{}` failed ({status}) without a crash artifact; see {}",
            describe(&command),
            log.display()
        );
    }
    Ok(figures)
}

/// The figures of a libFuzzer log: the final stats, and the last status line's
/// coverage.
fn parse(log: &str) -> Figures {
    let mut f = Figures::default();
    for line in log.lines() {
        if let Some(v) = line.strip_prefix("stat::number_of_executed_units:") {
            f.execs = v.trim().parse().unwrap_or(0);
        } else if let Some(v) = line.strip_prefix("stat::average_exec_per_sec:") {
            f.execs_per_s = v.trim().parse().unwrap_or(0);
        } else if line.starts_with('#') {
            f.coverage = field(line, "cov:").unwrap_or(f.coverage);
            f.features = field(line, "ft:").unwrap_or(f.features);
        } else if let Some((_, path)) = line.split_once("Test unit written to ") {
            f.artifacts.push(path.trim().to_owned());
        }
    }
    f
}

/// The number after `key` in a libFuzzer status line.
fn field(line: &str, key: &str) -> Option<u64> {
    let mut words = line.split_whitespace();
    words.find(|w| *w == key)?;
    words.next()?.parse().ok()
}

fn count_files(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| entries.filter(|e| e.is_ok()).count())
}

fn relative(root: &Path, path: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .display()
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_libfuzzers_figures_and_artifacts() {
        let log = "\
INFO: Seed: 1
#2\tINITED cov: 120 ft: 130 corp: 1/1b exec/s: 0 rss: 30Mb
#4096\tpulse  cov: 310 ft: 560 corp: 40/900b lim: 40 exec/s: 2048 rss: 31Mb
#9000\tDONE   cov: 322 ft: 601 corp: 44/1010b lim: 43 exec/s: 4500 rss: 31Mb
Done 9000 runs in 2 second(s)
stat::number_of_executed_units: 9000
stat::average_exec_per_sec:     4500
artifact_prefix='artifacts/t/'; Test unit written to artifacts/t/crash-abc
";
        assert_eq!(
            parse(log),
            Figures {
                execs: 9000,
                execs_per_s: 4500,
                coverage: 322,
                features: 601,
                artifacts: vec!["artifacts/t/crash-abc".to_owned()],
            }
        );
    }
}
