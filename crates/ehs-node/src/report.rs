//! The end-of-run summary: printed lines and the `--stats` JSON.

use ehs_can::CanBus;
use ehs_link::{Link, LinkCounters, Role};
use ehs_protocol::{RxCounters, Stream};
use ehs_rt::CycleCounters;
use serde_json::{Map, Value, json};

use crate::node::JointNode;

fn rx_json(c: &RxCounters) -> Value {
    json!({
        "initial": c.initial, "ok": c.ok, "ok_some_lost": c.ok_some_lost,
        "lost_frames": c.lost_frames, "repeated": c.repeated,
        "wrong_sequence": c.wrong_sequence, "resync": c.resync, "bad_crc": c.bad_crc,
        "bad_length": c.bad_length, "invalid": c.invalid, "unknown_id": c.unknown_id,
        "foreign": c.foreign,
    })
}

fn counters_json(c: &LinkCounters) -> Value {
    json!({
        "frames": c.frames, "extended": c.extended, "unknown_id": c.unknown_id,
        "other_stream": c.other_stream, "bus_errors": c.bus_errors,
        "truncated_polls": c.truncated_polls,
    })
}

/// A link's part of the stats: per-stream receive counters (`rx`) and sent counts
/// (`sent`) by DBC name, and its own counters (`link`).
pub fn link_json<B: CanBus, R: Role>(link: &Link<B, R>) -> Value {
    let mut rx = Map::new();
    let mut tx = Map::new();
    for stream in Stream::ALL {
        if let Some(c) = link.counters(stream) {
            rx.insert(stream.name().into(), rx_json(&c));
        }
        if let Some(n) = link.sent(stream) {
            tx.insert(stream.name().into(), n.into());
        }
    }
    json!({ "rx": rx, "link": counters_json(&link.link_counters()), "sent": tx })
}

/// The node's part of the stats.
pub fn node_json<B: CanBus, R: Role>(node: &JointNode, link: &Link<B, R>) -> Value {
    let s = node.stats();
    let f = node.fault_stats();
    let v = node.valve_fault_status();
    let mut out = json!({
        "state": format!("{:?}", node.node_state()),
        "fault_code": node.fault().0,
        "fault": node.fault().name(),
        "deadman_latched": node.deadman_latched(),
        "heartbeat_lost": node.heartbeat_lost(),
        "steps": s.steps, "commands": s.commands, "deadman_trips": s.deadman_trips,
        "heartbeat_losses": s.heartbeat_losses,
        "estops": s.estops, "fault_resets": s.fault_resets, "tx_errors": s.tx_errors,
        "encode_errors": s.encode_errors,
        "first_tx_error": s.first_tx_error.map(|e| e.to_string()),
        "missed_steps": s.missed_steps,
        "merged_sensor_frames": s.merged_sensor_frames,
        "merged_heartbeats": s.merged_heartbeats,
        "faults": {
            "dropped": f.dropped, "corrupted": f.corrupted, "frozen": f.frozen,
            "delayed": f.delayed, "bad_values": f.bad_values, "silenced": f.silenced,
            "valve_reversed": v.reversed, "valve_stuck_opening_m": v.stuck_opening_m,
        },
    });
    merge(&mut out, link_json(link));
    out
}

/// Adds `more`'s keys to the object `into`.
pub fn merge(into: &mut Value, more: Value) {
    if let (Some(into), Value::Object(more)) = (into.as_object_mut(), more) {
        into.extend(more);
    }
}

/// A loop's timing from its timer's counters: wake-ups (`steps`), deadlines missed
/// (`late_steps`: skipped, never run back to back), the largest wake-up delay.
pub fn timing_json(c: &CycleCounters) -> Value {
    json!({
        "steps": c.cycles,
        "late_steps": c.missed_deadlines,
        "overruns": c.overruns,
        "max_late_us": c.max_latency_ns / 1000,
        "max_exec_us": c.max_exec_ns / 1000,
    })
}

/// Short human-readable lines for a stats object built from the parts above.
pub fn summary_lines(stats: &Value) -> Vec<String> {
    let mut lines = Vec::new();
    let n = |v: &Value| v.as_u64().unwrap_or(0);
    if let Some(t) = stats.get("timing") {
        lines.push(format!(
            "{} wake-ups, {} deadlines missed (skipped), max wake-up delay {} us",
            n(&t["steps"]),
            n(&t["late_steps"]),
            n(&t["max_late_us"])
        ));
    }
    for side in ["node", "controller"] {
        let Some(s) = stats.get(side) else {
            continue;
        };
        lines.push(format!(
            "{side}: state {}, fault {}",
            s["state"].as_str().unwrap_or("?"),
            s["fault"].as_str().unwrap_or("NONE")
        ));
        let sent: Vec<String> = s["sent"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| format!("{k} {}", n(v)))
            .collect();
        lines.push(format!("{side}: sent {}", sent.join(", ")));
        for (stream, c) in s["rx"].as_object().into_iter().flatten() {
            let usable = n(&c["initial"]) + n(&c["ok"]) + n(&c["ok_some_lost"]);
            let rejected: Vec<String> = c
                .as_object()
                .into_iter()
                .flatten()
                .filter(|(k, v)| {
                    !matches!(k.as_str(), "initial" | "ok" | "ok_some_lost") && n(v) > 0
                })
                .map(|(k, v)| format!("{k} {}", n(v)))
                .collect();
            if usable > 0 || !rejected.is_empty() {
                lines.push(format!(
                    "{side}: received {stream}: {usable} usable{}{}",
                    if rejected.is_empty() { "" } else { ", " },
                    rejected.join(", ")
                ));
            }
        }
        let l = &s["link"];
        let other = n(&l["extended"]) + n(&l["unknown_id"]) + n(&l["other_stream"]);
        if other > 0 {
            lines.push(format!(
                "{side}: not for it: {} extended, {} unknown ID, {} other streams",
                n(&l["extended"]),
                n(&l["unknown_id"]),
                n(&l["other_stream"])
            ));
        }
    }
    if let Some(t) = stats.get("tracking") {
        match (t["rms_error_deg"].as_f64(), t["peak_error_deg"].as_f64()) {
            (Some(rms), Some(peak)) => lines.push(format!(
                "tracking error of the true angle (from 1 s after the start): rms {rms:.4} deg, peak {peak:.4} deg, {} samples",
                n(&t["samples"])
            )),
            _ => lines.push("tracking error: no samples (shorter than 1 s?)".into()),
        }
    }
    for output in ["record", "trace"] {
        if let Some(r) = stats.get(output) {
            lines.push(format!(
                "{output} {}: {} lines, {} lost",
                r["path"].as_str().unwrap_or("?"),
                n(&r["written"]),
                n(&r["lost"])
            ));
        }
    }
    lines
}
