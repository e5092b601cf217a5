//! The tolerant counter window: what one stray or late frame costs, and
//! property tests of the receiver's sequence state machine.

use ehs_protocol::{
    Classification as C, Message, ProtocolConfig, RawFrame, Receiver, SensorFrame, SensorStatus,
    Stream, encode,
};
use proptest::prelude::*;

use crate::common;

/// A valid sensor frame at every counter value.
fn frames(cfg: &ProtocolConfig) -> [RawFrame; 16] {
    let msg = Message::Sensor(SensorFrame {
        status: SensorStatus::default(),
        angle_rad: Some(0.1),
        p1_pa: Some(2e6),
        p2_pa: Some(3e6),
    });
    core::array::from_fn(|c| encode(&msg, c as u8, cfg).unwrap_or_else(|e| panic!("{e}")))
}

/// One frame fed to the receiver.
#[derive(Clone, Copy, Debug)]
enum Input {
    /// A valid frame with this counter.
    Valid(u8),
    /// The frame with this counter, one CRC bit flipped.
    Corrupt(u8),
}

fn run(cfg: &ProtocolConfig, inputs: &[Input]) -> Vec<C> {
    let f = frames(cfg);
    let mut rx = Receiver::new(Stream::Sensor, cfg);
    let classes: Vec<C> = inputs
        .iter()
        .map(|input| match *input {
            Input::Valid(c) => rx.check(&f[usize::from(c)]).class,
            Input::Corrupt(c) => {
                let mut bad = f[usize::from(c)];
                bad.data[0] ^= 0x01;
                rx.check(&bad).class
            }
        })
        .collect();
    let c = rx.counters();
    let total =
        c.initial + c.ok + c.ok_some_lost + c.repeated + c.wrong_sequence + c.resync + c.bad_crc;
    assert_eq!(total, inputs.len() as u64, "every frame counted once");
    classes
}

/// `n` genuine counters from `start`.
fn genuine(start: u8, n: usize) -> Vec<u8> {
    (0..n).map(|i| (start as usize + i) as u8 % 16).collect()
}

/// Genuine frames (by position in `arrivals`, where `genuine_at` marks them)
/// that were not usable, the first one (Initial) excluded.
fn lost_genuine(classes: &[C], genuine_at: &[bool]) -> usize {
    classes
        .iter()
        .zip(genuine_at)
        .skip(1)
        .filter(|(c, g)| **g && !c.is_usable())
        .count()
}

#[test]
fn one_stray_frame_outside_the_window_costs_no_genuine_frame() {
    let cfg = common::cfg();
    let w = cfg.max_delta_counter;
    for start in 0..16 {
        let run_of = genuine(start, 40);
        // Far enough from the end to see every frame the stray costs.
        for at in 1..run_of.len() - 16 {
            for offset in 0..16u8 {
                let stray = (run_of[at - 1] + offset) % 16;
                let mut inputs: Vec<Input> = run_of.iter().map(|&c| Input::Valid(c)).collect();
                inputs.insert(at, Input::Valid(stray));
                let mut genuine_at = vec![true; run_of.len() + 1];
                genuine_at[at] = false;
                let classes = run(&cfg, &inputs);
                let cost = lost_genuine(&classes, &genuine_at);
                // Inside the window ahead a stray cannot be told from a loss:
                // it is taken, and the genuine frames it overtook are stale.
                let expected = if (1..=w).contains(&offset) {
                    usize::from(offset)
                } else {
                    0
                };
                assert_eq!(
                    cost, expected,
                    "start {start}, stray {stray} after position {at}: {classes:?}"
                );
            }
        }
    }
}

