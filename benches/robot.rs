//! `cargo bench --bench robot`: the Panda on the paper's peg, one core.
//!
//! - analytic IK calls per second (one q7, all branches, each checked by forward kinematics);
//! - the full pick-and-place check per grasp (grasp and place IK over the q7 samples,
//!   approach, lift, lower, opening, retreat, every 0.01 m with collisions), over the peg's
//!   de-duplicated pick grasps, median of the per-grasp times (target at most 1 ms).

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use orchestrate::robot::ik::solve;
use orchestrate::robot::kinematics::{Joints, Q_MAX, Q_MIN, tcp};
use orchestrate::spec;
use orchestrate::stages::Experiment;
use parry3d_f64::math::Pose3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "../tests/common/mod.rs"]
mod common;
use common::median;

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let targets: Vec<(Pose3, f64)> = (0..2000)
        .map(|_| {
            let q: Joints = std::array::from_fn(|i| rng.random_range(Q_MIN[i]..=Q_MAX[i]));
            (tcp(&q), q[6])
        })
        .collect();
    let rounds: Vec<f64> = (0..7)
        .map(|_| {
            let start = Instant::now();
            for (target, q7) in &targets {
                black_box(solve(black_box(target), *q7, 0.0));
            }
            start.elapsed().as_secs_f64() / targets.len() as f64
        })
        .collect();
    println!(
        "analytic IK (all branches, FK-checked): {:.2} us per call (median of 7 rounds of {})",
        median(rounds) * 1e6,
        targets.len()
    );

    // The peg's pick grasps, sampled and de-duplicated by the pipeline itself.
    let labels = common::peg_labels("bench-robot");
    let e: Experiment = spec::load(Path::new("experiments/peg.yaml"), &[])
        .unwrap()
        .remove(0)
        .experiment;
    let check = e.feasibility().unwrap().pick_place_check().unwrap();
    let grasps: Vec<_> = labels.valid.iter().chain(&labels.invalid).collect();
    let mut per_grasp = Vec::new();
    let mut successes = 0;
    for g in &grasps {
        let pose = Pose3::from(&g.pose);
        let times: Vec<f64> = (0..15)
            .map(|_| {
                let start = Instant::now();
                black_box(check.check(black_box(&pose), g.width));
                start.elapsed().as_secs_f64()
            })
            .collect();
        per_grasp.push(median(times));
        successes += usize::from(check.check(&pose, g.width).is_placed());
    }
    let worst = per_grasp.iter().copied().fold(0.0, f64::max);
    println!(
        "pick-and-place check: median {:.3} ms per grasp over {} peg grasps ({} feasible), \
         slowest {:.3} ms, one core; target <= 1 ms",
        median(per_grasp) * 1e3,
        grasps.len(),
        successes,
        worst * 1e3
    );
}
