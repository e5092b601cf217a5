//! `cargo xtask vcan-test`: runs the tests that need a real vcan, on the host
//! when its kernel has vcan, otherwise in a QEMU VM with a stock Debian kernel.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};

use crate::Workspace;
use crate::artifacts::{self, Built, SETUP_ENV};
use crate::host::{ensure_tools, find_tool};
use crate::initramfs::{self, Tool};
use crate::kernel;
use crate::lines::{self, End};
use crate::report::{Event, MARKER, Outcome, Report, VcanSummary};

/// Options of `vcan-test`.
#[derive(Debug, clap::Args)]
pub struct Options {
    /// Use the VM even if the host kernel has vcan.
    #[arg(long)]
    pub vm: bool,
    /// Seconds the run of one test binary may take (in the VM: its boot included, one
    /// boot per binary): a guard against a hung guest, not a measurement. The guest
    /// runs on virtual time, so a busy host makes it slower in wall time, never late
    /// (docs/performance.md has the times).
    #[arg(long, default_value_t = 600)]
    pub timeout: u64,
    /// Run only this test binary (`vcan`, `link`, `daemon`, `plant`); repeat for more.
    #[arg(long = "test", value_name = "NAME")]
    pub tests: Vec<String>,
}

/// The environment variable naming candump for the tests.
const CANDUMP_ENV: &str = "EHS_CANDUMP";

/// Builds and runs the vcan tests; fails unless every test passed.
pub fn run(workspace: &Workspace, options: &Options) -> anyhow::Result<()> {
    let start = Instant::now();
    let mut built = artifacts::build(workspace)?;
    select_tests(&mut built, &options.tests)?;
    let cache = workspace.target_dir.join("vcan-vm");
    fs::create_dir_all(&cache).with_context(|| format!("cannot create {}", cache.display()))?;
    let timeout = Duration::from_secs(options.timeout);

    let host_problem = if options.vm {
        Some("--vm given".to_owned())
    } else {
        host_vcan(built.extra(SETUP_ENV)?).err()
    };
    let (summary, log) = match host_problem {
        None => {
            println!("vcan-test: host kernel has vcan: running the tests on the host");
            run_on_host(&built, &cache, timeout)?
        }
        Some(reason) => {
            println!("vcan-test: running the tests in a QEMU VM ({reason})");
            run_in_vm(&built, &cache, timeout)?
        }
    };
    finish(&summary, &log, start)
}

/// Ok if vcan0 and vcan1 exist (or could be created) on the host; else why not.
fn host_vcan(setup: &Path) -> Result<(), String> {
    if let Some(modprobe) = find_tool("modprobe") {
        // Best effort: the modules may be built in, or absent.
        let _ = Command::new(modprobe)
            .args(["-q", "-a", "can-raw", "vcan"])
            .output();
    }
    let output = Command::new(setup)
        .output()
        .map_err(|error| format!("cannot run {}: {error}", setup.display()))?;
    if output.status.success() {
        return Ok(());
    }
    let errors = String::from_utf8_lossy(&output.stderr);
    Err(format!("host has no vcan: {}", errors.trim()))
}

/// Keeps only the test binaries named in `names` (all when it is empty).
fn select_tests(built: &mut Built, names: &[String]) -> anyhow::Result<()> {
    if let Some(unknown) = names
        .iter()
        .find(|name| !built.tests.iter().any(|t| &t.name == *name))
    {
        let known: Vec<&str> = built.tests.iter().map(|t| t.name.as_str()).collect();
        bail!(
            "--test {unknown}: no such vcan test (there are: {})",
            known.join(", ")
        );
    }
    if !names.is_empty() {
        built.tests.retain(|t| names.contains(&t.name));
    }
    Ok(())
}

