//! Cross-check with a third-party implementation: Python `cantools` decodes
//! every encoded frame type through `config/ehs.dbc` and verifies the E2E
//! Profile 2 CRC. Missing python3 or cantools fails the test.

use std::process::Command;

use ehs_protocol::{decode, encode};
use serde_json::json;

use crate::common::{self, expected_signals};
use crate::dbc::DBC_PATH;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cantools_check.py");
const INSTALL: &str = "install Python 3 and cantools (`pip install cantools`)";

#[test]
fn cantools_decodes_every_frame_type_and_accepts_its_crc() {
    let cfg = common::cfg();
    let mut messages = common::edge_cases();
    messages.extend(common::draw(common::any_message(), 300));
    let frames: Vec<_> = messages
        .iter()
        .enumerate()
        .map(|(n, original)| {
            let counter = (n % 16) as u8;
            let frame = encode(original, counter, &cfg).unwrap_or_else(|e| panic!("{e}"));
            let (msg, _) = decode(&frame, &cfg).unwrap_or_else(|e| panic!("{e}"));
            let stream = msg.stream();
            let expected = expected_signals(&msg, counter, frame.data[0], cfg.rated_current_a);
            let signals: serde_json::Map<_, _> = expected
                .iter()
                .map(|e| (e.signal.to_owned(), json!(e.value)))
                .collect();
            let choices: serde_json::Map<_, _> = expected
                .iter()
                .filter_map(|e| Some((e.signal.to_owned(), json!(e.choice.as_ref()?))))
                .collect();
            json!({
                "name": stream.name(),
                "id": frame.id.as_raw(),
                "data": frame.data.iter().map(|b| format!("{b:02x}")).collect::<String>(),
                "data_id": cfg.data_ids(stream)[usize::from(counter)],
                "signals": signals,
                "choices": choices,
            })
        })
        .collect();
    let input = json!({ "dbc": DBC_PATH, "frames": frames });
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("ehs_protocol_cantools.json");
    std::fs::write(&path, input.to_string()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));

    let output = match Command::new("python3").arg(SCRIPT).arg(&path).output() {
        Ok(o) => o,
        Err(e) => panic!("cannot run python3 ({e}): {INSTALL}"),
    };
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "cantools check failed ({}):\n{stdout}\n{stderr}\nIf cantools is missing: {INSTALL}",
        output.status
    );
    let summary = format!("cantools: {} frames checked, 0 mismatches", frames.len());
    assert!(
        stdout.contains(&summary),
        "unexpected output:\n{stdout}\n{stderr}"
    );
}
