//! Fetches a stock Debian kernel and the CAN modules the VM needs, once, into
//! a cache directory.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context as _, bail};

use crate::host::{self, run_captured, with_apt_update_retry};

/// The modules to load, in load order (vcan needs can-dev).
pub const MODULES: [&str; 4] = ["can", "can-raw", "can-dev", "vcan"];

/// Marker file written last: its presence means the cache is complete.
const COMPLETE: &str = "complete";

/// A kernel image and its CAN modules, uncompressed, in [`MODULES`] order.
pub struct Kernel {
    pub package: String,
    pub vmlinuz: PathBuf,
    pub modules: Vec<PathBuf>,
}

/// The cached kernel under `cache`, downloading and unpacking it first if needed.
pub fn ensure(cache: &Path) -> anyhow::Result<Kernel> {
    let dir = cache.join("kernel");
    if let Ok(package) = fs::read_to_string(dir.join(COMPLETE)) {
        return Ok(layout(&dir, package.trim().to_owned()));
    }
    let package = with_apt_update_retry(kernel_package)?;
    println!("vcan-test: downloading kernel {package} ...");
    let download = cache.join(format!("download-{}", std::process::id()));
    recreate_dir(&download)?;
    let deb = with_apt_update_retry(|| fetch_deb(&package, &download))?;

    println!("vcan-test: unpacking {} ...", deb.display());
    let unpacked = cache.join(format!("unpacked-{}", std::process::id()));
    recreate_dir(&unpacked)?;
    run_captured(Command::new("dpkg").arg("-x").arg(&deb).arg(&unpacked))?;

    let staging = cache.join(format!("kernel-{}", std::process::id()));
    recreate_dir(&staging)?;
    let kernel = layout(&staging, package.clone());
    let vmlinuz = find_unique(&unpacked.join("boot"), |name| name.starts_with("vmlinuz-"))?
        .with_context(|| format!("{package} has no boot/vmlinuz-*"))?;
    fs::copy(&vmlinuz, &kernel.vmlinuz)
        .with_context(|| format!("cannot copy {}", vmlinuz.display()))?;
    for (module, target) in MODULES.iter().zip(&kernel.modules) {
        let source = find_module(&unpacked, module)?
            .with_context(|| format!("{package} has no module {module}.ko (is CAN built in?)"))?;
        decompress(&source, target)?;
    }
    fs::write(staging.join(COMPLETE), &package)?;
    fs::remove_dir_all(&unpacked)?;
    fs::remove_dir_all(&download)?;
    if dir.exists() && !dir.join(COMPLETE).exists() {
        fs::remove_dir_all(&dir).with_context(|| format!("cannot remove {}", dir.display()))?;
    }
    if fs::rename(&staging, &dir).is_err() && dir.join(COMPLETE).exists() {
        // A concurrent run finished first: use its copy.
        fs::remove_dir_all(&staging)?;
    }
    let package = fs::read_to_string(dir.join(COMPLETE))
        .with_context(|| format!("cannot complete the kernel cache {}", dir.display()))?;
    Ok(layout(&dir, package.trim().to_owned()))
}

fn layout(dir: &Path, package: String) -> Kernel {
    Kernel {
        package,
        vmlinuz: dir.join("vmlinuz"),
        modules: MODULES
            .iter()
            .map(|m| dir.join(format!("{m}.ko")))
            .collect(),
    }
}

/// The exact kernel package `linux-image-amd64` depends on, e.g. `linux-image-6.1.0-48-amd64`.
fn kernel_package() -> anyhow::Result<String> {
    let output = run_captured(Command::new("apt-cache").args(["depends", "linux-image-amd64"]))?;
    parse_depends(&String::from_utf8_lossy(&output.stdout))
        .context("apt-cache depends linux-image-amd64 names no linux-image-* package")
}

fn parse_depends(text: &str) -> Option<String> {
    text.lines()
        .filter_map(|line| line.trim().strip_prefix("Depends: "))
        .map(str::trim)
        .find(|name| {
            name.starts_with("linux-image-")
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '.' | '+'))
        })
        .map(str::to_owned)
}

/// Downloads exactly `package` (an exact name, never a pattern) into `dir`.
fn fetch_deb(package: &str, dir: &Path) -> anyhow::Result<PathBuf> {
    // `name=version` can only ever match that one package.
    let output =
        run_captured(Command::new("apt-cache").args(["show", "--no-all-versions", package]))?;
    let version = String::from_utf8_lossy(&output.stdout)
        .lines()
        .find_map(|line| line.strip_prefix("Version: ").map(|v| v.trim().to_owned()))
        .with_context(|| format!("apt-cache show {package} gives no version"))?;
    run_captured(
        Command::new("apt-get")
            .args(["download", "-q", &format!("{package}={version}")])
            .current_dir(dir),
    )?;
    let prefix = format!("{package}_");
    find_unique(dir, |name| {
        name.starts_with(&prefix) && name.ends_with(".deb")
    })?
    .with_context(|| {
        format!(
            "apt-get download left no {prefix}*.deb in {}",
            dir.display()
        )
    })
}

