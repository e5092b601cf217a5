//! `Trajectory::sample` must not allocate: it runs on the 1 kHz real-time thread.

use ehs_alloc_count::allocations_during;
use ehs_trajectory::{Blend, CsvOptions, CsvPath, ReferenceParams, Trajectory, TrajectorySpec};

#[global_allocator]
static ALLOCATOR: ehs_alloc_count::CountingAllocator = ehs_alloc_count::CountingAllocator;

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
        TrajectorySpec::Excitation
            .build_blended(&params, 0.3)
            .unwrap(),
        Box::new(
            Blend::new(
                0.0,
                0.5,
                CsvPath::parse("mem.csv", &csv, &CsvOptions::default()).unwrap(),
            )
            .unwrap(),
        ),
    ];
    // 50 s: every phase of the excitation (fade-in, steady, fade-out, hold) included.
    let times: Vec<f64> = (0..50_000).map(|i| f64::from(i) * 1e-3).collect();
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
