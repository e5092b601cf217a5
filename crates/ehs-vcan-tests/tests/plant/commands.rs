//! Valve commands this test process sends as the controller would, frame
//! by frame.

use ehs_can::{CanBus, Frame, SocketCanBus};
use ehs_node::clock::monotonic_now;
use ehs_protocol::{Message, NodeState, ProtocolConfig, RawFrame, ValveCommand, ValveMode, encode};

/// A sealed valve command: `Running` supervisor for `Active`, else `Disarmed`.
pub(crate) fn command(
    mode: ValveMode,
    current_a: f64,
    counter: u8,
    cfg: &ProtocolConfig,
) -> RawFrame {
    let supervisor = if mode == ValveMode::Active {
        NodeState::Running
    } else {
        NodeState::Disarmed
    };
    let msg = Message::ValveCommand(ValveCommand {
        mode,
        current_a,
        ttl_ms: cfg.command_ttl_ms(),
        supervisor,
    });
    encode(&msg, counter, cfg).expect("encodes")
}

/// A protocol frame as it goes onto the bus.
pub(crate) fn on_bus(raw: &RawFrame) -> Frame {
    Frame::from_array(raw.id, raw.data)
}

/// Sends one valve command with the alive counter `*counter`, then
/// advances it.
pub(crate) fn send_command(
    bus: &mut SocketCanBus,
    mode: ValveMode,
    counter: &mut u8,
    cfg: &ProtocolConfig,
) {
    let current_a = if mode == ValveMode::Active {
        0.001
    } else {
        0.0
    };
    let frame = command(mode, current_a, *counter, cfg);
    *counter = (*counter + 1) & 0x0F;
    bus.send(&on_bus(&frame)).expect("send");
}

/// CLOCK_MONOTONIC now, ms.
pub(crate) fn mono_ms() -> f64 {
    monotonic_now().expect("clock").as_secs_f64() * 1e3
}

/// Sends one command; returns the monotonic times (ms) just before and just
/// after the send: the frame was on the bus in between.
pub(crate) fn timed_send(
    bus: &mut SocketCanBus,
    mode: ValveMode,
    counter: &mut u8,
    cfg: &ProtocolConfig,
) -> (f64, f64) {
    let before = mono_ms();
    send_command(bus, mode, counter, cfg);
    (before, mono_ms())
}
