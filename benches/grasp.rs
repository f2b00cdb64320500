//! `cargo bench --bench grasp`: grasp sampling throughput on the paper's peg, 2 cores.
//!
//! - Ferrari-Canny L1 evaluations per second on one core (two soft contacts, 20 wrenches);
//! - candidate grasps screened per second (contacts, force closure, swept-hand and closing
//!   collisions), the peg's pick scene, two threads;
//! - robust qualities per second (25 perturbed re-closings each), two threads;
//! - `orchestrate run experiments/peg.yaml` with an empty cache (sample and label), median of 5.

use std::hint::black_box;
use std::process::Command;
use std::time::{Duration, Instant};

use orchestrate::grasp::sampler::Sampler;
use orchestrate::grasp::{Contact, ContactModel, ferrari_canny_l1};
use parry3d_f64::math::Vector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;

const THREADS: usize = 2;

fn median(mut xs: Vec<Duration>) -> Duration {
    xs.sort();
    xs[xs.len() / 2]
}

fn ferrari_canny_per_eval() -> f64 {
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
    let rounds = (0..15)
        .map(|_| {
            let start = Instant::now();
            for c in &contacts {
                black_box(ferrari_canny_l1(black_box(c), Vector::ZERO, &model));
            }
            start.elapsed()
        })
        .collect();
    median(rounds).as_secs_f64() / contacts.len() as f64
}

/// Runs `work(thread)` on THREADS threads at once and returns the wall time.
fn parallel(work: impl Fn(usize) + Sync) -> Duration {
    let start = Instant::now();
    std::thread::scope(|s| {
        for t in 0..THREADS {
            let work = &work;
            s.spawn(move || work(t));
        }
    });
    start.elapsed()
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let exp = &common::peg();
    let assembly = exp
        .assembly()
        .unwrap()
        .expect("the peg experiment has an assembly");
    let solid = assembly.part.solid().unwrap();
    let com = solid.mass_properties().com;
    let scene = assembly.pick_scene().build(&solid).unwrap();
    let mut config = exp.sampler.clone();
    config.max_approach_angle_deg = assembly.pick.sampling.max_approach_angle_deg;
    let sampler = Sampler::new(&solid, com, &scene, &exp.gripper, &config);

    let fc = ferrari_canny_per_eval();

    const SCREENED: usize = 20_000;
    let screen = median(
        (0..5)
            .map(|_| {
                parallel(|t| {
                    black_box(sampler.screen(t as u64, SCREENED));
                })
            })
            .collect(),
    );
    let candidates_per_s = (SCREENED * THREADS) as f64 / screen.as_secs_f64();
    // Most draws fail at the friction cone or the width; those that pass go through the
    // collision checks, the expensive part.
    let counts = sampler.screen(0, SCREENED);
    let checked_per_s = candidates_per_s * counts.antipodal as f64 / counts.candidates as f64;

    let (grasps, _) = sampler.run(1, 20);
    let robust = median(
        (0..5)
            .map(|_| {
                parallel(|t| {
                    let mut rng = ChaCha8Rng::seed_from_u64(t as u64);
                    for g in &grasps {
                        black_box(sampler.robust_quality(&g.t_object_grasp, &mut rng));
                    }
                })
            })
            .collect(),
    );
    let robust_per_s = (grasps.len() * THREADS) as f64 / robust.as_secs_f64();

    let exe = env!("CARGO_BIN_EXE_orchestrate");
    let runs: Vec<Duration> = (0..5)
        .map(|i| {
            let cache = common::scratch(&format!("bench-peg-{i}"));
            let start = Instant::now();
            let out = Command::new(exe)
                // The target `label`: sample and label, not the fine-tune and evaluation
                // that the experiment has since gained.
                .args(["run", "experiments/peg.yaml", "label", "--cache"])
                .arg(&cache)
                .output()
                .unwrap();
            let elapsed = start.elapsed();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let _ = std::fs::remove_dir_all(&cache);
            elapsed
        })
        .collect();

    println!("grasp benchmark ({THREADS} threads where marked)");
    println!(
        "  Ferrari-Canny L1, 2 soft contacts, 1 thread   {:9.1} us   {:9.0} per second",
        fc * 1e6,
        1.0 / fc
    );
    println!("  candidates drawn and screened, peg pick scene {candidates_per_s:9.0} per second");
    println!(
        "    of which antipodal, then collision-checked  {checked_per_s:9.0} per second        target >= 20000 ({} of {} draws; {} collision-free)",
        counts.antipodal, counts.candidates, counts.collision_free
    );
    println!(
        "  robust qualities (25 samples each)            {:9.0} per second        target >= 200",
        robust_per_s
    );
    println!(
        "  sample + label for the peg, empty cache       {:9.1} ms (median of 5)  target <= 2000 ms",
        ms(median(runs))
    );
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
