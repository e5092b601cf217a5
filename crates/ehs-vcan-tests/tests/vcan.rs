//! `SocketCanBus` against the kernel's CAN stack on vcan0/vcan1.
//! Run with `cargo xtask vcan-test`.

use std::time::{Duration, Instant};

use ehs_can::embedded_can::Frame as _;
use ehs_can::{
    BusError, BusState, CanBus, ExtendedId, Frame, Id, OpenError, SocketCanBus, StandardId,
};
use ehs_vcan_tests::{Candump, VCAN0, VCAN1, set_link_up};
use socketcan::{CanErrorFrame, CanSocket, Socket as _};

/// How long a frame may take to arrive over vcan, even under software emulation.
const ARRIVAL_TIMEOUT: Duration = Duration::from_secs(2);

fn std_id(raw: u16) -> Id {
    Id::Standard(StandardId::new(raw).expect("valid standard id"))
}

fn ext_id(raw: u32) -> Id {
    Id::Extended(ExtendedId::new(raw).expect("valid extended id"))
}

fn data_frame(id: Id, data: &[u8]) -> Frame {
    Frame::new(id, data).expect("at most 8 bytes")
}

fn open(iface: &str, ids: &[Id]) -> SocketCanBus {
    SocketCanBus::open(iface, ids).unwrap_or_else(|error| panic!("{error}"))
}

/// Polls `bus` until a frame arrives; panics after [`ARRIVAL_TIMEOUT`].
fn recv_within(bus: &mut SocketCanBus) -> Frame {
    let deadline = Instant::now() + ARRIVAL_TIMEOUT;
    loop {
        match bus.try_recv() {
            Ok(Some(frame)) => return frame,
            Ok(None) if Instant::now() < deadline => std::thread::yield_now(),
            Ok(None) => panic!("no frame on {} within {ARRIVAL_TIMEOUT:?}", bus.iface()),
            Err(error) => panic!("receive failed: {error}"),
        }
    }
}

/// Asserts that nothing (more) arrives on `bus`: sends `marker` from `sender`
/// and requires it to be the very next frame received.
fn assert_next_is_marker(sender: &mut SocketCanBus, bus: &mut SocketCanBus, marker: Frame) {
    sender.send(&marker).expect("send marker");
    assert_eq!(
        recv_within(bus),
        marker,
        "a frame arrived before the marker"
    );
}

#[test]
fn ping_pong_1000_round_trips() {
    let mut controller = open(VCAN0, &[std_id(0x200)]);
    let mut node = open(VCAN0, &[std_id(0x100)]);
    let start = Instant::now();
    for seq in 0..1000u32 {
        let command = data_frame(std_id(0x100), &seq.to_le_bytes());
        controller.send(&command).expect("send command");
        assert_eq!(recv_within(&mut node), command);
        let reply = data_frame(std_id(0x200), &(!seq).to_le_bytes());
        node.send(&reply).expect("send reply");
        assert_eq!(recv_within(&mut controller), reply);
    }
    println!("1000 round trips in {:?}", start.elapsed());
    assert_eq!(controller.try_recv(), Ok(None));
    assert_eq!(node.try_recv(), Ok(None));
}

#[test]
fn thousand_frames_in_bursts_arrive_complete_and_in_order() {
    let mut sender = open(VCAN0, &[]);
    let mut receiver = open(VCAN0, &[std_id(0x123)]);
    let mut received = Vec::with_capacity(1000);
    for burst in 0..20u32 {
        for seq in burst * 50..(burst + 1) * 50 {
            let frame = data_frame(std_id(0x123), &seq.to_le_bytes());
            sender.send(&frame).expect("vcan never refuses a frame");
        }
        while received.len() < ((burst + 1) * 50) as usize {
            received.push(recv_within(&mut receiver));
        }
    }
    let expected: Vec<Frame> = (0..1000u32)
        .map(|seq| data_frame(std_id(0x123), &seq.to_le_bytes()))
        .collect();
    assert_eq!(received, expected);
    assert_next_is_marker(
        &mut sender,
        &mut receiver,
        data_frame(std_id(0x123), b"end"),
    );
}

