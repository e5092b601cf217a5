//! candump sees the protocol's IDs at their nominal rates while the
//! stand-in controller and ehs-node run over vcan0.

use ehs_config::Config;
use ehs_node::clock::Ticker;
use ehs_node::controller::LoopController;
use ehs_protocol::decode;
use ehs_vcan_tests::{Candump, VCAN0, standard_id};

use crate::node::{PERIOD, Plant, controller_link, tmp, wait_for_plant};

#[test]
fn candump_sees_the_protocol_ids_at_their_rates() {
    let config = Config::default();
    let cfg = config.protocol();
    let plant = Plant::spawn("rates", &[]);
    let mut link = controller_link(&cfg);
    wait_for_plant(&mut link);
    // The stand-in controller sends a command every period and a heartbeat
    // every 20 ms whatever its state (a VM stall may stop the loop; it then
    // sends Disabled commands at the same rate).
    let mut controller = LoopController::new(&config, &cfg).expect("valid");
    let mut ticker = Ticker::realtime(PERIOD).expect("clock");
    let mut candump = None;
    for cycle in 0..5500u32 {
        if cycle == 500 {
            candump = Some(Candump::start(VCAN0, &[], tmp("rates.log")).expect("candump starts"));
        }
        let now = ticker.tick().expect("clock");
        controller.cycle(&mut link, now);
    }
    let frames = candump.expect("started").stop().expect("candump log");
    plant.stop();

    let first = frames.first().expect("frames").seconds();
    let last = frames.last().expect("frames").seconds();
    let span = last - first;
    let rate = |id: u16| {
        frames
            .iter()
            .filter(|l| standard_id(&l.frame) == Some(id))
            .count() as f64
            / span
    };
    let ids = [0x100u16, 0x101, 0x701, 0x702];
    let rates: Vec<(u16, f64)> = ids.into_iter().map(|id| (id, rate(id))).collect();
    println!(
        "candump -L over {span:.3} s: {}; controller {} late cycles, max wake-up delay {:?}",
        rates
            .iter()
            .map(|(id, r)| format!("{id:03X} {r:.1}/s"))
            .collect::<Vec<_>>()
            .join(", "),
        ticker.late_ticks(),
        ticker.max_late()
    );
    let mut emergencies = 0;
    for frame in frames.iter().map(|l| &l.frame) {
        let id = standard_id(frame).expect("standard IDs only");
        assert!(decode(frame, &cfg).is_ok(), "invalid frame {frame}");
        match id {
            0x100 | 0x101 | 0x701 | 0x702 => {}
            // A deadman trip after a VM stall: one emergency frame.
            0x082 => emergencies += 1,
            _ => panic!("unexpected frame {frame}"),
        }
    }
    assert!(
        emergencies <= 1,
        "{emergencies} emergencies: the latch must hold"
    );
    // The loops sleep to absolute deadlines, so their long-run rates hold
    // even when single periods are late; over the 5 s window, 15 % for the
    // emulated VM (a 100 ms stall at the window's end leaves a backlog of
    // 2 %; stalls of that size were seen).
    for (id, r) in &rates {
        let nominal = if *id < 0x700 { 1000.0 } else { 50.0 };
        assert!(
            (0.85 * nominal..=1.15 * nominal).contains(r),
            "{id:03X}: {r:.1}/s"
        );
    }
}
