//! `Trajectory::sample` must not allocate: it runs on the 1 kHz real-time thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use ehs_trajectory::{Blend, CsvPath, ReferenceParams, Trajectory, TrajectorySpec};

/// Counts allocations made by the current thread while counting is switched on.
struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Allocations made by `f` on this thread.
fn allocations_during(f: impl FnOnce()) -> usize {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn sampling_never_allocates() {
    let params = ReferenceParams::default();
    let mut csv = String::from("time_s,angle_rad\n");
    for i in 0..200 {
        let t = f64::from(i) * 0.01;
        csv.push_str(&format!("{t},{}\n", (3.0 * t).sin() * 0.3));
    }
    let trajectories: Vec<Box<dyn Trajectory>> = vec![
        TrajectorySpec::Sine.build_blended(&params, 0.1).unwrap(),
        TrajectorySpec::Step.build_blended(&params, -0.1).unwrap(),
        TrajectorySpec::Gait.build_blended(&params, 0.0).unwrap(),
        Box::new(Blend::new(0.0, 0.5, CsvPath::parse("mem.csv", &csv).unwrap()).unwrap()),
    ];
    let times: Vec<f64> = (0..20_000).map(|i| f64::from(i) * 1e-3).collect();
    let mut checksum = 0.0;
    let n = allocations_during(|| {
        for traj in &trajectories {
            for &t in &times {
                let s = traj.sample(t);
                checksum += s.pos_rad + s.vel_rad_s + s.acc_rad_s2 + s.jerk_rad_s3;
            }
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(n, 0, "sample() allocated {n} times");
}
