//! Builds the vcan test binaries and the workspace binaries they need, and
//! finds the executables in cargo's JSON messages.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context as _, bail};

use crate::Workspace;

/// The package holding the tests that need vcan.
const TEST_PACKAGE: &str = "ehs-vcan-tests";
/// The cargo feature that enables them.
const TEST_FEATURE: &str = "vcan";

/// A workspace binary the vcan runner or tests need. It is built, copied into
/// the VM, and its path is passed to the tests in the environment variable `env`.
pub struct ExtraBin {
    /// Environment variable holding the binary's path, e.g. `EHS_NODE_BIN`.
    pub env: &'static str,
    pub package: &'static str,
    pub bin: &'static str,
    /// Comma-separated cargo features to build it with ("" for none).
    pub features: &'static str,
    pub release: bool,
}

/// Extra binaries: add one line per binary a test needs, e.g.
/// `ExtraBin { env: "EHS_NODE_BIN", package: "ehs-node", bin: "ehs-node", features: "", release: true }`.
pub const EXTRA_BINS: &[ExtraBin] = &[
    ExtraBin {
        env: SETUP_ENV,
        package: TEST_PACKAGE,
        bin: "ehs-vcan-setup",
        features: TEST_FEATURE,
        release: false,
    },
    ExtraBin {
        env: "EHS_NODE_BIN",
        package: "ehs-node",
        bin: "ehs-node",
        features: "",
        release: true,
    },
    // The daemon and its operator tool, for tests/daemon.rs (kill, stop and
    // restart of a running ehsd against ehs-node).
    ExtraBin {
        env: "EHSD_BIN",
        package: "ehsd",
        bin: "ehsd",
        features: "",
        release: true,
    },
    ExtraBin {
        env: "EHSCTL_BIN",
        package: "ehs-socket",
        bin: "ehsctl",
        features: "",
        release: true,
    },
];

/// The variable naming the helper that creates vcan0 and vcan1.
pub const SETUP_ENV: &str = "EHS_VCAN_SETUP_BIN";

/// One built executable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Executable {
    pub name: String,
    pub path: PathBuf,
}

/// Everything a vcan run needs from the workspace.
pub struct Built {
    pub tests: Vec<Executable>,
    /// `(environment variable, executable)` per [`EXTRA_BINS`] entry.
    pub extras: Vec<(&'static str, Executable)>,
}

impl Built {
    /// The path of the extra binary passed in `env`.
    pub fn extra(&self, env: &str) -> anyhow::Result<&Path> {
        self.extras
            .iter()
            .find(|(name, _)| *name == env)
            .map(|(_, exe)| exe.path.as_path())
            .with_context(|| format!("no extra binary for {env}"))
    }
}

/// Builds the test binaries of the vcan package and every [`EXTRA_BINS`] entry.
pub fn build(workspace: &Workspace) -> anyhow::Result<Built> {
    println!("vcan-test: building the vcan tests ...");
    let mut command = workspace.cargo();
    command.args([
        "test",
        "--package",
        TEST_PACKAGE,
        "--features",
        TEST_FEATURE,
        "--no-run",
        // Optimised: under the VM's software emulation an unoptimised
        // SMC-SP cycle takes 0.6-1.3 ms, too close to its 1 ms period.
        "--release",
        "--message-format=json-render-diagnostics",
    ]);
    let artifacts = cargo_artifacts(&mut command)?;
    let tests: Vec<Executable> = artifacts
        .iter()
        .filter(|a| a.test && a.kinds.iter().any(|kind| kind == "test"))
        .map(|a| a.executable.clone())
        .collect();
    check_all_tests_declared(&workspace.root, &artifacts)?;
    if tests.is_empty() {
        bail!("{TEST_PACKAGE} has no test binaries");
    }

    let mut extras = Vec::new();
    for extra in EXTRA_BINS {
        let mut command = workspace.cargo();
        command.args([
            "build",
            "--package",
            extra.package,
            "--bin",
            extra.bin,
            "--message-format=json-render-diagnostics",
        ]);
        if !extra.features.is_empty() {
            command.args(["--features", extra.features]);
        }
        if extra.release {
            command.arg("--release");
        }
        let executable = cargo_artifacts(&mut command)?
            .into_iter()
            .find(|a| {
                !a.test && a.kinds.iter().any(|k| k == "bin") && a.executable.name == extra.bin
            })
            .map(|a| a.executable)
            .with_context(|| format!("cargo built no binary {} in {}", extra.bin, extra.package))?;
        extras.push((extra.env, executable));
    }
    Ok(Built { tests, extras })
}

/// A compiler artifact from cargo's JSON output that has an executable.
#[derive(Debug)]
struct Artifact {
    executable: Executable,
    kinds: Vec<String>,
    test: bool,
    src_path: PathBuf,
}

/// Runs a cargo command with `--message-format=json*` and returns its executables.
fn cargo_artifacts(command: &mut Command) -> anyhow::Result<Vec<Artifact>> {
    let description = crate::host::describe(command);
    let output = command
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("cannot run `{description}`"))?;
    if !output.status.success() {
        bail!("`{description}` failed ({})", output.status);
    }
    parse_artifacts(&String::from_utf8_lossy(&output.stdout))
}

