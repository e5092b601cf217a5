//! The reference Python reader (`pip install mcap`) on a complete recording, on one
//! killed while writing and on one that filled the disk: an independent check of the
//! files. Missing python3 or the
//! package fails the test (`cargo xtask ci` installs it).

use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::process::Command;

use ehs_mcap::{Options, Recorder, log_time_ns};
use serde_json::Value;

use crate::run::{self, STATES, SharedFile};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py");
const INSTALL: &str = "needs python3 with the mcap package: `python3 -m pip install mcap`";

/// Runs the script on `file`; its report.
fn python_read(file: &Path, args: &[&str]) -> (bool, Value) {
    let output = Command::new("python3")
        .arg(SCRIPT)
        .arg(file)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}): {INSTALL}"));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("ModuleNotFoundError"),
        "{INSTALL}\n{stderr}"
    );
    let report = serde_json::from_slice(&output.stdout)
        .unwrap_or_else(|e| panic!("no report from {SCRIPT} ({e}): {stderr}"));
    (output.status.success(), report)
}

#[test]
fn the_reference_python_reader_decodes_a_run_and_recovers_a_killed_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    let mut killed = None;
    let (channels, _) = run::record(&mut r, "", 5_000, |cycle, written| {
        if cycle == 3_499 {
            killed = Some((written.telemetry, file.snapshot()));
        }
    });
    let end = log_time_ns(5.0);
    r.write(&channels.latency, end, &run::latency(5_000))
        .unwrap();
    r.finish().unwrap();
    let complete = dir.path().join("run.mcap");
    std::fs::write(&complete, file.snapshot()).unwrap();

    let (ok, report) = python_read(&complete, &["--min-telemetry", "5000", "--require-config"]);
    assert!(ok, "{report:#}");
    assert_eq!(report["messages"]["/telemetry"], 5_000);
    assert_eq!(report["messages"]["/events"], STATES.len());
    assert_eq!(report["messages"]["/latency"], 1);
    assert_eq!(report["undecodable"], 0);
    assert_eq!(report["stopped"], Value::Null);
    let states: Vec<&str> = STATES.iter().map(|s| s.2).collect();
    assert_eq!(report["state_changes"], serde_json::json!(states));
    assert_eq!(report["attachments"].as_array().unwrap().len(), 2);
    assert_eq!(report["telemetry_t_s"], serde_json::json!([0.0, 4.999]));

    let (written, bytes) = killed.unwrap();
    let cut = dir.path().join("killed.mcap");
    std::fs::write(&cut, bytes).unwrap();
    let (ok, report) = python_read(&cut, &["--recover"]);
    assert!(ok, "{report:#}");
    let got = report["messages"]["/telemetry"].as_u64().unwrap();
    assert!(
        got <= written && got + 1_000 >= written,
        "{got} recovered of {written}"
    );
    assert_eq!(report["undecodable"], 0);
    assert!(report["stopped"].is_string(), "{report:#}");
    // Read as a complete file, the killed one is a problem.
    let (ok, _) = python_read(&cut, &[]);
    assert!(!ok);
}

/// A disk that holds `capacity` bytes: a write past them writes what fits and then fails
/// as a full disk does (ENOSPC).
struct FullDisk {
    file: SharedFile,
    capacity: u64,
}

impl Write for FullDisk {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let at = self.file.stream_position()?;
        let room = usize::try_from(self.capacity.saturating_sub(at)).unwrap_or(usize::MAX);
        if room == 0 && !buf.is_empty() {
            return Err(io::Error::from(io::ErrorKind::StorageFull));
        }
        self.file.write(&buf[..buf.len().min(room)])
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.file.seek(pos)
    }
}

/// Telemetry messages of the chunks of `complete` that end at or before byte `cut`.
fn in_whole_chunks(complete: &[u8], cut: u64) -> u64 {
    let summary = mcap::Summary::read(complete).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .filter(|c| c.chunk_start_offset + c.chunk_length <= cut)
        .map(|c| {
            summary
                .stream_chunk(complete, c)
                .unwrap()
                .filter(|m| m.as_ref().unwrap().channel.topic == "/telemetry")
                .count() as u64
        })
        .sum()
}