fn run_on_host(
    built: &Built,
    cache: &Path,
    timeout: Duration,
) -> anyhow::Result<(VcanSummary, PathBuf)> {
    ensure_tools(&[("candump", "can-utils")])?;
    let candump = find_tool("candump").context("candump not found")?;
    let log_path = cache.join("host.log");
    let mut log = fs::File::create(&log_path)?;
    let mut report = Report::default();
    for test in &built.tests {
        let mut feed = |line: &str| {
            // A failed log write must not hide test results.
            let _ = writeln!(log, "{line}");
            print_event(report.line(line));
        };
        feed(&format!("{MARKER} BEGIN {}", test.name));
        let mut command = Command::new(&test.path);
        command
            .args(["--test-threads=1", "--color=never"])
            .env(CANDUMP_ENV, &candump)
            .envs(built.extras.iter().map(|(var, exe)| (var, &exe.path)));
        let end = lines::run(&mut command, timeout, |line| {
            feed(line);
            false
        })?;
        match end {
            End::Exited(status) => {
                feed(&format!(
                    "{MARKER} END {} {}",
                    test.name,
                    status.code().unwrap_or(-1)
                ));
            }
            End::TimedOut => {
                feed(&format!(
                    "{MARKER} FATAL {} did not finish within the {} s timeout",
                    test.name,
                    timeout.as_secs()
                ));
                break;
            }
        }
    }
    if report.fatal().is_none() {
        report.line(&format!("{MARKER} DONE"));
    }
    Ok((report.finish(), log_path))
}

fn run_in_vm(
    built: &Built,
    cache: &Path,
    timeout: Duration,
) -> anyhow::Result<(VcanSummary, PathBuf)> {
    ensure_tools(&[
        ("qemu-system-x86_64", "qemu-system-x86"),
        ("busybox", "busybox-static"),
        ("candump", "can-utils"),
    ])?;
    let tool = |name: &str| find_tool(name).with_context(|| format!("{name} not found"));
    let kernel = kernel::ensure(cache)?;
    let candump = Tool {
        env: CANDUMP_ENV,
        path: tool("candump")?,
    };
    let initrd = initramfs::build(cache, &kernel, built, &tool("busybox")?, &[candump])?;
    let size = fs::metadata(&initrd)?.len();
    println!(
        "vcan-test: {} ({}), initramfs {} MiB; one VM boot per test binary, {} s each at most",
        qemu_version(&tool("qemu-system-x86_64")?),
        kernel.package,
        size.div_ceil(1 << 20),
        timeout.as_secs()
    );
    let log_path = cache.join("guest.log");
    let mut log = fs::File::create(&log_path)?;
    let image = kernel.image()?;
    let mut summary = VcanSummary::default();
    let mut result = Ok(());
    for test in &built.tests {
        let mut qemu = Command::new(tool("qemu-system-x86_64")?);
        qemu.args(QEMU_ARGS)
            .arg("-kernel")
            .arg(&image)
            .arg("-initrd")
            .arg(&initrd)
            .arg("-append")
            .arg(format!(
                "{KERNEL_ARGS} {}={}",
                initramfs::TEST_ENV,
                test.name
            ));
        match boot(&mut qemu, &test.name, timeout, &mut log) {
            Ok(one) => summary.merge(one),
            Err(error) => {
                result = Err(error);
                break;
            }
        }
    }
    // Remove the archive even if qemu could not run.
    let removed = fs::remove_file(&initrd);
    result?;
    removed.with_context(|| format!("cannot remove {}", initrd.display()))?;
    Ok((summary, log_path))
}

/// QEMU's options besides the kernel, the initramfs and its command line.
///
/// Virtual time: `-icount shift=0,sleep=off` (which needs the single-threaded
/// TCG) runs the guest's clocks on the instructions it executes, one per
/// nanosecond, and jumps over the time the guest idles. A busy host slows the
/// guest down in wall time but cannot make a guest deadline late: on the
/// guest's clock every loop of the tests runs as on an idle machine. One CPU:
/// QEMU 7.2 (Debian 12) hangs at "Booting SMP configuration" with two under
/// `-icount`.
const QEMU_ARGS: &[&str] = &[
    "-accel",
    "tcg,thread=single",
    "-icount",
    "shift=0,sleep=off",
    "-smp",
    "1",
    "-m",
    "1024",
    "-nographic",
    "-no-reboot",
    "-nic",
    "none",
];

