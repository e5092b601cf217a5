//! Sweeps over run files in a temporary directory, their ages set explicitly.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use ehs_retention::{Error, Kind, sweep};

/// A file of `bytes` at `dir/name`, last modified `age_s` ago.
fn file(dir: &Path, name: &str, bytes: usize, age_s: u64) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, vec![b'x'; bytes]).unwrap();
    File::options()
        .write(true)
        .open(&path)
        .unwrap()
        .set_modified(SystemTime::now() - Duration::from_secs(age_s))
        .unwrap();
    path
}

fn names(paths: impl IntoIterator<Item = PathBuf>) -> Vec<String> {
    paths
        .into_iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn the_oldest_files_go_first_until_the_total_is_under_the_cap() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    file(d, "ehsd-1.mcap", 400, 500);
    file(d, "ehsd-2.mcap", 400, 400);
    file(d, "ehsd-3.mcap", 400, 300);
    let boxes = d.join("blackbox");
    std::fs::create_dir(&boxes).unwrap();
    file(&boxes, "blackbox-1.000-E304.csv", 100, 450);
    file(&boxes, "blackbox-9.000-E202.csv", 100, 100);
    let csv = file(d, "telemetry.csv", 300, 0);
    let kinds = [
        Kind::new(d, "ehsd-*.mcap").unwrap(),
        Kind::new(&boxes, "blackbox-*.csv").unwrap(),
        Kind::file(&csv).unwrap(),
    ];
    // 1700 bytes in all; a cap of 1000 removes the three oldest.
    let s = sweep(1_000, &kinds, &[&csv]).unwrap();
    assert_eq!(
        names(s.removed.iter().map(|r| r.path.clone())),
        ["ehsd-1.mcap", "blackbox-1.000-E304.csv", "ehsd-2.mcap"]
    );
    assert_eq!(s.removed.iter().map(|r| r.bytes).sum::<u64>(), 900);
    assert_eq!(s.kept_bytes, 800);
    assert!(!s.over_cap);
    // Under the cap now: nothing more.
    let again = sweep(1_000, &kinds, &[&csv]).unwrap();
    assert!(again.removed.is_empty());
    assert_eq!(again.kept_bytes, 800);
}

#[test]
fn a_running_file_is_never_removed_even_when_it_is_the_oldest_or_over_the_cap() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let running = file(d, "ehsd-old.mcap", 5_000, 900);
    file(d, "ehsd-new.mcap", 10, 1);
    let kinds = [Kind::new(d, "ehsd-*.mcap").unwrap()];
    // Named through another path to the same file.
    let other = d.join(".").join("ehsd-old.mcap");
    let s = sweep(1_000, &kinds, &[&other]).unwrap();
    assert_eq!(
        names(s.removed.iter().map(|r| r.path.clone())),
        ["ehsd-new.mcap"]
    );
    assert!(running.exists());
    assert_eq!(s.kept_bytes, 5_000);
    assert!(s.over_cap);
}

#[test]
fn other_files_links_and_directories_are_left_alone_and_not_counted() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mine = file(d, "blackbox-1.csv", 100, 100);
    let other = file(d, "results.csv", 10_000, 1_000);
    let outside = tempfile::tempdir().unwrap();
    let target = file(outside.path(), "blackbox-big.csv", 10_000, 1_000);
    std::os::unix::fs::symlink(&target, d.join("blackbox-link.csv")).unwrap();
    std::fs::create_dir(d.join("blackbox-dir.csv")).unwrap();
    let kinds = [Kind::new(d, "blackbox-*.csv").unwrap()];
    let s = sweep(100, &kinds, &[]).unwrap();
    assert!(s.removed.is_empty());
    assert_eq!(s.kept_bytes, 100);
    assert!(mine.exists() && other.exists() && target.exists());
    // Two kinds naming the same file count it once.
    let twice = [kinds[0].clone(), Kind::file(&mine).unwrap()];
    assert_eq!(sweep(100, &twice, &[]).unwrap().kept_bytes, 100);
}

#[test]
fn a_missing_directory_has_no_files_and_bad_patterns_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let kinds = [Kind::new(dir.path().join("not-there"), "*.mcap").unwrap()];
    assert_eq!(sweep(0, &kinds, &[]).unwrap(), Default::default());
    for bad in ["", "a*b*c", "sub/x.csv"] {
        assert!(
            matches!(Kind::new(dir.path(), bad), Err(Error::Pattern(_))),
            "{bad}"
        );
    }
    assert!(Kind::file(Path::new("/")).is_err());
}

#[test]
fn a_directory_that_cannot_be_listed_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let not_a_dir = file(dir.path(), "plain", 1, 0);
    let kinds = [Kind::new(&not_a_dir, "*.csv").unwrap()];
    let e = sweep(0, &kinds, &[]).unwrap_err();
    assert!(matches!(e, Error::List { .. }), "{e}");
}

#[test]
fn a_run_path_names_each_run_by_its_start_in_utc_and_its_kind_finds_them_all() {
    use ehs_retention::RunPath;
    let at = |secs: u64| SystemTime::UNIX_EPOCH + Duration::from_secs(secs);
    let p = RunPath::new("/var/log/ehsd/ehsd-{start}.mcap").unwrap();
    assert_eq!(
        p.at(at(0)),
        Path::new("/var/log/ehsd/ehsd-19700101T000000Z.mcap")
    );
    // 2000-02-29 12:34:56, 2026-12-16 19:03:12, 2100-03-01 00:00:00.
    assert_eq!(
        p.at(at(951_827_696)).file_name().unwrap(),
        "ehsd-20000229T123456Z.mcap"
    );
    assert_eq!(
        p.at(at(1_797_447_792)).file_name().unwrap(),
        "ehsd-20261216T190312Z.mcap"
    );
    assert_eq!(
        p.at(at(4_107_542_400)).file_name().unwrap(),
        "ehsd-21000301T000000Z.mcap"
    );
    let fixed = RunPath::new("out/run.mcap").unwrap();
    assert_eq!(fixed.at(at(5)), Path::new("out/run.mcap"));
    for bad in ["/var/{start}/x.mcap", "a-{start}-{start}.mcap"] {
        assert!(RunPath::new(bad).is_err(), "{bad}");
    }

    let dir = tempfile::tempdir().unwrap();
    let template = RunPath::new(dir.path().join("ehsd-{start}.mcap")).unwrap();
    let old = file(dir.path(), "ehsd-20260101T000000Z.mcap", 600, 100);
    let running = template.at(SystemTime::now());
    std::fs::write(&running, vec![0u8; 600]).unwrap();
    file(dir.path(), "other.mcap", 600, 200);
    let s = sweep(1_000, &[template.kind().unwrap()], &[&running]).unwrap();
    assert_eq!(s.removed.len(), 1);
    assert_eq!(s.removed[0].path, old);
    assert!(running.exists());
}
