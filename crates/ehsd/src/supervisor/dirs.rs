//! The directories of every file a run writes (control socket and its lock, telemetry
//! CSV, MCAP recording, black boxes, summary, plots), created before the daemon opens any
//! of them: a fresh clone has no `out/`. Each directory created is logged once, naming
//! the setting that asked for it (a typo in a path shows up in the log); one that cannot
//! be created is a refused start naming the directory and the setting.

use std::io;
use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use ehs_config::Config;
use tracing::info;

/// Where a directory is needed, and for which setting.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NeededDir {
    /// The directory.
    pub dir: PathBuf,
    /// The setting that names it, e.g. `[daemon] socket_path` or `--summary`.
    pub setting: &'static str,
}

/// The files of a run that come from the command line rather than the configuration.
#[derive(Clone, Copy, Debug, Default)]
pub struct CommandLineFiles<'a> {
    /// `--summary FILE`.
    pub summary: Option<&'a Path>,
    /// `--plots DIR` (the directory itself).
    pub plots: Option<&'a Path>,
    /// `--mcap FILE` (instead of `[telemetry] mcap_path`).
    pub mcap: Option<&'a Path>,
}

/// Every directory the run will write into, in the order the run opens them.
pub fn needed(config: &Config, cli: CommandLineFiles<'_>) -> Vec<NeededDir> {
    let parent = |path: &Path| {
        path.parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map(Path::to_path_buf)
    };
    let mut dirs = Vec::new();
    let mut add = |dir: Option<PathBuf>, setting: &'static str| {
        if let Some(dir) = dir {
            dirs.push(NeededDir { dir, setting });
        }
    };
    add(
        parent(Path::new(&config.daemon.socket_path)),
        "[daemon] socket_path",
    );
    let t = &config.telemetry;
    add(
        Some(&t.csv_path)
            .filter(|p| !p.is_empty())
            .and_then(|p| parent(Path::new(p))),
        "[telemetry] csv_path",
    );
    match cli.mcap {
        Some(path) => add(parent(path), "--mcap"),
        None => add(
            Some(&t.mcap_path)
                .filter(|p| !p.is_empty())
                .and_then(|p| parent(Path::new(p))),
            "[telemetry] mcap_path",
        ),
    }
    add(
        Some(PathBuf::from(&config.safety.black_box_dir)).filter(|d| !d.as_os_str().is_empty()),
        "[safety] black_box_dir",
    );
    add(cli.summary.and_then(parent), "--summary");
    add(cli.plots.map(Path::to_path_buf), "--plots");
    dirs
}

/// Creates every missing directory of `dirs` (parents first), logging each one created
/// once; the directories created, in order.
pub fn create(dirs: &[NeededDir]) -> Result<Vec<PathBuf>> {
    let mut created = Vec::new();
    for needed in dirs {
        for dir in missing_ancestors(&needed.dir) {
            match std::fs::create_dir(&dir) {
                Ok(()) => {
                    info!(dir = %dir.display(), setting = needed.setting, "created the directory {} for {}", dir.display(), needed.setting);
                    created.push(dir);
                }
                // Created meanwhile (another setting's, or another process).
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && dir.is_dir() => {}
                Err(e) => {
                    return Err(anyhow!(
                        "{}: cannot create the directory {}: {e}",
                        needed.setting,
                        dir.display()
                    ));
                }
            }
        }
        if !needed.dir.is_dir() {
            return Err(anyhow!(
                "{}: {} is not a directory",
                needed.setting,
                needed.dir.display()
            ));
        }
    }
    Ok(created)
}

/// `dir` and those of its ancestors that do not exist, outermost first.
fn missing_ancestors(dir: &Path) -> Vec<PathBuf> {
    let mut missing: Vec<PathBuf> = dir
        .ancestors()
        .filter(|a| !a.as_os_str().is_empty())
        .take_while(|a| std::fs::symlink_metadata(a).is_err())
        .map(Path::to_path_buf)
        .collect();
    missing.reverse();
    missing
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config_in(dir: &Path) -> Config {
        let mut config = Config::default();
        config.daemon.socket_path = dir.join("run/ehsd.sock").display().to_string();
        config.telemetry.csv_path = dir.join("logs/csv/t.csv").display().to_string();
        config.telemetry.mcap_path = dir.join("rec/ehsd-{start}.mcap").display().to_string();
        config.safety.black_box_dir = dir.join("bb").display().to_string();
        config
    }

    #[test]
    fn every_written_files_directory_is_created_once_parents_first() {
        let tmp = tempfile::tempdir().unwrap();
        let config = config_in(tmp.path());
        let summary = tmp.path().join("out/ehsd/summary.json");
        let plots = tmp.path().join("out/plots");
        let cli = CommandLineFiles {
            summary: Some(&summary),
            plots: Some(&plots),
            mcap: None,
        };
        let dirs = needed(&config, cli);
        let settings: Vec<_> = dirs.iter().map(|d| d.setting).collect();
        assert_eq!(
            settings,
            [
                "[daemon] socket_path",
                "[telemetry] csv_path",
                "[telemetry] mcap_path",
                "[safety] black_box_dir",
                "--summary",
                "--plots"
            ]
        );
        let created = create(&dirs).unwrap();
        let rel: Vec<_> = created
            .iter()
            .map(|d| d.strip_prefix(tmp.path()).unwrap().display().to_string())
            .collect();
        assert_eq!(
            rel,
            [
                "run",
                "logs",
                "logs/csv",
                "rec",
                "bb",
                "out",
                "out/ehsd",
                "out/plots"
            ]
        );
        for d in &dirs {
            assert!(d.dir.is_dir(), "{}", d.dir.display());
        }
        // A second time there is nothing to create, and nothing to log.
        assert!(create(&dirs).unwrap().is_empty());
    }

    #[test]
    fn a_directory_that_cannot_be_created_names_itself_and_the_setting() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("a-file");
        std::fs::write(&file, "x").unwrap();
        let mut config = config_in(tmp.path());
        config.telemetry.csv_path = file.join("sub/t.csv").display().to_string();
        let e = create(&needed(&config, CommandLineFiles::default())).unwrap_err();
        let text = format!("{e:#}");
        assert!(text.contains("[telemetry] csv_path"), "{text}");
        assert!(
            text.contains(&file.join("sub").display().to_string()),
            "{text}"
        );
    }

    #[test]
    fn the_command_lines_mcap_replaces_the_configured_one() {
        let tmp = tempfile::tempdir().unwrap();
        let config = config_in(tmp.path());
        let mcap = tmp.path().join("cli/run.mcap");
        let cli = CommandLineFiles {
            mcap: Some(&mcap),
            ..CommandLineFiles::default()
        };
        let dirs = needed(&config, cli);
        assert!(
            dirs.iter()
                .any(|d| d.setting == "--mcap" && d.dir.ends_with("cli"))
        );
        assert!(!dirs.iter().any(|d| d.setting == "[telemetry] mcap_path"));
    }
}