#[test]
fn one_late_frame_costs_only_itself() {
    let cfg = common::cfg();
    let w = cfg.max_delta_counter;
    for start in 0..16 {
        let run_of = genuine(start, 40);
        for j in 1..20 {
            // Delayed by fewer frames than bring its counter back into the
            // window (16 - w: 13 ms at 1 kHz, far beyond any timeout).
            for k in 1..(16 - usize::from(w)) {
                let mut order: Vec<usize> = (0..run_of.len()).collect();
                let late = order.remove(j);
                order.insert(j + k, late);
                let inputs: Vec<Input> = order.iter().map(|&i| Input::Valid(run_of[i])).collect();
                let classes = run(&cfg, &inputs);
                let unusable: Vec<usize> = (1..classes.len())
                    .filter(|&i| !classes[i].is_usable())
                    .collect();
                assert_eq!(
                    unusable,
                    [j + k],
                    "frame {j} late by {k} (start {start}): {classes:?}"
                );
            }
        }
    }
}

#[test]
fn a_stray_is_tolerated_again_only_after_stray_interval_frames_in_sequence() {
    let cfg = common::cfg();
    let interval = usize::from(cfg.stray_interval_frames);
    // A tolerated stray after the first frame, then `gap` frames in
    // sequence, then another stray: tolerated (nothing else lost) only if
    // the gap is at least the interval.
    for gap in [interval - 1, interval] {
        let run_of = genuine(0, gap + 10);
        let mut inputs: Vec<Input> = run_of.iter().map(|&c| Input::Valid(c)).collect();
        inputs.insert(1 + gap, Input::Valid((run_of[gap] + 8) % 16));
        inputs.insert(1, Input::Valid(8));
        let classes = run(&cfg, &inputs);
        let unusable = (1..classes.len()).filter(|&i| !classes[i].is_usable());
        // Too soon, the second stray becomes the reference, as before the
        // tolerance: the next genuine frame is out of sequence and the
        // stream re-synchronises.
        let resync = usize::from(cfg.resync_frames);
        let expected = if gap >= interval { 2 } else { 2 + 1 + resync };
        assert_eq!(unusable.count(), expected, "gap {gap}: {classes:?}");
    }
}

#[test]
fn a_second_sender_on_the_same_id_is_never_followed() {
    // Two senders at 1 kHz interleaved, their counters `offset` apart (a
    // second joint node configured with this ID): after a few frames no
    // frame is usable, so the receive timeout stops the joint. An offset of
    // 1 is indistinguishable from one sender (the other's frames are
    // Repeated); with resync_frames = 0 a re-based stream is trusted at once.
    for resync in 1..=3u8 {
        let mut cfg = common::cfg();
        cfg.resync_frames = resync;
        for offset in 2..16u8 {
            for start in 0..16u8 {
                let inputs: Vec<Input> = (0..60u8)
                    .map(|i| {
                        let c = start + i / 2 + if i % 2 == 1 { offset } else { 0 };
                        Input::Valid(c % 16)
                    })
                    .collect();
                let classes = run(&cfg, &inputs);
                assert!(
                    classes[4..].iter().all(|c| !c.is_usable()),
                    "offset {offset}, start {start}, resync {resync}: {classes:?}"
                );
            }
        }
    }
}

/// A protocol config with any valid window and re-sync length.
fn any_cfg() -> impl Strategy<Value = ProtocolConfig> {
    (1..=3u8, 0..=15u8).prop_map(|(w, r)| {
        let mut cfg = common::cfg();
        cfg.max_delta_counter = w;
        cfg.resync_frames = r;
        cfg
    })
}

/// Mostly in-sequence counters with losses, repeats, jumps and corruption.
fn any_inputs() -> impl Strategy<Value = Vec<Input>> {
    let step = prop_oneof![
        6 => Just(1u8),
        2 => 2..=4u8,
        1 => Just(0u8),
        2 => 5..=15u8,
    ];
    (
        0..16u8,
        proptest::collection::vec((step, proptest::bool::weighted(0.1)), 0..120),
    )
        .prop_map(|(start, steps)| {
            let mut c = start;
            steps
                .into_iter()
                .map(|(s, corrupt)| {
                    c = (c + s) % 16;
                    if corrupt {
                        Input::Corrupt(c)
                    } else {
                        Input::Valid(c)
                    }
                })
                .collect()
        })
}