fn parse_artifacts(json_lines: &str) -> anyhow::Result<Vec<Artifact>> {
    let mut artifacts = Vec::new();
    for line in json_lines.lines().filter(|line| line.starts_with('{')) {
        let message: serde_json::Value =
            serde_json::from_str(line).context("cannot parse cargo's JSON output")?;
        if message["reason"] != "compiler-artifact" {
            continue;
        }
        let Some(path) = message["executable"].as_str() else {
            continue;
        };
        let target = &message["target"];
        let name = target["name"].as_str().unwrap_or_default().to_owned();
        let kinds = target["kind"]
            .as_array()
            .map(|kinds| {
                kinds
                    .iter()
                    .filter_map(|k| k.as_str().map(str::to_owned))
                    .collect()
            })
            .unwrap_or_default();
        artifacts.push(Artifact {
            executable: Executable {
                name,
                path: PathBuf::from(path),
            },
            kinds,
            test: message["profile"]["test"].as_bool().unwrap_or(false),
            src_path: PathBuf::from(target["src_path"].as_str().unwrap_or_default()),
        });
    }
    Ok(artifacts)
}

/// Fails if a file under the test package's `tests/` was not built, which
/// happens when it is not declared as a `[[test]]` (the package turns off
/// automatic test discovery so that every test carries the feature gate).
fn check_all_tests_declared(root: &Path, artifacts: &[Artifact]) -> anyhow::Result<()> {
    let dir = root.join("crates").join(TEST_PACKAGE).join("tests");
    let entries =
        std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for entry in entries {
        let path = entry?.path();
        if path.extension().is_some_and(|ext| ext == "rs")
            && !artifacts.iter().any(|a| a.src_path == path)
        {
            bail!(
                "{} is not built: declare it in crates/{TEST_PACKAGE}/Cargo.toml as \
                 [[test]] with required-features = [\"{TEST_FEATURE}\"]",
                path.display()
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_and_bin_executables_are_found() {
        let json = r#"{"reason":"compiler-artifact","target":{"kind":["lib"],"name":"ehs_can","src_path":"/w/crates/ehs-can/src/lib.rs"},"profile":{"test":false},"executable":null}
{"reason":"compiler-artifact","target":{"kind":["test"],"name":"vcan","src_path":"/w/crates/ehs-vcan-tests/tests/vcan.rs"},"profile":{"test":true},"executable":"/w/target/debug/deps/vcan-0123"}
{"reason":"compiler-artifact","target":{"kind":["bin"],"name":"ehs-vcan-setup","src_path":"/w/crates/ehs-vcan-tests/src/bin/ehs-vcan-setup.rs"},"profile":{"test":false},"executable":"/w/target/debug/ehs-vcan-setup"}
{"reason":"build-finished","success":true}
"#;
        let artifacts = parse_artifacts(json).expect("parses");
        assert_eq!(artifacts.len(), 2);
        assert_eq!(artifacts[0].executable.name, "vcan");
        assert_eq!(
            artifacts[0].executable.path,
            Path::new("/w/target/debug/deps/vcan-0123")
        );
        assert!(artifacts[0].test);
        assert_eq!(artifacts[0].kinds, ["test"]);
        assert_eq!(artifacts[1].executable.name, "ehs-vcan-setup");
        assert!(!artifacts[1].test);
    }

    #[test]
    fn undeclared_test_files_are_reported() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let root = root.canonicalize().expect("workspace root");
        let dir = root.join("crates").join(TEST_PACKAGE).join("tests");
        let declared: Vec<Artifact> = std::fs::read_dir(&dir)
            .expect("tests dir")
            .map(|entry| Artifact {
                executable: Executable {
                    name: String::new(),
                    path: PathBuf::new(),
                },
                kinds: vec!["test".into()],
                test: true,
                src_path: entry.expect("entry").path(),
            })
            .collect();
        check_all_tests_declared(&root, &declared).expect("all built");
        let error = check_all_tests_declared(&root, &[]).expect_err("none built");
        assert!(
            error.to_string().contains("is not built: declare it in"),
            "{error}"
        );
    }
}
