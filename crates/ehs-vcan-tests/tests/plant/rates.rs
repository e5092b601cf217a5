//! candump sees every frame of ehsd's control loop and of ehs-node over vcan0, each
//! stream at its rate on its sender's own schedule: one valve command per period of the
//! loop, a heartbeat per 20 ms of its clock, and one sensor frame and heartbeat per tick
//! of the node's step schedule (a late node merges the ticks it slept through into one
//! frame, and says so). Counts on the senders' own clocks, not wall-time rates: a VM
//! stall changes how many periods there were, never these identities.

use ehs_config::Config;
use ehs_protocol::{Stream, decode};
use ehs_vcan_tests::{Candump, VCAN0, standard_id};
use serde_json::Value;

use crate::controller::run_loop;
use crate::node::{NODE_STEP, Plant, controller_link, stats, tmp, wait_for_plant, write_config};

/// Timeouts and the deadline fault at the protocol's maximum of 15 periods, so that a
/// VM stall is less likely to end the loop early (it would still be counted right).
const RATES_CONFIG: &str = "\
[bus.protocol]
rated_current_a = 0.010

[bus.protocol.timing]
sensor_timeout_us = 15000
valve_deadman_us = 15000

[realtime]
max_consecutive_overruns = 15
";

/// The loop's run, s.
const LOOP_S: f64 = 5.0;

fn count(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

#[test]
fn candump_sees_every_frame_at_its_senders_rate() {
    let config_path = write_config("rates.toml", RATES_CONFIG);
    let config = Config::load(&config_path).unwrap_or_else(|e| panic!("{e}"));
    let cfg = config.protocol();
    let stats_path = tmp("rates-stats.json");
    // candump listens before either sender starts and until both have stopped.
    let candump = Candump::start(VCAN0, &[], tmp("rates.log")).expect("candump starts");
    let plant = Plant::spawn(
        "rates",
        &[
            "--config",
            config_path.to_str().expect("utf-8"),
            "--stats",
            stats_path.to_str().expect("utf-8"),
        ],
    );
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    let run = run_loop(&config, link, LOOP_S);
    plant.stop();
    let frames = candump.stop().expect("candump log");
    let s = stats(&stats_path);

    let seen = |stream: Stream| {
        let id = cfg.id(stream);
        frames
            .iter()
            .filter(|l| standard_id(&l.frame) == Some(id))
            .count() as u64
    };
    for logged in &frames {
        let frame = &logged.frame;
        assert!(decode(frame, &cfg).is_ok(), "invalid frame {frame}");
    }
    // Every frame on the bus is one its sender counted, and the other way round.
    let controller = run.outcome.exit.joints.first().link();
    let mut total = 0;
    for stream in Stream::ALL {
        let sent = match controller.sent(stream) {
            Some(n) => n,
            None => s["node"]["sent"].get(stream.name()).map_or(0, count),
        };
        assert_eq!(seen(stream), sent, "{}", stream.name());
        total += sent;
    }
    assert_eq!(frames.len() as u64, total, "frames of no stream");

    // The loop: a command every period, a heartbeat every 20 ms of its clock (each
    // at the first period at least 20 ms after the previous one).
    let c = run.outcome.exit.counters;
    let commands = seen(Stream::ValveCommand);
    assert_eq!(commands, c.cycles, "one command per period");
    let last = run.records.last().expect("records");
    let gap_s = run
        .records
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .fold(0.0, f64::max);
    let heartbeat_s = f64::from(cfg.timing.heartbeat_period_us) * 1e-6;
    let beats = seen(Stream::HeartbeatController) as f64;
    let span_s = last.t_s - run.records[0].t_s;
    assert!(
        beats <= span_s / heartbeat_s + 1.0 && beats >= span_s / (heartbeat_s + gap_s),
        "{beats} heartbeats over {span_s} s (longest gap {gap_s} s)"
    );

    // The node: one frame per tick of its schedule, or one for the ticks merged.
    let node = &s["node"];
    let steps = count(&node["steps"]);
    let per = |period_us: u32| u64::from(period_us) / NODE_STEP.as_micros() as u64;
    let sensor_ticks = steps.div_ceil(per(cfg.timing.sensor_period_us));
    let heartbeat_ticks = steps.div_ceil(per(cfg.timing.heartbeat_period_us));
    let merged = (
        count(&node["merged_sensor_frames"]),
        count(&node["merged_heartbeats"]),
    );
    assert_eq!(seen(Stream::Sensor) + merged.0, sensor_ticks);
    assert_eq!(seen(Stream::HeartbeatJoint) + merged.1, heartbeat_ticks);
    assert!(merged.0 <= count(&node["missed_steps"]));
    println!(
        "candump -L over vcan0: {} frames; loop {} periods, {} commands, {beats} \
         heartbeats over {span_s:.3} s, {} overruns ({} deadlines missed, longest gap \
         {:.1} ms), ended {:?}; node {steps} steps ({} missed), {} sensor frames ({} \
         merged), {} heartbeats ({} merged), max wake-up delay {} us",
        frames.len(),
        c.cycles,
        commands,
        c.overruns,
        c.missed_deadlines,
        gap_s * 1e3,
        run.outcome.ending,
        node["missed_steps"],
        seen(Stream::Sensor),
        merged.0,
        seen(Stream::HeartbeatJoint),
        merged.1,
        s["timing"]["max_late_us"],
    );
}