fn counter(input: Input) -> u8 {
    match input {
        Input::Valid(c) | Input::Corrupt(c) => c,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn rejected_frames_never_change_the_sequence(cfg in any_cfg(), inputs in any_inputs()) {
        let all = run(&cfg, &inputs);
        let valid: Vec<Input> = inputs
            .iter()
            .copied()
            .filter(|i| matches!(i, Input::Valid(_)))
            .collect();
        let without = run(&cfg, &valid);
        let kept: Vec<C> = all.iter().copied().filter(|&c| c != C::BadCrc).collect();
        prop_assert_eq!(kept, without);
        let corrupt = inputs.iter().filter(|i| matches!(i, Input::Corrupt(_))).count();
        prop_assert_eq!(all.iter().filter(|&&c| c == C::BadCrc).count(), corrupt);
    }

    #[test]
    fn a_usable_frame_outside_the_window_of_the_last_follows_a_proven_jump(
        cfg in any_cfg(),
        inputs in any_inputs(),
    ) {
        let classes = run(&cfg, &inputs);
        let w = cfg.max_delta_counter;
        let mut previous: Option<u8> = None;
        let (mut resync, mut wrong) = (0u32, 0u32);
        for (input, class) in inputs.iter().zip(&classes) {
            match class {
                C::Resync => resync += 1,
                C::WrongSequence => wrong += 1,
                _ => {}
            }
            if !class.is_usable() {
                continue;
            }
            let c = counter(*input);
            if let (Some(p), false) = (previous, *class == C::Initial) {
                let d = c.wrapping_sub(p) & 0x0F;
                if d == 0 || d > w {
                    // Not in the window of the last usable frame: only after
                    // a jump and its resync_frames.
                    prop_assert!(wrong >= 1 && resync >= u32::from(cfg.resync_frames),
                        "counter {} after {}: {} WrongSequence, {} Resync", c, p, wrong, resync);
                }
            }
            previous = Some(c);
            resync = 0;
            wrong = 0;
        }
    }

    #[test]
    fn a_run_of_in_sequence_frames_becomes_usable_and_stays_usable(
        cfg in any_cfg(),
        prefix in any_inputs(),
        start in 0..16u8,
        more in 0..20usize,
    ) {
        // A jump and its confirmation, then resync_frames; 3 at least, for a
        // run that starts one behind the reference and so repeats it.
        let needed = (usize::from(cfg.resync_frames) + 2).max(3);
        let mut inputs = prefix.clone();
        inputs.extend(genuine(start, needed + more).into_iter().map(Input::Valid));
        let classes = run(&cfg, &inputs);
        let tail = &classes[prefix.len() + needed - 1..];
        prop_assert!(tail.iter().all(|c| c.is_usable()), "{:?}", tail);
    }

    #[test]
    fn one_stray_in_a_trusted_stream_changes_no_other_class(
        cfg in any_cfg(),
        start in 0..16u8,
        at in 1..30usize,
        offset in 0..16u8,
    ) {
        let run_of = genuine(start, 30);
        let plain = run(&cfg, &run_of.iter().map(|&c| Input::Valid(c)).collect::<Vec<_>>());
        let stray = (run_of[at - 1] + offset) % 16;
        prop_assume!(offset == 0 || offset > cfg.max_delta_counter);
        let mut inputs: Vec<Input> = run_of.iter().map(|&c| Input::Valid(c)).collect();
        inputs.insert(at, Input::Valid(stray));
        let mut with = run(&cfg, &inputs);
        let stray_class = with.remove(at);
        prop_assert!(!stray_class.is_usable());
        prop_assert_eq!(with, plain);
    }
}
