//! Property tests: encode -> decode is the identity within quantisation,
//! decoding is canonical, and arbitrary input never panics the decoder.

use ehs_protocol::embedded_can::{ExtendedId, Id, StandardId};
use ehs_protocol::{Message, ProtocolConfig, RawFrame, Stream, decode, encode};
use proptest::prelude::*;

use crate::common::{self, AnyFrame, RATED_A};

fn opt_within(a: Option<f64>, b: Option<f64>, tol: f64) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() <= tol,
        (None, None) => true,
        _ => false,
    }
}

/// Equal, except physical values may differ by half a count.
fn within_quantisation(a: &Message, b: &Message) -> bool {
    let eps = 1e-12;
    match (a, b) {
        (Message::ValveCommand(x), Message::ValveCommand(y)) => {
            x.mode == y.mode
                && x.ttl_ms == y.ttl_ms
                && x.supervisor == y.supervisor
                && (x.current_a - y.current_a).abs() <= RATED_A / 16384.0 / 2.0 + eps
        }
        (Message::Sensor(x), Message::Sensor(y)) => {
            x.status == y.status
                && opt_within(x.angle_rad, y.angle_rad, 0.5e-4 + eps)
                && opt_within(x.p1_pa, y.p1_pa, 500.0 + eps)
                && opt_within(x.p2_pa, y.p2_pa, 500.0 + eps)
        }
        _ => a == b,
    }
}

fn round_trip(original: &Message, counter: u8) -> Result<(), TestCaseError> {
    let cfg = common::cfg();
    let frame = encode(original, counter, &cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(frame.id.as_raw(), cfg.id(original.stream()));
    prop_assert_eq!(frame.data[1] & 0x0F, counter);
    let (decoded, got_counter) =
        decode(&frame, &cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(got_counter, counter);
    prop_assert_eq!(decoded.stream(), original.stream());
    prop_assert!(
        within_quantisation(original, &decoded),
        "{:?} decoded as {:?}",
        original,
        decoded
    );
    // Decoded values are exact wire values: re-encoding gives the same frame.
    let again = encode(&decoded, counter, &cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(again, frame);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn valve_command_round_trips(msg in common::valve_command(), counter in 0..16u8) {
        round_trip(&msg, counter)?;
    }

    #[test]
    fn sensor_round_trips(msg in common::sensor(), counter in 0..16u8) {
        round_trip(&msg, counter)?;
    }

    #[test]
    fn estop_round_trips(msg in common::estop(), counter in 0..16u8) {
        round_trip(&msg, counter)?;
    }

    #[test]
    fn heartbeat_round_trips(msg in common::heartbeat(), counter in 0..16u8) {
        round_trip(&msg, counter)?;
    }

    #[test]
    fn emergency_round_trips(msg in common::emergency(), counter in 0..16u8) {
        round_trip(&msg, counter)?;
    }

    #[test]
    fn rated_current_scales_the_set_point(
        rated in 0.001..100.0f64,
        percent in -100.0..=100.0f64,
        counter in 0..16u8,
    ) {
        let cfg = ProtocolConfig::new(rated);
        let msg = Message::ValveCommand(ehs_protocol::ValveCommand {
            mode: ehs_protocol::ValveMode::Active,
            current_a: rated * percent / 100.0,
            ttl_ms: 3,
            supervisor: ehs_protocol::NodeState::Running,
        });
        let frame = encode(&msg, counter, &cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let raw = i16::from_le_bytes([frame.data[2], frame.data[3]]);
        prop_assert!((f64::from(raw) - percent * 163.84).abs() <= 0.5 + 1e-9);
    }

    /// Any frame, any ID, flags and length: no panic; whatever decodes
    /// re-encodes to the very same bytes (nothing is accepted loosely).
    #[test]
    fn arbitrary_frames_never_panic_and_accepted_ones_are_canonical(
        pick in 0..=Stream::ALL.len(),
        any_id in 0..0x800u32,
        extended in proptest::bool::weighted(0.05),
        remote in proptest::bool::weighted(0.05),
        data in proptest::collection::vec(any::<u8>(), 0..=9),
        reseal in any::<bool>(),
    ) {
        let cfg = common::cfg();
        let id = Stream::ALL.get(pick).map_or(any_id, |&s| u32::from(cfg.id(s)));
        let mut bytes = data.clone();
        if let (true, Ok(fixed)) = (reseal, <[u8; 8]>::try_from(data.as_slice())) {
            let mut frame = RawFrame { id: common::standard_id(id as u16), data: fixed };
            if frame.reseal(&cfg).is_ok() {
                bytes = frame.data.to_vec();
            }
        }
        let can_id: Id = if extended {
            ExtendedId::new(id).map(Id::Extended)
        } else {
            StandardId::new(id as u16).map(Id::Standard)
        }
        .unwrap_or_else(|| panic!("0x{id:X}"));
        let frame = if remote {
            AnyFrame::remote(can_id)
        } else {
            AnyFrame::data(can_id, &bytes)
        };
        if let Ok((msg, counter)) = decode(&frame, &cfg) {
            prop_assert!(!extended && !remote);
            let frame = encode(&msg, counter, &cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(u32::from(frame.id.as_raw()), id);
            prop_assert_eq!(&frame.data[..], &bytes[..]);
        }
    }
}
