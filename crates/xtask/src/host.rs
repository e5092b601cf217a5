//! Running host commands, finding tools, installing Debian packages and
//! listing the shared libraries a binary needs.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use anyhow::{Context as _, bail};

/// Directories searched besides `PATH` (which may be minimal under sudo or CI).
const EXTRA_DIRS: [&str; 4] = ["/usr/sbin", "/sbin", "/usr/bin", "/bin"];

/// The path of executable `name` in `PATH` or the usual system directories.
pub fn find_tool(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(EXTRA_DIRS.iter().map(PathBuf::from))
        .map(|dir| dir.join(name))
        .find(|candidate| is_executable(candidate))
}

fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt as _;
    path.metadata()
        .is_ok_and(|meta| meta.is_file() && meta.permissions().mode() & 0o111 != 0)
}

/// A short display form of a command, for messages.
pub fn describe(command: &Command) -> String {
    let mut text = command.get_program().to_string_lossy().into_owned();
    for arg in command.get_args() {
        text.push(' ');
        text.push_str(&arg.to_string_lossy());
    }
    text
}

/// Runs `command` to completion with captured output; fails with its output
/// unless it exits successfully.
pub fn run_captured(command: &mut Command) -> anyhow::Result<Output> {
    let output = command
        .output()
        .with_context(|| format!("cannot run `{}`", describe(command)))?;
    if !output.status.success() {
        bail!(
            "`{}` failed ({}):\n{}{}",
            describe(command),
            output.status,
            tail(&output.stdout),
            tail(&output.stderr)
        );
    }
    Ok(output)
}

/// The last lines of a command's output, for error messages.
fn tail(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.len().saturating_sub(20);
    lines[start..]
        .iter()
        .map(|line| format!("  {line}\n"))
        .collect()
}

/// Runs `apt-get` with `args`, non-interactively.
fn apt_get<I, S>(args: I) -> anyhow::Result<Output>
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    run_captured(
        Command::new("apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive"),
    )
}

/// Runs `apt-get update`.
pub fn apt_update() -> anyhow::Result<()> {
    println!("vcan-test: apt-get update ...");
    apt_get(["update", "-q"]).map(drop)
}

/// Runs `action`; if it fails, runs `apt-get update` once and retries, since a
/// stale or missing package list is the usual cause.
pub fn with_apt_update_retry<T>(
    mut action: impl FnMut() -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    match action() {
        Ok(value) => Ok(value),
        Err(first) => {
            apt_update().with_context(|| format!("after: {first:#}"))?;
            action()
        }
    }
}

/// Makes sure each `(tool, package)` tool exists, installing the packages of
/// the missing ones with `apt-get install`.
pub fn ensure_tools(needed: &[(&str, &str)]) -> anyhow::Result<()> {
    let missing: Vec<&str> = needed
        .iter()
        .filter(|(tool, _)| find_tool(tool).is_none())
        .map(|&(_, package)| package)
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    println!("vcan-test: installing {} ...", missing.join(" "));
    with_apt_update_retry(|| {
        apt_get(
            ["install", "-y", "-q", "--no-install-recommends"]
                .into_iter()
                .chain(missing.iter().copied()),
        )
    })
    .context("cannot install the packages the vcan tests need (apt-get must run as root)")?;
    for (tool, package) in needed {
        if find_tool(tool).is_none() {
            bail!("{tool} is still missing after installing package {package}");
        }
    }
    Ok(())
}

/// The shared libraries (absolute paths) that `binary` loads, per `ldd`;
/// empty for a static binary.
pub fn shared_libraries(binary: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let output = Command::new("ldd")
        .arg(binary)
        .output()
        .context("cannot run ldd")?;
    let text = String::from_utf8_lossy(&output.stdout);
    let errors = String::from_utf8_lossy(&output.stderr);
    if !output.status.success() {
        if text.contains("not a dynamic executable") || errors.contains("not a dynamic executable")
        {
            return Ok(Vec::new());
        }
        bail!("ldd {} failed: {}", binary.display(), errors.trim());
    }
    parse_ldd(&text).with_context(|| format!("ldd {}", binary.display()))
}

fn parse_ldd(text: &str) -> anyhow::Result<Vec<PathBuf>> {
    let mut libraries = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.contains("statically linked") {
            continue;
        }
        let path = match line.split_once("=>") {
            Some((name, target)) => {
                let target = target.trim();
                if target.starts_with("not found") {
                    bail!("library {} not found", name.trim());
                }
                target.split_whitespace().next()
            }
            None => line.split_whitespace().next(),
        };
        if let Some(path) = path.filter(|path| path.starts_with('/')) {
            libraries.push(PathBuf::from(path));
        }
    }
    Ok(libraries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ldd_output_lists_absolute_library_paths() {
        let text = "\tlinux-vdso.so.1 (0x00007ffc6d9f2000)\n\
                    \tlibgcc_s.so.1 => /lib/x86_64-linux-gnu/libgcc_s.so.1 (0x00007f0a1c000000)\n\
                    \tlibc.so.6 => /lib/x86_64-linux-gnu/libc.so.6 (0x00007f0a1be00000)\n\
                    \t/lib64/ld-linux-x86-64.so.2 (0x00007f0a1c0a0000)\n";
        let libraries = parse_ldd(text).expect("parses");
        assert_eq!(
            libraries,
            [
                PathBuf::from("/lib/x86_64-linux-gnu/libgcc_s.so.1"),
                PathBuf::from("/lib/x86_64-linux-gnu/libc.so.6"),
                PathBuf::from("/lib64/ld-linux-x86-64.so.2"),
            ]
        );
    }

    #[test]
    fn ldd_missing_library_is_an_error() {
        let error = parse_ldd("\tlibfoo.so.1 => not found\n").expect_err("missing library");
        assert_eq!(error.to_string(), "library libfoo.so.1 not found");
    }

    #[test]
    fn ldd_of_this_test_binary_names_libc() {
        let me = std::env::current_exe().expect("own path");
        let libraries = shared_libraries(&me).expect("ldd works");
        assert!(
            libraries
                .iter()
                .any(|lib| lib.to_string_lossy().contains("libc.so")),
            "{libraries:?}"
        );
    }

    #[test]
    fn tools_are_found_in_path() {
        assert!(find_tool("sh").is_some());
        assert_eq!(find_tool("surely-no-such-tool-here"), None);
    }

    #[test]
    fn failing_command_reports_its_output() {
        let error = run_captured(Command::new("sh").args(["-c", "echo oops >&2; exit 3"]))
            .expect_err("exit 3");
        let message = format!("{error:#}");
        assert!(message.starts_with("`sh -c echo oops >&2; exit 3` failed (exit status: 3)"));
        assert!(message.contains("oops"));
    }
}
