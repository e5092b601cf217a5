//! The stand-in controller closed around the node on the memory bus, in
//! simulated time.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ehs_can::{MemoryBus, MemoryBusEnd};
use ehs_config::Config;
use ehs_link::{ControllerLink, JointNodeLink};
use ehs_node::clock::Ticker;
use ehs_node::controller::LoopController;
use ehs_node::faults::{BadAngle, BadAngleKind, FaultConfig};
use ehs_node::node::{JointNode, NodeOptions, STEP};
use ehs_node::record::RecordingBus;
use ehs_node::run::{TraceSink, Tracking, Until, run_closed_loop, steps_in};
use ehs_protocol::{FaultCode, NodeState, ProtocolConfig};

struct Loop {
    node: JointNode,
    node_link: JointNodeLink<RecordingBus<MemoryBusEnd>>,
    controller: LoopController,
    controller_link: ControllerLink<MemoryBusEnd>,
    ticker: Ticker,
}

impl Loop {
    fn new(config: &Config, faults: FaultConfig) -> Self {
        let cfg = ProtocolConfig::new(config.plant.rated_current);
        let controller = LoopController::new(config, &cfg).expect("valid");
        let angle0 = controller.trajectory().sample(0.0).pos_rad;
        let options = NodeOptions {
            faults,
            ..NodeOptions::new(&cfg, angle0)
        };
        let (a, b) = MemoryBus::pair(1024);
        Self {
            node: JointNode::new(&config.plant, &cfg, &options).expect("valid"),
            node_link: JointNodeLink::new(RecordingBus::new(b, None), &cfg).expect("valid"),
            controller,
            controller_link: ControllerLink::new(a, &cfg).expect("valid"),
            ticker: Ticker::simulated(STEP),
        }
    }

    fn run(&mut self, d: Duration) -> Tracking {
        let stop = AtomicBool::new(false);
        let until = Until {
            steps: Some(self.ticker.ticks() + steps_in(d, STEP)),
            stop: &stop,
        };
        run_closed_loop(
            &mut self.node,
            &mut self.node_link,
            &mut self.controller,
            &mut self.controller_link,
            10,
            &mut self.ticker,
            until,
            &mut TraceSink::default(),
        )
        .expect("simulated time")
    }
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

#[test]
fn smc_sp_tracks_the_sine_over_the_protocol() {
    for dead_time_s in [0.0, 0.05] {
        let mut config = Config::default();
        config.plant.dead_time_s = dead_time_s;
        let mut l = Loop::new(&config, FaultConfig::default());
        let tracking = l.run(ms(4000));
        assert_eq!(l.controller.state(), NodeState::Running);
        let rms = tracking.rms_deg().expect("samples");
        let peak = tracking.peak_deg().expect("samples");
        // The offline simulation gives 0.0008 deg; 1e-4 rad angle and 1 kPa
        // pressure quantisation add about 0.01 deg (measured 0.0137 and
        // 0.0080 deg).
        assert!(
            rms < 0.03 && peak < 0.1,
            "dead time {dead_time_s}: rms {rms}, peak {peak}"
        );
        assert_eq!(tracking.samples, 3000);
    }
}

#[test]
fn a_silent_node_stops_the_controller_within_the_sensor_timeout() {
    let faults = FaultConfig {
        silent_after: Some(ms(500)),
        ..FaultConfig::default()
    };
    let mut l = Loop::new(&Config::default(), faults);
    l.run(ms(503));
    assert_eq!(
        l.controller.state(),
        NodeState::Running,
        "3 ms is not yet a timeout"
    );
    l.run(ms(2));
    assert_eq!(l.controller.state(), NodeState::Fault);
    assert_eq!(l.controller.fault(), FaultCode::CTRL_SENSOR_TIMEOUT);
    l.run(ms(20));
    assert_eq!(l.node.current_a(), 0.0, "the controller now sends Disabled");
    assert!(!l.node.deadman_latched(), "commands still arrive");
}

#[test]
fn an_invalid_angle_stops_the_controller_at_once() {
    for kind in [BadAngleKind::Invalid, BadAngleKind::OutOfRange] {
        let faults = FaultConfig {
            bad_angle: Some(BadAngle {
                kind,
                after: ms(300),
            }),
            ..FaultConfig::default()
        };
        let mut l = Loop::new(&Config::default(), faults);
        l.run(ms(300));
        assert_eq!(l.controller.state(), NodeState::Running);
        l.run(ms(2));
        match kind {
            // The NaN code is caught by the stand-in...
            BadAngleKind::Invalid => {
                assert_eq!(l.controller.fault(), FaultCode::CTRL_SENSOR_IMPLAUSIBLE);
            }
            // ...an implausible but valid value needs ehsd's range checks: the
            // stand-in has none and keeps running on it.
            BadAngleKind::OutOfRange => assert_eq!(l.controller.state(), NodeState::Running),
        }
    }
}

#[test]
fn a_csv_reference_is_held_to_the_configured_limits() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        path
    };
    let cfg = ProtocolConfig::new(0.010);
    let with = |path: &std::path::Path| {
        let mut config = Config::default();
        config.reference.trajectory = path.to_str().expect("utf-8").parse().expect("csv");
        config
    };
    // 50 deg: inside ±120 deg, beyond the default soft limit of 45 deg.
    let high = write("ehs-node-high.csv", "time_s,angle_rad\n0,0\n2,0.8727\n");
    let err = LoopController::new(&with(&high), &cfg)
        .err()
        .expect("refused");
    assert!(err.to_string().contains("angle_max_rad"), "{err}");
    let mut narrow = with(&write("ehs-node-ok.csv", "time_s,angle_rad\n0,0\n2,0.5\n"));
    assert!(LoopController::new(&narrow, &cfg).is_ok());
    narrow.limits.angle_soft_max_deg = 20.0;
    assert!(LoopController::new(&narrow, &cfg).is_err());
}
