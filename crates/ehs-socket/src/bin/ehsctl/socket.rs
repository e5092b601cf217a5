//! Which socket `ehsctl` talks to: `--socket PATH`, else `--config FILE`'s `[daemon]
//! socket_path` (only that key is read; a relative path is the working directory's, as
//! for ehsd), else `$EHSD_SOCKET`, else the installed daemon's /run/ehsd/ehsd.sock. A
//! failed connection names where the path came from and the other ways to give it.

use std::path::{Path, PathBuf};

use ehs_socket::DEFAULT_SOCKET;
use serde::Deserialize;

/// The environment variable naming the socket.
pub const ENV: &str = "EHSD_SOCKET";

/// Where the socket path came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// `--socket`.
    Flag,
    /// `--config FILE`'s `[daemon] socket_path`.
    Config(PathBuf),
    /// `$EHSD_SOCKET`.
    Env,
    /// The installed daemon's default.
    Default,
}

/// The socket to talk to, and where its path came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Socket {
    /// The control socket's path.
    pub path: PathBuf,
    /// Its source.
    pub source: Source,
}

/// The `[daemon] socket_path` of a configuration file, all else ignored.
#[derive(Deserialize)]
struct OnlyDaemon {
    #[serde(default)]
    daemon: OnlySocketPath,
}

#[derive(Deserialize)]
struct OnlySocketPath {
    #[serde(default = "default_socket")]
    socket_path: PathBuf,
}

impl Default for OnlySocketPath {
    fn default() -> Self {
        Self {
            socket_path: default_socket(),
        }
    }
}

fn default_socket() -> PathBuf {
    PathBuf::from(DEFAULT_SOCKET)
}

/// The socket of `--socket`, `--config`, `$EHSD_SOCKET` or the default, in that order.
pub fn find(flag: Option<&Path>, config: Option<&Path>) -> Result<Socket, String> {
    find_with(flag, config, std::env::var_os(ENV).map(PathBuf::from))
}

fn find_with(
    flag: Option<&Path>,
    config: Option<&Path>,
    env: Option<PathBuf>,
) -> Result<Socket, String> {
    if let Some(path) = flag {
        return Ok(Socket {
            path: path.to_owned(),
            source: Source::Flag,
        });
    }
    if let Some(file) = config {
        let text = std::fs::read_to_string(file)
            .map_err(|e| format!("--config {}: cannot read it: {e}", file.display()))?;
        let parsed: OnlyDaemon = toml::from_str(&text).map_err(|e| {
            format!(
                "--config {}: cannot read [daemon] socket_path: {}",
                file.display(),
                e.message()
            )
        })?;
        return Ok(Socket {
            path: parsed.daemon.socket_path,
            source: Source::Config(file.to_owned()),
        });
    }
    if let Some(path) = env.filter(|p| !p.as_os_str().is_empty()) {
        return Ok(Socket {
            path,
            source: Source::Env,
        });
    }
    Ok(Socket {
        path: default_socket(),
        source: Source::Default,
    })
}

impl Socket {
    /// For a connection that failed with `error`: where this path came from and the other
    /// ways to name the socket, if the daemon could not be reached there (empty for other
    /// failures, e.g. a refusal).
    pub fn hint_if_unreachable(&self, error: &str) -> String {
        if !error.contains("cannot connect") {
            return String::new();
        }
        let from = match &self.source {
            Source::Flag => "--socket".to_owned(),
            Source::Config(file) => format!("[daemon] socket_path of --config {}", file.display()),
            Source::Env => format!("${ENV}"),
            Source::Default => "the default".to_owned(),
        };
        format!(
            ". This path came from {from}; ehsctl looks for the socket in --socket PATH, then \
             --config FILE ([daemon] socket_path, e.g. `ehsctl --config config/sim.toml \
             status`), then ${ENV}, then {DEFAULT_SOCKET}"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flag_wins_then_the_config_then_the_environment_then_the_default() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("sim.toml");
        std::fs::write(
            &cfg,
            "[plant]\nJ = 1.0\n[daemon]\nsocket_path = \"out/ehsd.sock\"\n",
        )
        .unwrap();
        let env = Some(PathBuf::from("/tmp/env.sock"));
        let flag = Path::new("/tmp/flag.sock");
        let got = |f, c, e| find_with(f, c, e).unwrap();
        assert_eq!(
            got(Some(flag), Some(&cfg), env.clone()).source,
            Source::Flag
        );
        let from_config = got(None, Some(&cfg), env.clone());
        assert_eq!(from_config.path, Path::new("out/ehsd.sock"));
        assert_eq!(from_config.source, Source::Config(cfg.clone()));
        assert_eq!(
            got(None, None, env.clone()).path,
            Path::new("/tmp/env.sock")
        );
        assert_eq!(got(None, None, None).path, Path::new(DEFAULT_SOCKET));
        // A config without the key: the daemon's default.
        std::fs::write(&cfg, "[plant]\nJ = 1.0\n").unwrap();
        assert_eq!(got(None, Some(&cfg), None).path, Path::new(DEFAULT_SOCKET));
    }

    #[test]
    fn an_unreachable_socket_names_every_way_to_give_it() {
        let s = find_with(None, None, None).unwrap();
        let hint = s.hint_if_unreachable("cannot connect to ehsd at /run/ehsd/ehsd.sock");
        for part in ["--socket", "--config", "EHSD_SOCKET", "the default"] {
            assert!(hint.contains(part), "{hint}");
        }
        assert!(s.hint_if_unreachable("refused: not an operator").is_empty());
    }

    #[test]
    fn an_unreadable_config_is_a_clear_error() {
        let e = find_with(None, Some(Path::new("/nonexistent.toml")), None).unwrap_err();
        assert!(e.contains("--config /nonexistent.toml"), "{e}");
    }
}