#[test]
fn kernel_filters_pass_only_the_given_ids() {
    let mut sender = open(VCAN0, &[]);
    let wanted = [std_id(0x10), std_id(0x20), ext_id(0x0123_4567)];
    let mut receiver = open(VCAN0, &wanted);
    let traffic = [
        data_frame(std_id(0x10), &[1]),
        data_frame(std_id(0x11), &[2]),
        data_frame(ext_id(0x10), &[3]),
        data_frame(std_id(0x20), &[4]),
        data_frame(std_id(0x7FF), &[5]),
        data_frame(ext_id(0x0123_4567), &[6]),
        data_frame(ext_id(0x0123_4568), &[7]),
        data_frame(std_id(0x0), &[8]),
    ];
    for frame in &traffic {
        sender.send(frame).expect("send");
    }
    for expected in [traffic[0], traffic[3], traffic[5]] {
        assert_eq!(recv_within(&mut receiver), expected);
    }
    assert_next_is_marker(&mut sender, &mut receiver, data_frame(std_id(0x20), b"end"));
}

#[test]
fn remote_extended_and_empty_frames_cross_unchanged() {
    let mut sender = open(VCAN0, &[]);
    let mut receiver = open(VCAN0, &[std_id(0x55), ext_id(0x1FFF_FFFF)]);
    let frames = [
        Frame::new_remote(std_id(0x55), 4).expect("valid"),
        Frame::new_remote(ext_id(0x1FFF_FFFF), 0).expect("valid"),
        data_frame(ext_id(0x1FFF_FFFF), &[0xFF; 8]),
        data_frame(std_id(0x55), &[]),
    ];
    for frame in &frames {
        sender.send(frame).expect("send");
        assert_eq!(recv_within(&mut receiver), *frame);
    }
}

#[test]
fn try_recv_on_an_empty_bus_returns_none_without_blocking() {
    let (done_tx, done_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut bus = open(VCAN0, &[std_id(0x321)]);
        let results: Vec<_> = (0..1000).map(|_| bus.try_recv()).collect();
        let _ = done_tx.send((results, bus.state()));
    });
    let (results, state) = done_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("1000 try_recv calls on an empty bus returned within 10 s");
    assert!(results.iter().all(|result| *result == Ok(None)));
    assert_eq!(state, BusState::ErrorActive);
}

#[test]
fn candump_sees_the_frames_socketcanbus_sends() {
    let frames = [
        data_frame(std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF]),
        data_frame(std_id(0x7FF), &[]),
        data_frame(ext_id(0x1ABC_DEF0), &[1, 2, 3, 4, 5, 6, 7, 8]),
        Frame::new_remote(std_id(0x42), 0).expect("valid"),
        data_frame(std_id(0x001), &[0]),
    ];
    let count = frames.len().to_string();
    let path = std::env::temp_dir().join("ehs-vcan-candump.log");
    let candump = Candump::start(VCAN0, &["-n", &count], path).expect("candump starts");

    let mut sender = open(VCAN0, &[]);
    for frame in &frames {
        sender.send(frame).expect("send");
    }
    let logged: Vec<(String, Frame)> = candump
        .finish(Duration::from_secs(10))
        .expect("candump logs every frame")
        .into_iter()
        .map(|l| (l.iface.as_str().to_owned(), l.frame))
        .collect();
    let expected: Vec<(String, Frame)> = frames.iter().map(|f| (VCAN0.to_owned(), *f)).collect();
    assert_eq!(logged, expected);
}

#[test]
fn opening_a_missing_or_non_can_interface_is_a_clear_error() {
    let missing = SocketCanBus::open("vcan9", &[]).expect_err("vcan9 does not exist");
    assert!(matches!(missing, OpenError::NoSuchInterface { .. }));
    assert_eq!(missing.to_string(), "no such CAN interface 'vcan9'");

    let not_can = SocketCanBus::open("lo", &[]).expect_err("lo is no CAN interface");
    assert_eq!(not_can.to_string(), "interface 'lo' is not a CAN interface");
}