/// The one file directly in `dir` whose name satisfies `wanted`, if any.
fn find_unique(dir: &Path, wanted: impl Fn(&str) -> bool) -> anyhow::Result<Option<PathBuf>> {
    let mut found = Vec::new();
    for entry in fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let entry = entry?;
        if entry.file_name().to_str().is_some_and(&wanted) {
            found.push(entry.path());
        }
    }
    match found.len() {
        0 => Ok(None),
        1 => Ok(found.pop()),
        _ => bail!("several candidates in {}: {found:?}", dir.display()),
    }
}

/// Finds `<module>.ko`, `.ko.xz`, `.ko.zst` or `.ko.gz` anywhere below `root`.
fn find_module(root: &Path, module: &str) -> anyhow::Result<Option<PathBuf>> {
    let names: Vec<String> = ["", ".xz", ".zst", ".gz"]
        .iter()
        .map(|suffix| format!("{module}.ko{suffix}"))
        .collect();
    let mut found = Vec::new();
    let mut pending = vec![root.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))? {
            let entry = entry?;
            let kind = entry.file_type()?;
            if kind.is_dir() {
                pending.push(entry.path());
            } else if entry
                .file_name()
                .to_str()
                .is_some_and(|n| names.iter().any(|m| m == n))
            {
                found.push(entry.path());
            }
        }
    }
    match found.len() {
        0 => Ok(None),
        1 => Ok(found.pop()),
        _ => bail!("module {module} found several times: {found:?}"),
    }
}

/// Copies a kernel module to `target`, decompressing `.xz`, `.zst` or `.gz`.
fn decompress(source: &Path, target: &Path) -> anyhow::Result<()> {
    let tool = match source.extension().and_then(|ext| ext.to_str()) {
        Some("ko") => {
            fs::copy(source, target)
                .with_context(|| format!("cannot copy {}", source.display()))?;
            return Ok(());
        }
        Some("xz") => ("xz", "xz-utils"),
        Some("zst") => ("zstd", "zstd"),
        Some("gz") => ("gzip", "gzip"),
        _ => bail!("unknown module format: {}", source.display()),
    };
    host::ensure_tools(&[tool])?;
    let output = run_captured(Command::new(tool.0).arg("-dc").arg(source))?;
    fs::write(target, output.stdout).with_context(|| format!("cannot write {}", target.display()))
}

fn recreate_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() {
        fs::remove_dir_all(dir).with_context(|| format!("cannot remove {}", dir.display()))?;
    }
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exact_dependency_is_picked() {
        let text = "linux-image-amd64\n  Depends: linux-image-6.1.0-48-amd64\n";
        assert_eq!(
            parse_depends(text).as_deref(),
            Some("linux-image-6.1.0-48-amd64")
        );
        let trixie = "linux-image-amd64\n  Depends: linux-image-6.12.38+deb13-amd64\n";
        assert_eq!(
            parse_depends(trixie).as_deref(),
            Some("linux-image-6.12.38+deb13-amd64")
        );
    }

    #[test]
    fn patterns_and_other_packages_are_refused() {
        assert_eq!(
            parse_depends("  Depends: linux-image-6.1.0-*-amd64\n"),
            None
        );
        assert_eq!(parse_depends("  Depends: <linux-image-virtual>\n"), None);
        assert_eq!(
            parse_depends("  Recommends: linux-image-6.1.0-48-amd64\n"),
            None
        );
        assert_eq!(parse_depends("  Depends: firmware-linux-free\n"), None);
    }

    #[test]
    fn compressed_modules_are_found_and_decompressed() {
        let root = std::env::temp_dir().join(format!("xtask-kernel-test-{}", std::process::id()));
        let deep = root.join("lib/modules/6.12.0/kernel/net/can");
        fs::create_dir_all(&deep).expect("temp dir");
        let plain = deep.join("can.ko");
        fs::write(&plain, b"\x7fELF module bytes").expect("write");
        // gzip is essential on Debian; .xz and .zst take the same path.
        run_captured(Command::new("gzip").arg("-k").arg(&plain)).expect("gzip available");
        fs::remove_file(&plain).expect("remove");

        let found = find_module(&root, "can").expect("search").expect("found");
        assert_eq!(found, deep.join("can.ko.gz"));
        assert_eq!(find_module(&root, "vcan").expect("search"), None);
        let target = root.join("can.ko");
        decompress(&found, &target).expect("decompress");
        assert_eq!(fs::read(&target).expect("read"), b"\x7fELF module bytes");
        fs::remove_dir_all(&root).expect("cleanup");
    }
}
