//! Tests of the byte layouts and of what the encoder and decoder reject.

use embedded_can::{ExtendedId, Frame, Id, StandardId};

use super::*;
use crate::crc;
use crate::message::{
    EStop, EStopCause, EStopSource, NodeState, SensorFrame, SensorStatus, ValveCommand, ValveMode,
};

fn cfg() -> ProtocolConfig {
    ProtocolConfig::new(2.0)
}

fn command(mode: ValveMode, current_a: f64) -> Message {
    Message::ValveCommand(ValveCommand {
        mode,
        current_a,
        ttl_ms: 3,
        supervisor: NodeState::Running,
    })
}

#[test]
fn valve_command_layout() {
    let f = encode(&command(ValveMode::Active, 1.0), 5, &cfg()).unwrap();
    assert_eq!(f.id.as_raw(), 0x100);
    assert_eq!(f.dlc(), 8);
    // 1.0 A of 2.0 A rated = 50 % = 8192 = 0x2000.
    assert_eq!(f.data[1], 0x15);
    assert_eq!(&f.data[2..], &[0x00, 0x20, 0xFF, 0xDF, 3, 3]);
    assert_eq!(f.data[0], crc::profile2(&f.data, 0x70));
}

#[test]
fn sensor_layout_and_special_values() {
    let msg = Message::Sensor(SensorFrame {
        status: SensorStatus {
            deadman_latched: true,
            valve_fault: true,
            ..SensorStatus::default()
        },
        angle_rad: None,
        p1_pa: Some(21e6),
        p2_pa: None,
    });
    let f = encode(&msg, 0, &cfg()).unwrap();
    assert_eq!(f.data[1], 0x90);
    assert_eq!(&f.data[2..], &[0x00, 0x80, 0x08, 0x52, 0xFF, 0xFF]);
    assert_eq!(decode(&f, &cfg()).unwrap(), (msg, 0));
}

#[test]
fn encode_rejects_what_it_cannot_represent() {
    let c = cfg();
    assert_eq!(
        encode(&command(ValveMode::Active, 0.0), 16, &c),
        Err(EncodeError::CounterOutOfRange(16))
    );
    assert_eq!(
        encode(&command(ValveMode::Active, f64::NAN), 0, &c),
        Err(EncodeError::NotFinite { signal: "SetPoint" })
    );
    assert_eq!(
        encode(&command(ValveMode::Active, 2.001), 0, &c),
        Err(EncodeError::OutOfRange { signal: "SetPoint" })
    );
    // Exactly ±100 % is allowed.
    assert!(encode(&command(ValveMode::Active, -2.0), 0, &c).is_ok());
    assert!(matches!(
        encode(&command(ValveMode::Disabled, 0.1), 0, &c),
        Err(EncodeError::InvalidValue {
            signal: "SetPoint",
            ..
        })
    ));
    let sensor = |angle_rad, p1_pa| {
        Message::Sensor(SensorFrame {
            status: SensorStatus::default(),
            angle_rad,
            p1_pa,
            p2_pa: None,
        })
    };
    assert_eq!(
        encode(&sensor(Some(f64::NAN), None), 0, &c),
        Err(EncodeError::NotFinite { signal: "Angle" })
    );
    assert_eq!(
        encode(&sensor(Some(3.27675), None), 0, &c),
        Err(EncodeError::OutOfRange { signal: "Angle" })
    );
    assert_eq!(
        encode(&sensor(None, Some(-600.0)), 0, &c),
        Err(EncodeError::OutOfRange { signal: "P1" })
    );
    assert_eq!(
        encode(&sensor(None, Some(65_534_600.0)), 0, &c),
        Err(EncodeError::OutOfRange { signal: "P1" })
    );
    // Values that round into range are accepted.
    assert!(encode(&sensor(Some(-3.27674), Some(-400.0)), 0, &c).is_ok());
}

#[test]
fn active_needs_a_running_supervisor() {
    let msg = Message::ValveCommand(ValveCommand {
        mode: ValveMode::Active,
        current_a: 0.5,
        ttl_ms: 3,
        supervisor: NodeState::Fault,
    });
    assert!(matches!(
        encode(&msg, 0, &cfg()),
        Err(EncodeError::InvalidValue {
            signal: "SupervisorState",
            ..
        })
    ));
}