/// Brings an interface back up when dropped, so a failing test leaves it usable.
struct BringUpOnDrop(&'static str);

impl Drop for BringUpOnDrop {
    fn drop(&mut self) {
        if let Err(error) = set_link_up(self.0, true) {
            eprintln!("cannot restore {}: {error:#}", self.0);
        }
    }
}

#[test]
fn a_down_interface_fails_sends_and_opens_clearly() {
    let _restore = BringUpOnDrop(VCAN1);
    let mut bus = open(VCAN1, &[std_id(0x300)]);
    let frame = data_frame(std_id(0x300), &[1]);
    bus.send(&frame).expect("up: send works");

    set_link_up(VCAN1, false).expect("set vcan1 down");
    for _ in 0..2 {
        let error = bus.send(&frame).expect_err("down: send fails");
        assert!(matches!(error, BusError::Down { .. }), "{error:?}");
        assert_eq!(error.to_string(), "interface vcan1 is down");
        assert_eq!(bus.state(), BusState::Down);
    }
    let refused = SocketCanBus::open(VCAN1, &[]).expect_err("down: open fails");
    assert_eq!(refused.to_string(), "interface vcan1 is down");

    set_link_up(VCAN1, true).expect("set vcan1 up");
    bus.send(&frame).expect("up again: send works");
    assert_eq!(bus.state(), BusState::ErrorActive);
}

#[test]
fn error_frames_on_the_bus_set_the_bus_state() {
    let mut bus = open(VCAN0, &[std_id(0x100)]);
    let injector = CanSocket::open(VCAN0).expect("raw socket");
    let controller = libc::CAN_ERR_CRTL;
    let cases = [
        (
            controller,
            libc::CAN_ERR_CRTL_TX_PASSIVE as u8,
            BusState::ErrorPassive,
        ),
        (libc::CAN_ERR_BUSOFF, 0, BusState::BusOff),
        (libc::CAN_ERR_RESTARTED, 0, BusState::ErrorActive),
        (
            controller,
            libc::CAN_ERR_CRTL_RX_PASSIVE as u8,
            BusState::ErrorPassive,
        ),
        (
            controller,
            libc::CAN_ERR_CRTL_ACTIVE as u8,
            BusState::ErrorActive,
        ),
    ];
    for (class, status, expected) in cases {
        let error_frame = CanErrorFrame::new_error(class, &[0, status]).expect("8 bytes");
        injector
            .write_frame(&error_frame)
            .expect("inject error frame");
        let deadline = Instant::now() + ARRIVAL_TIMEOUT;
        while bus.state() != expected {
            assert_eq!(
                bus.try_recv(),
                Ok(None),
                "error frames are not returned as frames"
            );
            assert!(
                Instant::now() < deadline,
                "state stayed {:?}, expected {expected:?}",
                bus.state()
            );
            std::thread::yield_now();
        }
    }
    let mut sender = open(VCAN0, &[]);
    let frame = data_frame(std_id(0x100), &[9]);
    sender.send(&frame).expect("send");
    assert_eq!(recv_within(&mut bus), frame);
}

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn send_and_try_recv_do_not_allocate() {
    let mut controller = open(VCAN0, &[std_id(0x200)]);
    let mut node = open(VCAN0, &[std_id(0x100)]);
    let mut down = open(VCAN1, &[]);
    let _restore = BringUpOnDrop(VCAN1);
    set_link_up(VCAN1, false).expect("set vcan1 down");
    let mut exchanged = 0;
    let before = ehs_alloc_count::allocations();
    for seq in 0..500u32 {
        let command = data_frame(std_id(0x100), &seq.to_le_bytes());
        controller.send(&command).expect("send");
        assert_eq!(recv_within(&mut node), command);
        let reply = data_frame(std_id(0x200), &seq.to_le_bytes());
        node.send(&reply).expect("send");
        assert_eq!(recv_within(&mut controller), reply);
        assert_eq!(controller.try_recv(), Ok(None));
        // The error path must not allocate either.
        assert!(down.send(&command).is_err());
        exchanged += 1;
    }
    let allocations = ehs_alloc_count::allocations() - before;
    assert_eq!(exchanged, 500);
    assert_eq!(allocations, 0, "allocations during 500 cycles");
}
