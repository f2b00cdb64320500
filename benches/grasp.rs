//! `cargo bench --bench grasp`: analytic grasp quality throughput on one core.
//!
//! Ferrari-Canny L1 evaluations per second for two soft contacts (20 wrenches in 6D), the unit
//! of work of the robust metric (25 evaluations per grasp).

use std::hint::black_box;
use std::time::{Duration, Instant};

use orchestrate::grasp::{Contact, ContactModel, ferrari_canny_l1};
use parry3d_f64::math::Vector;

fn median(mut xs: Vec<Duration>) -> Duration {
    xs.sort();
    xs[xs.len() / 2]
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let model = ContactModel::default();
    // Slightly off-axis contacts, as perturbed grasps are, so the hull is not the symmetric one.
    let contacts: Vec<[Contact; 2]> = (0..100)
        .map(|i| {
            let t = i as f64 * 0.001;
            [
                Contact {
                    point: Vector::new(-0.02, t, -t),
                    normal_in: Vector::new(1.0, t, 0.0).normalize(),
                },
                Contact {
                    point: Vector::new(0.02, -t, t),
                    normal_in: Vector::new(-1.0, 0.0, t).normalize(),
                },
            ]
        })
        .collect();
    let per_round = contacts.len();
    let rounds: Vec<Duration> = (0..15)
        .map(|_| {
            let start = Instant::now();
            for c in &contacts {
                black_box(ferrari_canny_l1(black_box(c), Vector::ZERO, &model));
            }
            start.elapsed()
        })
        .collect();
    let per_eval = median(rounds).as_secs_f64() / per_round as f64;
    println!("grasp quality benchmark (one core)");
    println!(
        "  Ferrari-Canny L1, 2 soft contacts   median {:8.1} us   {:8.0} per second",
        per_eval * 1e6,
        1.0 / per_eval
    );
    println!(
        "  robust quality (25 samples)         {:8.0} grasps per second per core",
        1.0 / (25.0 * per_eval)
    );
}
