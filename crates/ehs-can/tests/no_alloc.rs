//! The per-cycle calls of `MemoryBus` must not touch the heap.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use ehs_can::embedded_can::Frame as _;
use ehs_can::{BusState, CanBus, Frame, MemoryBus, StandardId};

/// Counts allocations made by the current thread, so that other test threads
/// cannot disturb a measurement.
struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count_one() {
    // `try_with` fails only while the thread is being torn down.
    let _ = ALLOCATIONS.try_with(|count| count.set(count.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn allocations_during(work: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.with(Cell::get);
    work();
    ALLOCATIONS.with(Cell::get) - before
}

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