/// Records 8000 periods on `out` until a write fails; the telemetry written.
fn record_until_full<W: Write + Seek>(out: W) -> u64 {
    let mut r = Recorder::new(out, Options::default()).unwrap();
    let channels = ehs_mcap::RunChannels::add(&mut r, "").unwrap();
    for cycle in 0..8_000 {
        let t = run::telemetry(cycle);
        if r.write(&channels.telemetry, log_time_ns(t.t_s), &t)
            .is_err()
        {
            return cycle;
        }
    }
    r.finish().unwrap();
    8_000
}

/// The reader's --recover report of `bytes` (a file of what a full disk holds), checked:
/// it reads without a problem the telemetry of the whole chunks and, from the chunk cut
/// short, up to its last whole message, in order. The telemetry read.
fn recovered_in_order(dir: &Path, name: &str, bytes: &[u8], whole: u64, written: u64) -> u64 {
    let file = dir.join(name);
    std::fs::write(&file, bytes).unwrap();
    let (ok, report) = python_read(&file, &["--recover"]);
    assert!(ok, "{name}: {report:#}");
    let read = &report["read_messages"];
    let got = read["total"].as_u64().unwrap();
    assert_eq!(read["from_whole_chunks"], whole, "{name}: {report:#}");
    assert_eq!(report["messages"]["/telemetry"], got, "{name}");
    assert!(got >= whole && got <= written, "{name}: {got} of {written}");
    assert_eq!(report["undecodable"], 0);
    // A prefix: the cycles 0 .. got, the last at (got - 1) ms.
    let last = report["telemetry_t_s"][1].as_f64().unwrap();
    assert!(
        (last - (got - 1) as f64 * 1e-3).abs() < 1e-9,
        "{name}: {last}"
    );
    assert!(
        report["stopped"].as_str().unwrap().starts_with("byte "),
        "{report:#}"
    );
    got
}

#[test]
fn the_reference_python_reader_reads_a_disk_full_file_to_its_last_whole_message() {
    let dir = tempfile::tempdir().unwrap();
    let complete = SharedFile::default();
    assert_eq!(record_until_full(complete.clone()), 8_000);
    let complete = complete.snapshot();
    let summary = mcap::Summary::read(&complete).unwrap().unwrap();
    let mut chunks: Vec<_> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let seventh = chunks[6];
    let mid = seventh.chunk_start_offset + seventh.chunk_length / 2;
    let whole = in_whole_chunks(&complete, mid);
    // The chunk closes with the first period at or past each second: 1001 in the first.
    assert_eq!(whole, 6_001);

    // The disk fills in the middle of the seventh chunk, while it is written: its header
    // is the writer's placeholder. (Another recording: the publish times are the wall
    // clock's, so the chunks' sizes differ by a few bytes; the mcap crate's recovery
    // counts its whole chunks.)
    let disk = SharedFile::default();
    let written = record_until_full(FullDisk {
        file: disk.clone(),
        capacity: mid,
    });
    let full = disk.snapshot();
    assert_eq!(full.len() as u64, mid);
    assert_eq!(crate::cut_short::recovered(&full), whole);
    let got = recovered_in_order(dir.path(), "full.mcap", &full, whole, written);
    assert!(
        got > whole,
        "the cut chunk's first messages are read: {got}"
    );
    // The file system's blocks past the data hold zeros.
    let mut zeros = full.clone();
    zeros.resize(full.len().next_multiple_of(4096) + 8192, 0);
    let with_zeros = recovered_in_order(dir.path(), "zeros.mcap", &zeros, whole, written);
    assert_eq!(with_zeros, got);

    // A complete file whose tail was lost: the seventh chunk's header is final, its
    // data is cut (and zeros follow, to the file's length, or not); or the cut falls in
    // the header of a record.
    let mut lost = complete[..mid as usize].to_vec();
    let got = recovered_in_order(dir.path(), "cut.mcap", &lost, whole, 8_000);
    assert!(got > whole, "{got}");
    lost.resize(complete.len(), 0);
    let zeroed = recovered_in_order(dir.path(), "zeroed.mcap", &lost, whole, 8_000);
    assert!(zeroed > whole, "{zeroed}");
    let header = seventh.chunk_start_offset as usize + 5;
    let mut cut = complete[..header].to_vec();
    assert_eq!(
        recovered_in_order(dir.path(), "header.mcap", &cut, whole, 8_000),
        whole
    );
    cut.resize(header + 4096, 0);
    assert_eq!(
        recovered_in_order(dir.path(), "header0.mcap", &cut, whole, 8_000),
        whole
    );
}