#[test]
fn decode_rejects_content_errors_behind_valid_crc() {
    let c = cfg();
    let base = encode(&command(ValveMode::Active, 1.0), 3, &c).unwrap();
    let corrupt = |f: fn(&mut [u8; 8])| {
        let mut frame = base;
        f(&mut frame.data);
        frame.reseal(&c).unwrap();
        decode(&frame, &c)
    };
    assert_eq!(
        corrupt(|d| d[2] ^= 0x01),
        Err(DecodeError::InverseMismatch { id: 0x100 })
    );
    assert!(matches!(
        corrupt(|d| d[1] = 0x43),
        Err(DecodeError::InvalidValue { signal: "Mode", .. })
    ));
    assert!(matches!(
        corrupt(|d| d[6] = 0),
        Err(DecodeError::InvalidValue { signal: "Ttl", .. })
    ));
    assert!(matches!(
        corrupt(|d| d[7] = 8),
        Err(DecodeError::InvalidValue {
            signal: "SupervisorState",
            ..
        })
    ));
    assert!(matches!(
        // 0x4001 = +100.006 %, with a matching inverse.
        corrupt(|d| d[2..6].copy_from_slice(&[0x01, 0x40, 0xFE, 0xBF])),
        Err(DecodeError::InvalidValue {
            signal: "SetPoint",
            ..
        })
    ));
}

#[test]
fn decode_rejects_estop_with_foreign_source_or_reserved_bytes() {
    let c = cfg();
    let msg = Message::EStop(EStop {
        source: EStopSource::JointNode,
        cause: EStopCause::CommandTimeout,
        engaged: true,
    });
    let base = encode(&msg, 9, &c).unwrap();
    assert_eq!(base.id.as_raw(), 0x013);
    let mut wrong_source = base;
    wrong_source.data[2] = EStopSource::Controller.raw();
    wrong_source.reseal(&c).unwrap();
    assert!(matches!(
        decode(&wrong_source, &c),
        Err(DecodeError::InvalidValue {
            signal: "Source",
            ..
        })
    ));
    let mut reserved = base;
    reserved.data[7] = 1;
    reserved.reseal(&c).unwrap();
    assert!(matches!(
        decode(&reserved, &c),
        Err(DecodeError::InvalidValue {
            signal: "Reserved",
            ..
        })
    ));
}

/// A received frame of any kind and length, as a driver might hand it over.
struct Received {
    id: Id,
    remote: bool,
    data: Vec<u8>,
}

impl Frame for Received {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        Some(received(id, false, data))
    }

    fn new_remote(id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        Some(received(id, true, &[]))
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        self.data.len()
    }

    fn data(&self) -> &[u8] {
        &self.data
    }
}

fn received(id: impl Into<Id>, remote: bool, data: &[u8]) -> Received {
    Received {
        id: id.into(),
        remote,
        data: data.to_vec(),
    }
}

#[test]
fn decode_checks_kind_id_and_length_first() {
    let c = cfg();
    let f = encode(&command(ValveMode::Disabled, 0.0), 0, &c).unwrap();
    let extended = ExtendedId::new(0x100).unwrap();
    assert_eq!(
        decode(&received(extended, false, &f.data), &c),
        Err(DecodeError::Extended { id: 0x100 })
    );
    assert_eq!(
        decode(&received(f.id, true, &[]), &c),
        Err(DecodeError::Remote { id: 0x100 })
    );
    let unknown = StandardId::new(0x7FF).unwrap();
    assert_eq!(
        decode(&received(unknown, false, &f.data), &c),
        Err(DecodeError::UnknownId { id: 0x7FF })
    );
    assert_eq!(
        decode(&received(f.id, false, &f.data[..7]), &c),
        Err(DecodeError::BadLength { id: 0x100, len: 7 })
    );
    assert_eq!(
        decode(
            &received(f.id, false, &[f.data.as_slice(), &[0]].concat()),
            &c
        ),
        Err(DecodeError::BadLength { id: 0x100, len: 9 })
    );
    // A received copy decodes as the encoder's own frame does.
    assert_eq!(
        decode(&received(f.id, false, &f.data), &c),
        Ok(decode(&f, &c).unwrap())
    );
}

#[test]
fn encode_needs_a_standard_id() {
    let mut c = cfg();
    c.ids.valve_command = 0x800;
    assert_eq!(
        encode(&command(ValveMode::Disabled, 0.0), 0, &c),
        Err(EncodeError::NotStandardId(0x800))
    );
}
