use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

use rtrb::{Consumer, Producer, RingBuffer};

use crate::{BusError, BusState, CanBus, Frame, IfName};

/// An in-memory CAN bus between two ends, for tests and an in-process
/// simulated plant.
///
/// Each direction is a wait-free single-producer single-consumer ring; after
/// [`pair`](Self::pair) nothing allocates. Frames arrive in the order they were
/// sent; a full ring refuses the frame with [`BusError::TxQueueFull`].
#[derive(Debug)]
pub struct MemoryBus;

impl MemoryBus {
    /// Two connected ends named `mem-a` and `mem-b`; each can hold `capacity`
    /// frames (at least one) in flight towards it.
    pub fn pair(capacity: usize) -> (MemoryBusEnd, MemoryBusEnd) {
        let capacity = capacity.max(1);
        let (a_tx, b_rx) = RingBuffer::new(capacity);
        let (b_tx, a_rx) = RingBuffer::new(capacity);
        (
            MemoryBusEnd::new("mem-a", a_tx, a_rx),
            MemoryBusEnd::new("mem-b", b_tx, b_rx),
        )
    }
}

/// A callback that sees each frame an end puts on the bus.
type Tap = Box<dyn FnMut(&Frame) + Send>;

/// One end of a [`MemoryBus`].
///
/// Its [`BusState`] is set from outside through a [`StateHandle`] to inject
/// faults. While it is `ErrorActive` or `ErrorPassive` frames flow normally;
/// while it is `BusOff` or `Down`, [`send`](CanBus::send) fails with that error
/// and [`try_recv`](CanBus::try_recv) discards arriving frames and returns
/// `Ok(None)`, as a real controller off the bus loses them.
pub struct MemoryBusEnd {
    name: IfName,
    tx: Producer<Frame>,
    rx: Consumer<Frame>,
    state: StateHandle,
    tap: Option<Tap>,
}

impl MemoryBusEnd {
    fn new(name: &'static str, tx: Producer<Frame>, rx: Consumer<Frame>) -> Self {
        Self {
            name: IfName::fixed(name),
            tx,
            rx,
            state: StateHandle(Arc::new(AtomicU8::new(encode(BusState::ErrorActive)))),
            tap: None,
        }
    }

    /// This end's name (`mem-a` or `mem-b`), as used in its errors.
    pub fn name(&self) -> IfName {
        self.name
    }

    /// A handle that sets this end's bus state, from any thread.
    pub fn state_handle(&self) -> StateHandle {
        self.state.clone()
    }

    /// Calls `tap` with every frame this end puts on the bus (not with frames
    /// it refuses). The tap runs on the sending thread inside
    /// [`send`](CanBus::send): keep it short and allocation-free on a real-time
    /// path (e.g. push into another ring).
    pub fn set_tap(&mut self, tap: impl FnMut(&Frame) + Send + 'static) {
        self.tap = Some(Box::new(tap));
    }
}

impl CanBus for MemoryBusEnd {
    fn try_recv(&mut self) -> Result<Option<Frame>, BusError> {
        if matches!(self.state(), BusState::BusOff | BusState::Down) {
            if let Ok(pending) = self.rx.read_chunk(self.rx.slots()) {
                pending.commit_all();
            }
            return Ok(None);
        }
        match self.rx.pop() {
            Ok(frame) => Ok(Some(frame)),
            Err(_) if self.rx.is_abandoned() => match self.rx.pop() {
                // The peer may have sent a last frame before it went away.
                Ok(frame) => Ok(Some(frame)),
                Err(_) => Err(BusError::Disconnected { iface: self.name }),
            },
            Err(_) => Ok(None),
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        let iface = self.name;
        match self.state() {
            BusState::BusOff => return Err(BusError::BusOff { iface }),
            BusState::Down => return Err(BusError::Down { iface }),
            BusState::ErrorActive | BusState::ErrorPassive => {}
        }
        if self.tx.is_abandoned() {
            return Err(BusError::Disconnected { iface });
        }
        self.tx
            .push(*frame)
            .map_err(|_| BusError::TxQueueFull { iface })?;
        if let Some(tap) = &mut self.tap {
            tap(frame);
        }
        Ok(())
    }

    fn state(&self) -> BusState {
        self.state.get()
    }
}

impl fmt::Debug for MemoryBusEnd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("MemoryBusEnd")
            .field("name", &self.name)
            .field("state", &self.state())
            .field("pending", &self.rx.slots())
            .field("tapped", &self.tap.is_some())
            .finish()
    }
}

/// Sets and reads the [`BusState`] of one [`MemoryBusEnd`] (lock-free, `Send + Sync`).
#[derive(Debug, Clone)]
pub struct StateHandle(Arc<AtomicU8>);

impl StateHandle {
    /// Injects `state`; the end reports it and behaves accordingly from its next call.
    pub fn set(&self, state: BusState) {
        self.0.store(encode(state), Ordering::Release);
    }

    /// The state currently injected.
    pub fn get(&self) -> BusState {
        match self.0.load(Ordering::Acquire) {
            0 => BusState::ErrorActive,
            1 => BusState::ErrorPassive,
            2 => BusState::BusOff,
            _ => BusState::Down,
        }
    }
}