/// The guest kernel's command line (the test binary to run is added).
///
/// The TSC as the guest's clock: the kernel picks the HPET under TCG, and then
/// every clock read of the loops is a system call and an emulated device access
/// under QEMU's global lock. With the TSC the vDSO reads it in user space; the
/// vcan tests ran 3x faster (38 against 14 s). `preempt=full`: the stock
/// kernel's default is voluntary preemption, under which a SCHED_FIFO loop
/// waits for the running task to reach a preemption point in the kernel.
/// `cryptomgr.notests`: the crypto self-tests took 0.74 s of the 1.7 s the
/// guest took to boot.
const KERNEL_ARGS: &str =
    "console=ttyS0 quiet panic=-1 clocksource=tsc tsc=reliable preempt=full cryptomgr.notests";

/// One VM boot that runs the test binary `name`: its summary. Every line goes
/// to `log`; the guest's own time is printed with the wall time.
fn boot(
    qemu: &mut Command,
    name: &str,
    timeout: Duration,
    log: &mut fs::File,
) -> anyhow::Result<VcanSummary> {
    println!("vcan-test: booting a VM for {name} ...");
    let mut report = Report::default();
    let mut guest_s = None;
    let booted = Instant::now();
    let end = lines::run(qemu, timeout, |line| {
        // A failed log write must not hide test results.
        let _ = writeln!(log, "{line}");
        if let Some(uptime) = line.trim_end().strip_prefix(initramfs::UPTIME_LINE) {
            guest_s = uptime.trim().parse::<f64>().ok();
        }
        print_event(report.line(line));
        report.is_done() || report.fatal().is_some()
    })?;
    let elapsed = booted.elapsed().as_secs_f64();
    let mut summary = report.finish();
    let guest = guest_s.map_or_else(|| "?".into(), |s| format!("{s:.1}"));
    match end {
        End::Exited(status) if status.success() => {
            println!(
                "vcan-test: the VM for {name} ran and powered off in {elapsed:.1} s \
                 ({guest} s of the guest's virtual time)"
            );
        }
        End::Exited(status) => summary
            .problems
            .insert(0, format!("{name}: qemu failed ({status})")),
        End::TimedOut => summary.problems.insert(
            0,
            format!(
                "{name}: the VM did not finish within {} s (killed)",
                timeout.as_secs()
            ),
        ),
    }
    Ok(summary)
}

/// `QEMU emulator version 7.2.22 (...)`, the first line of `--version`.
fn qemu_version(qemu: &Path) -> String {
    Command::new(qemu)
        .arg("--version")
        .output()
        .ok()
        .and_then(|out| {
            let text = String::from_utf8_lossy(&out.stdout).into_owned();
            text.lines().next().map(str::to_owned)
        })
        .unwrap_or_else(|| "QEMU (unknown version)".into())
}

fn print_event(event: Option<Event>) {
    match event {
        Some(Event::Test { name, outcome }) => {
            let word = match outcome {
                Outcome::Passed => "ok",
                Outcome::Failed => "FAILED",
                Outcome::Ignored => "IGNORED",
            };
            println!("vcan-test: {word:<7} {name}");
        }
        Some(Event::Fatal(reason)) => println!("vcan-test: FATAL {reason}"),
        None => {}
    }
}

/// Prints the failures and the summary line; fails unless everything passed.
fn finish(summary: &VcanSummary, log: &Path, start: Instant) -> anyhow::Result<()> {
    for (binary, output) in &summary.failed_output {
        println!("vcan-test: ---- output of test binary {binary} ----");
        for line in output {
            println!("{line}");
        }
    }
    for problem in &summary.problems {
        println!("vcan-test: error: {problem}");
    }
    println!(
        "vcan-test: finished in {:.1} s (full log: {})",
        start.elapsed().as_secs_f64(),
        log.display()
    );
    println!(
        "vcan-test: {} passed, {} failed",
        summary.passed, summary.failed
    );
    if !summary.success() {
        bail!("vcan tests failed");
    }
    Ok(())
}
