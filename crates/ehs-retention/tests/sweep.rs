//! Sweeps over run files in a temporary directory: their ages and the clock are set
//! explicitly, the files listed through the crate's own list as the daemon does.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use ehs_retention::{Claim, Error, Fault, Manifest, Owner, Policy, RunPath, sweep};

const DAY: Duration = Duration::from_secs(86_400);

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

/// `file`, listed by `list` as a finished file of `run`.
fn finished(list: &Manifest, run: &str, path: PathBuf) -> PathBuf {
    list.claim(&path, run, Claim::Writing).unwrap();
    list.finish(&path).unwrap();
    path
}

/// The list of the daemon with the socket `dir/NAME.sock`, kept in `dir/blackbox`.
fn daemon(dir: &Path, name: &str) -> Manifest {
    let owner = Owner::new(&dir.join(format!("{name}.sock")));
    Manifest::new(&dir.join("blackbox"), owner)
}

fn names<'a>(paths: impl IntoIterator<Item = &'a PathBuf>) -> Vec<String> {
    paths
        .into_iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect()
}

fn listed(list: &Manifest) -> Vec<String> {
    let (entries, _) = list.entries().unwrap();
    names(entries.iter().map(|e| &e.path))
}

/// A policy of run `run` with the cap `cap_bytes`, nothing latched, black boxes kept
/// `keep` after their fault, the clock at `now`.
fn policy(cap_bytes: u64, run: &str, now: SystemTime, keep: Duration) -> Policy<'_> {
    Policy {
        cap_bytes,
        run,
        now,
        keep_fault: keep,
        latched_since_t_s: None,
    }
}

#[test]
fn the_daemons_own_finished_files_go_oldest_first_and_its_running_files_never() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    for (name, age) in [
        ("ehsd-1.mcap", 500),
        ("ehsd-2.mcap", 400),
        ("ehsd-3.mcap", 300),
    ] {
        finished(&list, "run1", file(d, name, 400, age));
    }
    let csv = file(d, "telemetry.csv", 300, 0);
    list.claim(&csv, "run2", Claim::Writing).unwrap();
    // 1500 bytes in all; a cap of 1000 removes the two oldest.
    let now = SystemTime::now();
    let s = sweep(&list, &policy(1_000, "run2", now, DAY)).unwrap();
    let removed: Vec<_> = s.removed.iter().map(|r| r.path.clone()).collect();
    assert_eq!(names(&removed), ["ehsd-1.mcap", "ehsd-2.mcap"]);
    assert_eq!(s.removed.iter().map(|r| r.bytes).sum::<u64>(), 800);
    assert_eq!((s.kept_bytes, s.over_cap), (700, false));
    assert_eq!(names(s.running.iter().map(|r| &r.path)), ["telemetry.csv"]);
    assert_eq!(listed(&list), ["ehsd-3.mcap", "telemetry.csv"]);
    // Under the cap now: nothing more. A cap of 0 leaves only the running file.
    assert!(
        sweep(&list, &policy(1_000, "run2", now, DAY))
            .unwrap()
            .removed
            .is_empty()
    );
    let s = sweep(&list, &policy(0, "run2", now, DAY)).unwrap();
    assert_eq!(names(s.removed.iter().map(|r| &r.path)), ["ehsd-3.mcap"]);
    assert!(csv.exists() && s.over_cap && s.kept_bytes == 300);
    // The next run (a restart) may remove it: left unfinished by a crash, it is still
    // the file listed.
    let s = sweep(&list, &policy(0, "run3", now, DAY)).unwrap();
    assert_eq!(names(s.removed.iter().map(|r| &r.path)), ["telemetry.csv"]);
    assert!(!s.over_cap && listed(&list).is_empty());
}

#[test]
fn a_file_that_is_not_on_the_list_survives_whatever_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    let mine = finished(
        &list,
        "run1",
        file(d, "ehsd-20260101T000000Z.mcap", 100, 50),
    );
    let notes = file(d, "ehsd-notes-by-alice.mcap", 10_000, 2 * 86_400);
    let compare = file(d, "compare.mcap", 10_000, 86_400);
    let results = file(d, "results.csv", 10_000, 86_400);
    let s = sweep(&list, &policy(0, "run2", SystemTime::now(), DAY)).unwrap();
    assert_eq!(
        names(s.removed.iter().map(|r| &r.path)),
        [mine.file_name().unwrap().to_str().unwrap()]
    );
    assert!(notes.exists() && compare.exists() && results.exists());
    // Not counted either.
    assert_eq!((s.kept_bytes, s.over_cap), (0, false));
}

