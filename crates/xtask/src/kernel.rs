//! Fetches a stock Debian kernel and the CAN modules the VM needs, once, into
//! a cache directory.

use std::fs;
use std::io::Write as _;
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

impl Kernel {
    /// The image to boot: the uncompressed ELF inside `vmlinuz` (unpacked into
    /// `vmlinux` beside it, once) if it has a PVH entry, which QEMU boots
    /// directly, else `vmlinuz`. Under TCG with virtual time the guest's own
    /// decompression of its kernel took about half the wall time of a boot.
    pub fn image(&self) -> anyhow::Result<PathBuf> {
        let vmlinux = self.vmlinuz.with_file_name("vmlinux");
        if vmlinux.exists() {
            return Ok(vmlinux);
        }
        let bz = fs::read(&self.vmlinuz)
            .with_context(|| format!("cannot read {}", self.vmlinuz.display()))?;
        let Some(elf) = unpack_bzimage(&bz)? else {
            return Ok(self.vmlinuz.clone());
        };
        let partial = vmlinux.with_extension(format!("partial-{}", std::process::id()));
        fs::write(&partial, elf).with_context(|| format!("cannot write {}", partial.display()))?;
        fs::rename(&partial, &vmlinux)
            .with_context(|| format!("cannot rename {}", partial.display()))?;
        Ok(vmlinux)
    }
}

/// The ELF kernel in a bzImage compressed with xz (Debian's) or gzip, if it has a
/// PVH entry note; `None` otherwise.
fn unpack_bzimage(bz: &[u8]) -> anyhow::Result<Option<Vec<u8>>> {
    let formats: [(&[u8], &str, &[&str]); 2] = [
        (b"\xfd7zXZ\x00", "xz", &["-dc", "--single-stream"]),
        (b"\x1f\x8b\x08\x00", "gzip", &["-dc"]),
    ];
    for (magic, tool, args) in formats {
        let Some(at) = bz.windows(magic.len()).position(|w| w == magic) else {
            continue;
        };
        let mut child = Command::new(tool)
            .args(args)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .with_context(|| format!("cannot run {tool}"))?;
        let mut stdin = child.stdin.take().context("stdin")?;
        let payload = bz[at..].to_vec();
        // Written from a thread: the tool's output would fill its pipe first.
        let writer = std::thread::spawn(move || stdin.write_all(&payload));
        let output = child.wait_with_output()?;
        // gzip exits 2 for the bzImage's trailing bytes ("trailing garbage ignored").
        let _ = writer.join();
        if has_pvh_note(&output.stdout) {
            return Ok(Some(output.stdout));
        }
    }
    Ok(None)
}

/// Whether `elf` is a 64-bit little-endian ELF with a Xen `PHYS32_ENTRY` note
/// (type 18), the PVH entry point QEMU boots an uncompressed kernel through.
fn has_pvh_note(elf: &[u8]) -> bool {
    let u16_at = |at: usize| {
        elf.get(at..at + 2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
    };
    let u32_at = |at: usize| {
        elf.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let u64_at = |at: usize| {
        elf.get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_le_bytes)
    };
    if elf.get(..6) != Some(b"\x7fELF\x02\x01".as_slice()) {
        return false;
    }
    let (Some(phoff), Some(phentsize), Some(phnum)) = (u64_at(0x20), u16_at(0x36), u16_at(0x38))
    else {
        return false;
    };
    (0..usize::from(phnum)).any(|i| {
        let header = usize::try_from(phoff).unwrap_or(usize::MAX) + i * usize::from(phentsize);
        // PT_NOTE: walk its notes (namesz, descsz, type, name, desc; 4-byte aligned).
        let (Some(4), Some(offset), Some(size)) =
            (u32_at(header), u64_at(header + 8), u64_at(header + 32))
        else {
            return false;
        };
        let (mut at, end) = (offset as usize, (offset + size) as usize);
        while at + 12 <= end {
            let (Some(namesz), Some(descsz), Some(kind)) =
                (u32_at(at), u32_at(at + 4), u32_at(at + 8))
            else {
                return false;
            };
            if kind == 18 && elf.get(at + 12..at + 15) == Some(b"Xen".as_slice()) {
                return true;
            }
            at += 12 + (namesz as usize).div_ceil(4) * 4 + (descsz as usize).div_ceil(4) * 4;
        }
        false
    })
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

    /// A 64-bit ELF header, one PT_NOTE program header, and the notes (`kinds`,
    /// each with the name "Xen" and four bytes of data).
    fn elf_with_notes(kinds: &[u32]) -> Vec<u8> {
        let mut notes = Vec::new();
        for kind in kinds {
            for word in [4u32, 4, *kind] {
                notes.extend_from_slice(&word.to_le_bytes());
            }
            notes.extend_from_slice(b"Xen\0\x01\x02\x03\x04");
        }
        let mut elf = vec![0u8; 0x40 + 0x38];
        elf[..6].copy_from_slice(b"\x7fELF\x02\x01");
        elf[0x20..0x28].copy_from_slice(&0x40u64.to_le_bytes());
        elf[0x36..0x38].copy_from_slice(&0x38u16.to_le_bytes());
        elf[0x38..0x3a].copy_from_slice(&1u16.to_le_bytes());
        elf[0x40..0x44].copy_from_slice(&4u32.to_le_bytes());
        let notes_at = elf.len() as u64;
        elf[0x48..0x50].copy_from_slice(&notes_at.to_le_bytes());
        elf[0x60..0x68].copy_from_slice(&(notes.len() as u64).to_le_bytes());
        elf.extend_from_slice(&notes);
        elf
    }

    #[test]
    fn only_an_elf_with_a_pvh_entry_note_counts() {
        assert!(has_pvh_note(&elf_with_notes(&[6, 18])));
        assert!(!has_pvh_note(&elf_with_notes(&[6, 4])));
        assert!(!has_pvh_note(&elf_with_notes(&[18])[..0x50]));
        assert!(!has_pvh_note(b"MZ not an ELF"));
    }

    #[test]
    fn the_elf_is_unpacked_from_a_gzip_bzimage() {
        let elf = elf_with_notes(&[18]);
        let mut gzip = Command::new("gzip")
            .arg("-c")
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("gzip available");
        gzip.stdin
            .take()
            .expect("stdin")
            .write_all(&elf)
            .expect("write");
        let compressed = gzip.wait_with_output().expect("gzip").stdout;
        let mut bz = b"setup code and header".to_vec();
        bz.extend_from_slice(&compressed);
        bz.extend_from_slice(b"trailing bytes");
        assert_eq!(unpack_bzimage(&bz).expect("unpack"), Some(elf));
        assert_eq!(unpack_bzimage(b"no payload").expect("unpack"), None);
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
