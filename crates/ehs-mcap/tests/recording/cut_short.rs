//! Recordings cut short: killed while writing, or cut at any byte, read with the `mcap`
//! crate's reader as its recovery does (no end magic required, up to the first record it
//! cannot read).

use ehs_mcap::{Options, Recorder};
use ehs_telemetry::Telemetry;

use crate::run::{self, SharedFile};

/// The telemetry messages a reader recovers from `bytes`: in order, from the first.
pub(crate) fn recovered(bytes: &[u8]) -> u64 {
    let Ok(stream) =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
    else {
        return 0;
    };
    let mut n = 0;
    for m in stream {
        let Ok(m) = m else { break };
        if m.channel.topic == "/telemetry" {
            let t: Telemetry = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(t.cycle, n, "recovered in order");
            n += 1;
        }
    }
    n
}

#[test]
fn a_recording_killed_while_writing_reads_up_to_its_last_flush() {
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    let mut kills = Vec::new();
    run::record(&mut r, "", 5_000, |cycle, written| {
        // "Killed" every 0.7 s of log time: what the file holds then.
        if cycle % 700 == 699 {
            kills.push((written.telemetry, file.snapshot()));
        }
    });
    assert_eq!(kills.len(), 7);
    for (written, bytes) in kills {
        let got = recovered(&bytes);
        // Flushed every second of log time: at most the last second is lost.
        assert!(
            got <= written && got + 1_000 >= written,
            "{got} recovered of {written} written"
        );
    }
}

#[test]
fn a_recording_cut_at_any_byte_reads_a_prefix_and_never_panics() {
    let file = SharedFile::default();
    let mut r = Recorder::new(file.clone(), Options::default()).unwrap();
    run::record(&mut r, "", 3_000, |_, _| {});
    r.finish().unwrap();
    let bytes = file.snapshot();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let step = (bytes.len() / 97).max(1);
    for cut in (0..=bytes.len()).step_by(step) {
        let got = recovered(&bytes[..cut]);
        // Every telemetry message of the chunks wholly before the cut.
        let whole: u64 = summary
            .chunk_indexes
            .iter()
            .filter(|c| c.chunk_start_offset + c.chunk_length <= cut as u64)
            .map(|c| {
                summary
                    .stream_chunk(&bytes, c)
                    .unwrap()
                    .filter(|m| m.as_ref().unwrap().channel.topic == "/telemetry")
                    .count() as u64
            })
            .sum();
        assert!(
            got >= whole,
            "cut at {cut}: {got} recovered, {whole} in whole chunks"
        );
        assert!(got <= 3_000);
    }
    assert_eq!(recovered(&bytes), 3_000);
}