#[test]
fn another_daemons_black_box_in_the_shared_directory_survives() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let boxes = d.join("blackbox");
    std::fs::create_dir(&boxes).unwrap();
    let (left, right) = (daemon(d, "left-hip"), daemon(d, "right-hip"));
    assert_ne!(left.path(), right.path());
    let old = SystemTime::now() - 30 * DAY;
    let fault = Claim::Fault(Fault { at: old, t_s: 1.0 });
    let theirs = file(&boxes, "blackbox-1-1.000-E304.csv", 500, 30 * 86_400);
    left.claim(&theirs, "l1", fault).unwrap();
    let ours = file(&boxes, "blackbox-2-1.000-E304.csv", 500, 29 * 86_400);
    right.claim(&ours, "r1", fault).unwrap();
    let s = sweep(&right, &policy(0, "r2", SystemTime::now(), DAY)).unwrap();
    assert_eq!(
        names(s.removed.iter().map(|r| &r.path)),
        ["blackbox-2-1.000-E304.csv"]
    );
    assert!(theirs.exists() && !ours.exists());
    assert_eq!(listed(&left), ["blackbox-1-1.000-E304.csv"]);
    // A list under this daemon's name that names another owner is not used.
    std::fs::copy(left.path(), right.path()).unwrap();
    let e = sweep(&right, &policy(0, "r2", SystemTime::now(), DAY)).unwrap_err();
    assert!(matches!(e, Error::Foreign { .. }), "{e}");
    assert!(theirs.exists());
}

#[test]
fn an_own_black_box_is_kept_within_keep_fault_and_while_its_fault_is_latched() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    std::fs::create_dir(d.join("blackbox")).unwrap();
    let at = SystemTime::UNIX_EPOCH + Duration::from_secs(1_800_000_000);
    let keep = Duration::from_secs(604_800);
    let bb = file(&d.join("blackbox"), "blackbox-1-2.500-E304.csv", 800, 100);
    list.claim(&bb, "run1", Claim::Fault(Fault { at, t_s: 2.5 }))
        .unwrap();
    let older = finished(&list, "run0", file(d, "ehsd-0.mcap", 300, 200));
    let newer = finished(&list, "run1", file(d, "ehsd-1.mcap", 300, 10));
    // A second before the keep time runs out: kept, and the younger files go instead.
    let just_before = at + keep - Duration::from_secs(1);
    let s = sweep(&list, &policy(500, "run1", just_before, keep)).unwrap();
    assert!(bb.exists() && !older.exists() && !newer.exists());
    assert_eq!(
        names(s.fault_kept.iter().map(|f| &f.path)),
        ["blackbox-1-2.500-E304.csv"]
    );
    assert_eq!((s.kept_bytes, s.over_cap), (800, true));
    // Latched since before it was written, in the run that wrote it: kept whatever the
    // keep time.
    let long_after = at + 100 * keep;
    let latched = |since: f64, run| Policy {
        latched_since_t_s: Some(since),
        ..policy(500, run, long_after, Duration::ZERO)
    };
    let s = sweep(&list, &latched(2.5, "run1")).unwrap();
    assert!(bb.exists() && s.removed.is_empty() && s.fault_kept.len() == 1);
    // A fault latched later, or one of another run: not this black box's.
    assert!(sweep(&list, &latched(3.0, "run1")).unwrap().removed.len() == 1);
    assert!(!bb.exists());
    let again = file(&d.join("blackbox"), "blackbox-1-2.500-E304.csv", 800, 100);
    list.claim(&again, "run1", Claim::Fault(Fault { at, t_s: 2.5 }))
        .unwrap();
    assert!(sweep(&list, &latched(2.0, "run2")).unwrap().removed.len() == 1);
    // A fault time ahead of the clock (stepped back) is kept.
    let third = file(&d.join("blackbox"), "blackbox-1-2.500-E304.csv", 800, 100);
    list.claim(&third, "run1", Claim::Fault(Fault { at, t_s: 2.5 }))
        .unwrap();
    let before = at - Duration::from_secs(60);
    let s = sweep(&list, &policy(0, "run2", before, Duration::ZERO)).unwrap();
    assert!(third.exists() && s.fault_kept.len() == 1);
}

