//! `cargo xtask deb`: the Debian package `ehsd` in `target/debian/`, made by cargo-deb
//! from the `[package.metadata.deb]` of `crates/ehsd/Cargo.toml` (docs/realtime.md).
//!
//! It installs cargo-deb if missing (`cargo install cargo-deb --locked`), builds the
//! release binaries the package holds, generates its conffile from `config/ehsd.toml`
//! (the one source: the repository has no second copy) and runs `cargo deb --no-build`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context as _, bail};

use crate::Workspace;
use crate::host::describe;

/// Options of `cargo xtask deb`.
#[derive(Debug, clap::Args)]
pub struct Options {
    /// The package's Maintainer field, "NAME <EMAIL>" (default: the one in
    /// crates/ehsd/Cargo.toml).
    #[arg(long)]
    maintainer: Option<String>,
}

/// The cargo packages whose release binaries the Debian package holds: ehsd, ehsctl,
/// ehs-sim and ehs-node.
const PACKAGES: [&str; 4] = ["ehsd", "ehs-socket", "ehs-sim", "ehs-node"];

/// The group of the operators that `systemd/ehsd.sysusers` creates, set as
/// `[daemon] operator_group` in the packaged config.
const OPERATOR_GROUP: &str = "ehsd-operator";

/// The generated conffile, relative to the release directory: the asset
/// `target/release/deb/ehsd.toml` of the package metadata.
const CONFFILE: &str = "deb/ehsd.toml";

/// The Debian changelog, whose newest entry names the package's version.
const CHANGELOG: &str = "systemd/debian/changelog";

/// Builds the package; prints the path of the `.deb`.
pub fn run(workspace: &Workspace, options: &Options) -> anyhow::Result<()> {
    check_changelog(workspace)?;
    ensure_cargo_deb(workspace)?;
    let mut build = workspace.cargo();
    build.args(["build", "--release"]);
    for package in PACKAGES {
        build.args(["-p", package]);
    }
    run_step(&mut build)?;
    let source = workspace.root.join("config/ehsd.toml");
    let text = std::fs::read_to_string(&source)
        .with_context(|| format!("cannot read {}", source.display()))?;
    let packaged = packaged_config(&text).with_context(|| format!("{}", source.display()))?;
    let conffile = workspace.target_dir.join("release").join(CONFFILE);
    write_file(&conffile, &packaged)?;
    println!(
        "deb: {} from {} ([daemon] operator_group = \"{OPERATOR_GROUP}\")",
        conffile.display(),
        source.display()
    );
    let deb = cargo_deb(workspace, options)?;
    println!("deb: built {}", deb.display());
    Ok(())
}

/// Fails unless the newest entry of [`CHANGELOG`] is the version cargo-deb gives the
/// package: the ehsd crate's version with the revision 1.
fn check_changelog(workspace: &Workspace) -> anyhow::Result<()> {
    let output = crate::host::run_captured(workspace.cargo().args([
        "metadata",
        "--format-version",
        "1",
        "--no-deps",
    ]))?;
    let metadata: serde_json::Value =
        serde_json::from_slice(&output.stdout).context("cannot parse cargo metadata")?;
    let version = metadata["packages"]
        .as_array()
        .and_then(|packages| packages.iter().find(|package| package["name"] == "ehsd"))
        .and_then(|package| package["version"].as_str())
        .context("cargo metadata names no package ehsd with a version")?;
    let expected = format!("{version}-1");
    let path = workspace.root.join(CHANGELOG);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let newest = changelog_version(&text).with_context(|| format!("{}", path.display()))?;
    if newest != expected {
        bail!(
            "{}: the newest entry is {newest}, the package is {expected}: add an entry for \
             {expected} at the top (dch -v {expected})",
            path.display()
        );
    }
    Ok(())
}

/// The version of the newest entry of a Debian changelog of the package ehsd, from its
/// first line `ehsd (VERSION) DISTRIBUTION; urgency=...`.
fn changelog_version(text: &str) -> anyhow::Result<&str> {
    let first = text.lines().next().unwrap_or_default();
    let version = first
        .strip_prefix("ehsd (")
        .and_then(|rest| rest.split_once(')'))
        .map(|(version, _)| version.trim())
        .filter(|version| !version.is_empty());
    version.with_context(|| {
        format!(
            "the first line should read `ehsd (VERSION) unstable; urgency=medium`, not {first:?}"
        )
    })
}