fn encode(state: BusState) -> u8 {
    match state {
        BusState::ErrorActive => 0,
        BusState::ErrorPassive => 1,
        BusState::BusOff => 2,
        BusState::Down => 3,
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;
    use embedded_can::{Frame as _, StandardId};

    fn frame(id: u16, seq: u32) -> Frame {
        let id = StandardId::new(id).expect("valid id");
        Frame::new(id, &seq.to_le_bytes()).expect("4 bytes fit")
    }

    #[test]
    fn frames_flow_both_ways_in_order() {
        let (mut a, mut b) = MemoryBus::pair(8);
        for seq in 0..5 {
            a.send(&frame(0x10, seq)).expect("room");
        }
        b.send(&frame(0x20, 99)).expect("room");
        for seq in 0..5 {
            assert_eq!(b.try_recv(), Ok(Some(frame(0x10, seq))));
        }
        assert_eq!(b.try_recv(), Ok(None));
        assert_eq!(a.try_recv(), Ok(Some(frame(0x20, 99))));
        assert_eq!(a.try_recv(), Ok(None));
    }

    #[test]
    fn a_full_ring_refuses_the_frame_without_waiting() {
        let (mut a, mut b) = MemoryBus::pair(2);
        a.send(&frame(1, 0)).expect("room");
        a.send(&frame(1, 1)).expect("room");
        let error = a.send(&frame(1, 2)).expect_err("ring full");
        assert_eq!(error, BusError::TxQueueFull { iface: a.name() });
        assert_eq!(
            error.to_string(),
            "transmit queue of CAN interface mem-a is full"
        );
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 0))));
        a.send(&frame(1, 3)).expect("room again");
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 1))));
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 3))));
        assert_eq!(b.try_recv(), Ok(None));
    }

    #[test]
    fn zero_capacity_still_carries_one_frame() {
        let (mut a, mut b) = MemoryBus::pair(0);
        a.send(&frame(1, 0)).expect("room for one");
        assert!(a.send(&frame(1, 1)).is_err());
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 0))));
    }

    #[test]
    fn error_passive_is_reported_and_frames_still_flow() {
        let (mut a, mut b) = MemoryBus::pair(4);
        a.state_handle().set(BusState::ErrorPassive);
        assert_eq!(a.state(), BusState::ErrorPassive);
        assert_eq!(b.state(), BusState::ErrorActive);
        a.send(&frame(1, 7)).expect("passive nodes still send");
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 7))));
    }

    #[test]
    fn bus_off_refuses_sends_and_loses_arriving_frames() {
        let (mut a, mut b) = MemoryBus::pair(4);
        let handle = a.state_handle();
        b.send(&frame(2, 1)).expect("room");
        handle.set(BusState::BusOff);
        assert_eq!(a.state(), BusState::BusOff);
        let error = a.send(&frame(1, 0)).expect_err("bus-off");
        assert_eq!(error.to_string(), "CAN interface mem-a is bus-off");
        assert_eq!(a.try_recv(), Ok(None));
        assert_eq!(b.try_recv(), Ok(None), "nothing was sent while bus-off");

        handle.set(BusState::ErrorActive);
        assert_eq!(a.try_recv(), Ok(None), "frames sent while bus-off are lost");
        b.send(&frame(2, 2)).expect("room");
        assert_eq!(a.try_recv(), Ok(Some(frame(2, 2))));
        a.send(&frame(1, 3)).expect("back on the bus");
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 3))));
    }

    #[test]
    fn down_refuses_sends_with_a_clear_error() {
        let (mut a, _b) = MemoryBus::pair(4);
        a.state_handle().set(BusState::Down);
        assert_eq!(a.state(), BusState::Down);
        let error = a.send(&frame(1, 0)).expect_err("down");
        assert_eq!(error.to_string(), "interface mem-a is down");
    }

    #[test]
    fn a_dropped_peer_is_reported_after_its_last_frames() {
        let (mut a, mut b) = MemoryBus::pair(4);
        b.send(&frame(2, 1)).expect("room");
        drop(b);
        assert_eq!(a.try_recv(), Ok(Some(frame(2, 1))));
        let error = a.try_recv().expect_err("peer gone");
        assert_eq!(error.to_string(), "CAN bus mem-a: peer disconnected");
        assert_eq!(a.send(&frame(1, 0)), Err(error));
    }

    #[test]
    fn the_tap_sees_exactly_the_frames_put_on_the_bus() {
        let (mut a, mut b) = MemoryBus::pair(2);
        let seen = Arc::new(Mutex::new(Vec::new()));
        let record = Arc::clone(&seen);
        a.set_tap(move |frame| record.lock().expect("not poisoned").push(*frame));
        a.send(&frame(1, 0)).expect("room");
        a.send(&frame(1, 1)).expect("room");
        assert!(a.send(&frame(1, 2)).is_err(), "ring full: not on the bus");
        assert_eq!(b.try_recv(), Ok(Some(frame(1, 0))));
        a.state_handle().set(BusState::BusOff);
        assert!(a.send(&frame(1, 3)).is_err(), "bus-off: not on the bus");
        assert_eq!(
            *seen.lock().expect("not poisoned"),
            [frame(1, 0), frame(1, 1)]
        );
    }

    #[test]
    fn ends_work_from_two_threads() {
        const COUNT: u32 = 20_000;
        let (mut a, mut b) = MemoryBus::pair(64);
        let sender = std::thread::spawn(move || {
            let mut seq = 0;
            while seq < COUNT {
                match a.send(&frame(1, seq)) {
                    Ok(()) => seq += 1,
                    Err(BusError::TxQueueFull { .. }) => std::thread::yield_now(),
                    Err(other) => panic!("unexpected error: {other}"),
                }
            }
            a
        });
        let mut expected = 0;
        while expected < COUNT {
            match b.try_recv().expect("peer alive until done") {
                Some(received) => {
                    assert_eq!(received, frame(1, expected));
                    expected += 1;
                }
                None => std::thread::yield_now(),
            }
        }
        let a = sender.join().expect("sender finished");
        assert_eq!(b.try_recv(), Ok(None));
        drop(a);
    }
}
