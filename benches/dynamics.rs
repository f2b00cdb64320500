//! `cargo bench --bench dynamics`: the contact simulation of a trial, one core.
//!
//! The peg's pick grasps (sampled and labelled by the pipeline itself, as the robot bench
//! takes them), each simulated through close, lift, tugs, carry, insertion and release into
//! the fixture of experiments/peg.yaml, the place planned from the grasp. Prints the CPU
//! seconds per trial (target at most 0.25, a 40-frame set in under 10 s of one core) and the
//! outcomes by failing phase.

use std::collections::BTreeMap;

use orchestrate::dynamics::{DynamicsSpec, PartBody, Trial, simulate};
use parry3d_f64::math::Pose3;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;

const TRIALS: usize = 40;

/// CPU seconds (user + system) of this process so far.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let labels = common::peg_labels("bench-dynamics");
    let exp = common::peg();
    let assembly = exp.assembly().unwrap().unwrap();
    let solid = assembly.part.solid().unwrap();
    let pick = assembly.pick_scene().build(&solid).unwrap();
    let place = assembly.place_scene().build(&solid).unwrap();
    let body = PartBody::of(&solid).unwrap();
    let spec = DynamicsSpec::default();
    // Every labelled grasp, and again from the start until there are 40 trials: the peg has
    // fewer distinct ones.
    let grasps: Vec<_> = labels
        .valid
        .iter()
        .chain(&labels.invalid)
        .cycle()
        .take(TRIALS)
        .collect();
    let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
    let mut seconds = Vec::new();
    for g in &grasps {
        let t_object_tcp = Pose3::from(&g.pose);
        let trial = Trial {
            part: &body,
            t_world_object_pick: pick.t_world_object,
            t_world_tcp: pick.t_world_object * t_object_tcp,
            opening: exp.gripper.opening,
            t_world_object_place: place.t_world_object,
            t_world_tcp_place: place.t_world_object * t_object_tcp,
            obstacles: &place.obstacles,
        };
        let start = cpu_seconds();
        let outcome = simulate(&spec, &trial).unwrap();
        seconds.push(cpu_seconds() - start);
        let key = match &outcome.failure {
            None => "placed".to_string(),
            Some(f) => format!("{:?}: {}", f.phase, f.cause),
        };
        *outcomes.entry(key).or_default() += 1;
    }
    let total: f64 = seconds.iter().sum();
    println!(
        "dynamic trial (close, lift, 5 tugs, carry, insert, release at {} Hz): {:.3} CPU s per \
         trial (median {:.3}, slowest {:.3}) over {} peg grasps, {:.2} CPU s in all; \
         target <= 0.25 per trial, a 40-frame set in under 10 s",
        spec.rate_hz,
        total / seconds.len() as f64,
        common::median(seconds.clone()),
        seconds.iter().copied().fold(0.0, f64::max),
        seconds.len(),
        total
    );
    for (outcome, n) in &outcomes {
        println!("  {n:>3}  {outcome}");
    }
}
