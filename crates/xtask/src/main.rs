//! Project tasks, run as `cargo xtask <task>`:
//!
//! * `vcan-test`: the tests that need a real vcan interface, on the host if
//!   its kernel has vcan, otherwise in a QEMU VM booting a stock Debian kernel.
//! * `daemon-check`: the daemon on the simulated joint against cyclictest and the
//!   offline simulation in the same minute (a measurement, not part of `ci`).
//! * `fuzz`: every cargo-fuzz target for some minutes each (not part of `ci`).
//! * `deb`: the Debian package in `target/debian/` (cargo-deb; not part of `ci`).
//! * `ci`: installs the Python packages the tests use, checks formatting, runs clippy and
//!   the workspace tests, verifies the systemd units, then `vcan-test`.

mod artifacts;
mod daemon_check;
mod daemon_sinks;
mod deb;
mod fuzz;
mod host;
mod initramfs;
mod kernel;
mod lines;
mod report;
mod vcan;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{Context as _, bail};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(name = "cargo xtask", about = "ehsd project tasks")]
enum Task {
    /// Run the tests that need a real vcan (in a QEMU VM if the host kernel has no CAN).
    VcanTest(vcan::Options),
    /// Check formatting, run clippy and the workspace tests, then vcan-test.
    Ci(vcan::Options),
    /// Measure the daemon on the simulated joint against cyclictest and the offline
    /// simulation, in the same minute.
    DaemonCheck(daemon_check::Options),
    /// Run every fuzz target (installing cargo-fuzz if missing) for some minutes each.
    Fuzz(fuzz::Options),
    /// Build the Debian package in target/debian/ (installing cargo-deb if missing).
    Deb(deb::Options),
}

fn main() -> ExitCode {
    let result = Workspace::locate().and_then(|workspace| match Task::parse() {
        Task::VcanTest(options) => vcan::run(&workspace, &options),
        Task::Ci(options) => ci(&workspace, &options),
        Task::DaemonCheck(options) => daemon_check::run(&workspace, &options),
        Task::Fuzz(options) => fuzz::run(&workspace, &options),
        Task::Deb(options) => deb::run(&workspace, &options),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("xtask: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

/// The cargo workspace this xtask belongs to.
pub struct Workspace {
    /// The workspace's root directory.
    pub root: PathBuf,
    /// Cargo's target directory.
    pub target_dir: PathBuf,
    cargo: PathBuf,
}

impl Workspace {
    fn locate() -> anyhow::Result<Self> {
        let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let root = manifest_dir
            .join("../..")
            .canonicalize()
            .context("cannot find the workspace root")?;
        let cargo = std::env::var_os("CARGO").map_or_else(|| PathBuf::from("cargo"), PathBuf::from);
        let mut workspace = Self {
            target_dir: root.join("target"),
            root,
            cargo,
        };
        let output = host::run_captured(workspace.cargo().args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
        ]))?;
        let metadata: serde_json::Value =
            serde_json::from_slice(&output.stdout).context("cannot parse cargo metadata")?;
        if let Some(dir) = metadata["target_directory"].as_str() {
            workspace.target_dir = PathBuf::from(dir);
        }
        Ok(workspace)
    }

    /// A cargo command run in the workspace root.
    pub fn cargo(&self) -> Command {
        let mut command = Command::new(&self.cargo);
        command.current_dir(&self.root);
        command
    }
}

/// The CI steps before the vcan tests, in order.
const CI_STEPS: &[&[&str]] = &[
    &["fmt", "--all", "--", "--check"],
    &[
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ],
    // The vcan tests are feature-gated, so the step above does not lint them.
    &[
        "clippy",
        "--package",
        "ehs-vcan-tests",
        "--features",
        "vcan",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ],
    &["test", "--workspace"],
];

/// Python packages the tests use: cantools (independent DBC decoding and AUTOSAR E2E
/// checks), scipy (the independent integration of the plant model) and mcap (the
/// reference reader of the MCAP recordings).
const PYTHON_PACKAGES: &[(&str, &str)] = &[
    ("cantools", "cantools"),
    ("scipy", "scipy"),
    ("mcap", "mcap"),
];

/// Installs the missing [`PYTHON_PACKAGES`] with pip.
fn ensure_python_packages() -> anyhow::Result<()> {
    let missing: Vec<&str> = PYTHON_PACKAGES
        .iter()
        .filter(|(module, _)| {
            !Command::new("python3")
                .args(["-c", &format!("import {module}")])
                .status()
                .is_ok_and(|s| s.success())
        })
        .map(|(_, package)| *package)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    println!("ci: pip install {}", missing.join(" "));
    let status = Command::new("python3")
        .args(["-m", "pip", "install", "--quiet"])
        .args(&missing)
        .status()
        .context("cannot run python3 -m pip (install python3 and pip)")?;
    if !status.success() {
        bail!("ci: pip install {} failed ({status})", missing.join(" "));
    }
    Ok(())
}

fn ci(workspace: &Workspace, options: &vcan::Options) -> anyhow::Result<()> {
    ensure_python_packages()?;
    for step in CI_STEPS {
        let text = format!("cargo {}", step.join(" "));
        println!("ci: {text}");
        let status = workspace
            .cargo()
            .args(*step)
            .status()
            .with_context(|| format!("cannot run `{text}`"))?;
        if !status.success() {
            bail!("ci: `{text}` failed ({status})");
        }
    }
    println!("ci: systemd/verify.sh");
    host::ensure_tools(&[("systemd-analyze", "systemd")])?;
    let verify = workspace.root.join("systemd/verify.sh");
    let status = Command::new("bash")
        .arg(&verify)
        .status()
        .with_context(|| format!("cannot run {}", verify.display()))?;
    if !status.success() {
        bail!("ci: systemd/verify.sh failed ({status})");
    }
    println!("ci: cargo xtask vcan-test");
    // Once: the guest runs on virtual time (docs/performance.md), so a failure is
    // the tests' or the code's, never the host's speed.
    vcan::run(workspace, options).context("ci: vcan-test failed")?;
    println!("ci: all steps passed");
    Ok(())
}