#[test]
fn a_listed_file_replaced_by_someone_else_is_left_alone_and_taken_off_the_list() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    // Written again under the same name (renamed over it): another inode, the same
    // size and time.
    let renewed = finished(&list, "run1", file(d, "ehsd-1.mcap", 100, 300));
    let modified = renewed.metadata().unwrap().modified().unwrap();
    let other = file(d, "new.tmp", 100, 0);
    File::options()
        .write(true)
        .open(&other)
        .unwrap()
        .set_modified(modified)
        .unwrap();
    std::fs::rename(&other, &renewed).unwrap();
    // Written to in place after it was finished: another size.
    let appended = finished(&list, "run1", file(d, "ehsd-2.mcap", 100, 200));
    File::options()
        .append(true)
        .open(&appended)
        .unwrap()
        .write_all(b"more")
        .unwrap();
    // Replaced by a link to a file of the same size.
    let linked = finished(&list, "run1", file(d, "ehsd-3.mcap", 100, 100));
    let target = file(d, "elsewhere.mcap", 100, 100);
    std::fs::remove_file(&linked).unwrap();
    std::os::unix::fs::symlink(&target, &linked).unwrap();
    let s = sweep(&list, &policy(0, "run2", SystemTime::now(), DAY)).unwrap();
    assert!(s.removed.is_empty(), "{:?}", s.removed);
    assert_eq!(
        names(&s.replaced),
        ["ehsd-1.mcap", "ehsd-2.mcap", "ehsd-3.mcap"]
    );
    assert!(renewed.exists() && appended.exists() && target.exists());
    assert!(linked.symlink_metadata().unwrap().file_type().is_symlink());
    assert!(listed(&list).is_empty());
}

#[test]
fn the_owner_is_the_same_across_restarts_and_another_for_another_socket() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let a = Owner::new(&d.join("ehsd.sock"));
    std::fs::create_dir(d.join("sub")).unwrap();
    assert_eq!(a, Owner::new(&d.join("sub/../ehsd.sock")));
    let b = Owner::new(&d.join("left-hip.sock"));
    assert_ne!(a.id(), b.id());
    assert_eq!(a.id().len(), 16);
    assert!(a.label().ends_with("ehsd.sock"), "{}", a.label());
}

#[test]
fn unreadable_lines_and_files_that_cannot_be_listed_are_never_removed() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    let mine = finished(&list, "run1", file(d, "ehsd-1.mcap", 100, 100));
    let text = std::fs::read_to_string(list.path()).unwrap();
    let odd = file(d, "odd.mcap", 100, 1_000);
    let garbled = format!(
        "{text}run1 x y z - 100 1 - - {}\nnot a line\n",
        odd.display()
    );
    std::fs::write(list.path(), garbled).unwrap();
    let s = sweep(&list, &policy(0, "run2", SystemTime::now(), DAY)).unwrap();
    assert_eq!(s.unreadable_lines, 2);
    assert!(odd.exists() && !mine.exists());
    assert!(listed(&list).is_empty());
    assert_eq!(list.entries().unwrap().1, 0, "taken off the list");
    // Not regular files, and runs of more than one word, are refused.
    std::fs::create_dir(d.join("a-dir.mcap")).unwrap();
    let e = list
        .claim(&d.join("a-dir.mcap"), "run2", Claim::Writing)
        .unwrap_err();
    assert!(matches!(e, Error::Claim { .. }), "{e}");
    let e = list.claim(&odd, "run 2", Claim::Writing).unwrap_err();
    assert!(matches!(e, Error::Claim { .. }), "{e}");
    assert!(matches!(
        list.claim(&d.join("gone.mcap"), "run2", Claim::Writing),
        Err(Error::Stat { .. })
    ));
}

#[test]
fn a_listed_file_that_vanished_is_taken_off_and_a_list_not_readable_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let list = daemon(d, "ehsd");
    assert_eq!(
        sweep(&list, &policy(0, "r", SystemTime::now(), DAY)).unwrap(),
        Default::default()
    );
    let gone = finished(&list, "run1", file(d, "ehsd-1.mcap", 100, 100));
    std::fs::remove_file(&gone).unwrap();
    let s = sweep(&list, &policy(0, "run2", SystemTime::now(), DAY)).unwrap();
    assert!(s.removed.is_empty() && s.replaced.is_empty());
    assert!(listed(&list).is_empty());
    // The list's directory is a file: it cannot be read.
    let plain = file(d, "plain", 1, 0);
    let bad = Manifest::new(&plain, Owner::new(&d.join("ehsd.sock")));
    let e = sweep(&bad, &policy(0, "r", SystemTime::now(), DAY)).unwrap_err();
    assert!(matches!(e, Error::List { .. }), "{e}");
}

#[test]
fn a_run_path_names_each_run_by_its_start_in_utc() {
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
        assert!(matches!(RunPath::new(bad), Err(Error::Pattern(_))), "{bad}");
    }
}