/// Makes `cargo deb` available, installing cargo-deb from crates.io if it is missing.
fn ensure_cargo_deb(workspace: &Workspace) -> anyhow::Result<()> {
    if cargo_deb_version(workspace).is_some() {
        return Ok(());
    }
    println!("deb: cargo-deb not found: cargo install cargo-deb --locked (a few minutes)");
    let mut install = workspace.cargo();
    install.args(["install", "cargo-deb", "--locked"]);
    run_step(&mut install).context(
        "cannot install cargo-deb (it needs crates.io and a C compiler); install it by hand \
         with `cargo install cargo-deb --locked` and run `cargo xtask deb` again",
    )?;
    match cargo_deb_version(workspace) {
        Some(version) => {
            println!("deb: installed {version}");
            Ok(())
        }
        None => bail!(
            "cargo-deb was installed but `cargo deb --version` still fails: is cargo's bin \
             directory (~/.cargo/bin) in PATH?"
        ),
    }
}

/// `cargo deb --version`'s answer, or `None` where the subcommand is missing.
fn cargo_deb_version(workspace: &Workspace) -> Option<String> {
    let output = workspace
        .cargo()
        .args(["deb", "--version"])
        .stderr(Stdio::null())
        .output()
        .ok()?;
    output
        .status
        .success()
        .then(|| String::from_utf8_lossy(&output.stdout).trim().to_owned())
}

/// Runs cargo-deb on the built binaries; returns the path of the `.deb` it wrote.
fn cargo_deb(workspace: &Workspace, options: &Options) -> anyhow::Result<PathBuf> {
    let mut command = workspace.cargo();
    command.args(["deb", "-p", "ehsd", "--no-build"]);
    if let Some(maintainer) = &options.maintainer {
        command.args(["--maintainer", maintainer]);
    }
    println!("deb: {}", describe(&command));
    // cargo-deb prints the path of the package on stdout, warnings on stderr.
    let output = command
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("cannot run `{}`", describe(&command)))?;
    if !output.status.success() {
        bail!(
            "`{}` failed ({}): see its messages above",
            describe(&command),
            output.status
        );
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let deb = stdout
        .lines()
        .map(str::trim)
        .rfind(|line| line.ends_with(".deb"))
        .map(PathBuf::from)
        .with_context(|| format!("cargo deb printed no .deb path: {stdout:?}"))?;
    if !deb.is_file() {
        bail!("cargo deb reported {}, which does not exist", deb.display());
    }
    Ok(deb)
}

