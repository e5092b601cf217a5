//! The RT side of a cycle (periodic wait, deadline statistics, sample push, the overrun
//! and full-ring paths included) must not touch the heap after start-up.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use ehs_rt::{Clock, CycleSample, CycleStats, MonotonicClock, PeriodicTimer, sample_channel};

/// Counts allocations made by the current thread, so that other test threads cannot
/// disturb a measurement.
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

fn busy_wait_ns(ns: u64) {
    let clock = MonotonicClock;
    let start = clock.now_ns().unwrap();
    while clock.now_ns().unwrap() - start < ns {
        std::hint::spin_loop();
    }
}

#[test]
fn counting_allocator_sees_allocations() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn rt_cycle_does_not_allocate() {
    const PERIOD_NS: u64 = 500_000;
    // Start-up (allowed to allocate): a small ring so that the drop path runs too.
    let (mut sink, mut recorder) = sample_channel(64).unwrap();
    let mut stats = CycleStats::new(2);
    let mut timer = PeriodicTimer::start(PERIOD_NS).unwrap();
    timer.wait().unwrap();

    let mut overruns = 0;
    let allocations = allocations_during(|| {
        for cycle in 1..=200u64 {
            let wake = timer.wait().unwrap();
            if wake.overrun() {
                overruns += 1;
            }
            stats.record(&wake);
            sink.push(CycleSample::new(cycle, &wake));
            std::hint::black_box(timer.since_wake_ns().unwrap());
            // Every 50th cycle overruns on purpose.
            if cycle % 50 == 0 {
                busy_wait_ns(3 * PERIOD_NS);
            }
        }
    });
    assert_eq!(allocations, 0);
    // The paths that must not allocate were really taken.
    assert!(overruns >= 3, "{overruns} overruns");
    assert!(sink.dropped() > 0);
    assert_eq!(stats.counters().cycles, 200);
    assert_eq!(recorder.drain(), 64);
}
