//! The per-cycle calls of `MemoryBus` must not touch the heap.

use ehs_alloc_count::allocations_during;
use ehs_can::embedded_can::Frame as _;
use ehs_can::{BusState, CanBus, Frame, MemoryBus, StandardId};

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

#[test]
fn counting_allocator_sees_allocations() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn memory_bus_cycles_do_not_allocate() {
    let (mut controller, mut plant) = MemoryBus::pair(4);
    let plant_state = plant.state_handle();
    let id = StandardId::new(0x101).expect("valid id");
    let mut received = 0u32;
    let allocations = allocations_during(|| {
        for cycle in 0..10_000u32 {
            let command = Frame::new(id, &cycle.to_le_bytes()).expect("4 bytes fit");
            controller.send(&command).expect("room");
            if let Ok(Some(frame)) = plant.try_recv() {
                plant.send(&frame).expect("room");
            }
            while let Ok(Some(_)) = controller.try_recv() {
                received += 1;
            }
            // Error paths must not allocate either.
            if cycle % 1000 == 0 {
                plant_state.set(BusState::BusOff);
                assert!(plant.send(&command).is_err());
                assert_eq!(plant.try_recv(), Ok(None));
                plant_state.set(BusState::ErrorActive);
            }
        }
    });
    assert_eq!(allocations, 0);
    assert!(received > 9_000, "received {received}");
}