/// Runs a cargo step with its output shown; fails unless it succeeds.
fn run_step(command: &mut Command) -> anyhow::Result<()> {
    println!("deb: {}", describe(command));
    let status = command
        .status()
        .with_context(|| format!("cannot run `{}`", describe(command)))?;
    if !status.success() {
        bail!("`{}` failed ({status})", describe(command));
    }
    Ok(())
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// The packaged config: `text` (config/ehsd.toml) with its `[daemon]` line
/// `operator_group = ""` set to [`OPERATOR_GROUP`], everything else (comments,
/// alignment) unchanged. Refuses a config without exactly one such line, or one that
/// already names a group, so that a changed repository config cannot silently ship
/// without the operators' group.
fn packaged_config(text: &str) -> anyhow::Result<String> {
    text.parse::<toml::Table>()
        .context("not valid TOML before the operator group was set")?;
    let mut table = String::new();
    let mut replaced = 0_usize;
    let mut lines = Vec::new();
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim_start();
        if let Some(header) = trimmed.strip_prefix('[') {
            let end = header.find(']').unwrap_or(header.len());
            header[..end]
                .trim_matches(['[', ' '])
                .clone_into(&mut table);
        }
        let setting = trimmed
            .split_once('=')
            .filter(|(key, _)| key.trim() == "operator_group");
        let Some((key, value)) = setting.filter(|_| table == "daemon") else {
            lines.push(line.to_owned());
            continue;
        };
        let Some(rest) = value.trim_start().strip_prefix("\"\"") else {
            bail!(
                "[daemon] operator_group is already set ({}); the package sets it to \
                 \"{OPERATOR_GROUP}\": keep operator_group = \"\" in the repository's config",
                value.trim()
            );
        };
        let indent = &line[..line.len() - trimmed.len()];
        lines.push(format!("{indent}{key}= \"{OPERATOR_GROUP}\"{rest}"));
        replaced += 1;
    }
    if replaced != 1 {
        bail!(
            "expected one line `operator_group = \"\"` in [daemon], found {replaced}: the \
             package sets it to \"{OPERATOR_GROUP}\""
        );
    }
    let packaged = lines.concat();
    let parsed: toml::Table = packaged
        .parse()
        .context("not valid TOML after the operator group was set")?;
    let group = parsed
        .get("daemon")
        .and_then(|daemon| daemon.get("operator_group"))
        .and_then(toml::Value::as_str);
    if group != Some(OPERATOR_GROUP) {
        bail!("[daemon] operator_group reads {group:?} after it was set to {OPERATOR_GROUP}");
    }
    Ok(packaged)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_the_operator_group_and_keeps_the_rest() {
        let text = "# head\n[daemon]\nsocket_group = \"\"\n\
                    operator_group = \"\"      # comment (\"\" = none)\n[sim]\nplant_file = \"\"\n";
        let packaged = packaged_config(text).expect("packaged");
        assert_eq!(
            packaged,
            "# head\n[daemon]\nsocket_group = \"\"\n\
             operator_group = \"ehsd-operator\"      # comment (\"\" = none)\n[sim]\nplant_file = \"\"\n"
        );
    }

    #[test]
    fn the_repository_config_gets_the_group() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ehsd.toml");
        let text = std::fs::read_to_string(path).expect("config/ehsd.toml");
        let packaged = packaged_config(&text).expect("packaged");
        let changed: Vec<(&str, &str)> = text
            .lines()
            .zip(packaged.lines())
            .filter(|(before, after)| before != after)
            .collect();
        assert_eq!(changed.len(), 1, "{changed:?}");
        assert!(
            changed[0]
                .1
                .starts_with("operator_group = \"ehsd-operator\"")
        );
        assert_eq!(text.lines().count(), packaged.lines().count());
    }

    #[test]
    fn a_config_without_the_line_is_refused() {
        let error = packaged_config("[daemon]\nsocket_group = \"\"\n").expect_err("no line");
        assert!(error.to_string().contains("found 0"), "{error}");
    }

    #[test]
    fn operator_group_outside_daemon_or_commented_out_does_not_count() {
        let text = "[sim]\noperator_group = \"\"\n[daemon]\n# operator_group = \"\"\n";
        let error = packaged_config(text).expect_err("not in [daemon]");
        assert!(error.to_string().contains("found 0"), "{error}");
    }

    #[test]
    fn a_group_already_set_is_refused() {
        let error =
            packaged_config("[daemon]\noperator_group = \"wheel\"\n").expect_err("already set");
        assert!(
            error.to_string().contains("already set (\"wheel\")"),
            "{error}"
        );
    }

    #[test]
    fn the_changelog_version_is_read_from_its_first_line() {
        let text = "ehsd (0.2.0-1) unstable; urgency=medium\n\n  * x\n\n -- a <b>  date\n";
        assert_eq!(changelog_version(text).expect("version"), "0.2.0-1");
        let error = changelog_version("other (1.0) unstable; urgency=low\n").expect_err("name");
        assert!(error.to_string().contains("should read"), "{error}");
        assert!(changelog_version("").is_err());
    }

    #[test]
    fn the_repository_changelog_names_a_version() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(CHANGELOG);
        let text = std::fs::read_to_string(path).expect("the changelog");
        let version = changelog_version(&text).expect("version");
        assert_eq!(version, format!("{}-1", env!("CARGO_PKG_VERSION")));
    }

    #[test]
    fn invalid_toml_is_refused() {
        let error = packaged_config("[daemon\noperator_group = \"\"\n").expect_err("invalid");
        assert!(error.to_string().contains("not valid TOML"), "{error}");
    }
}
