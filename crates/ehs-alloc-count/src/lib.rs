//! A counting global allocator for the no-allocation tests of the real-time paths.
//!
//! Install it in a test binary and measure a closure:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;
//!
//! assert_eq!(ehs_alloc_count::allocations_during(|| hot_path()), 0);
//! ```
//!
//! Counts are per thread, so other test threads cannot disturb a measurement.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static DEALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count_one() {
    // `try_with` fails only while the thread is being torn down.
    let _ = ALLOCATIONS.try_with(|count| count.set(count.get() + 1));
}

fn count_free() {
    let _ = DEALLOCATIONS.try_with(|count| count.set(count.get() + 1));
}

/// Forwards to the system allocator and counts every allocation and reallocation, and
/// every free, made by the calling thread.
pub struct CountingAllocator;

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
        count_free();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations made by this thread so far (only meaningful with [`CountingAllocator`]
/// installed as the global allocator).
pub fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Frees made by this thread so far (old data must be freed off the real-time thread).
pub fn deallocations() -> u64 {
    DEALLOCATIONS.with(Cell::get)
}

/// Allocations made by this thread while running `work`.
pub fn allocations_during(work: impl FnOnce()) -> u64 {
    let before = allocations();
    work();
    allocations() - before
}
