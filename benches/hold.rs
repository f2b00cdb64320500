//! `cargo bench --bench hold`: why planned grasps do not hold. Not a timing: over many frames
//! of the peg (both cameras of experiments/peg.yaml, the part at a new pose in each), every
//! candidate of gqcnn's image sampler (the policy's seeds, before any network ranks them) is
//! carried to 3D as the evaluation carries it and closed on the part; the same for the 3D
//! antipodal sampler's grasps on the pick scene. Prints the share that holds, the causes, and
//! the share by depth below the part's top, by image angle error and by where on the part, and
//! the finger sides of the open hand's collisions.

use std::collections::BTreeMap;

use orchestrate::grasp::close::CloseFailure;
use orchestrate::grasp::gripper::Gripper;
use orchestrate::grasp::sampler::Sampler;
use orchestrate::policy::Table;
use orchestrate::policy::sampler::{DepthView, max_width_px, sample};
use orchestrate::render::depth::{TABLE_ID, render_part};
use orchestrate::render::frames::{POSE, frame_pose, frame_rng};
use orchestrate::scene::{Scene, rest_on_table};
use parry3d_f64::math::Vector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The analysis uses a part of the tests' helpers.
mod common;

const FRAMES: u64 = 40;
const CANDIDATES: usize = 100;
/// The peg's thick part starts here along the object's x.
const THICK_PART_X: f64 = 0.02;

/// Held and tried, by bin, in the order the bins were first met.
#[derive(Default)]
struct Tally {
    by: Vec<(String, (usize, usize))>,
}

impl Tally {
    /// A tally whose bins print in this order.
    fn of(bins: &[&str]) -> Tally {
        Tally {
            by: bins.iter().map(|b| (b.to_string(), (0, 0))).collect(),
        }
    }

    fn add(&mut self, bin: impl Into<String>, held: bool) {
        let bin = bin.into();
        let i = match self.by.iter().position(|(b, _)| *b == bin) {
            Some(i) => i,
            None => {
                self.by.push((bin, (0, 0)));
                self.by.len() - 1
            }
        };
        let e = &mut self.by[i].1;
        e.0 += usize::from(held);
        e.1 += 1;
    }

    fn print(&self, title: &str) {
        println!("  {title}:");
        for (bin, (held, n)) in &self.by {
            println!(
                "    {bin:<28} {held:>5} / {n:<5} held ({:.0}%)",
                100.0 * *held as f64 / (*n).max(1) as f64
            );
        }
    }
}

const DEPTHS: [(f64, &str); 5] = [
    (0.0, "TCP above the top"),
    (2.0, "0-2 mm below the top"),
    (5.0, "2-5 mm"),
    (10.0, "5-10 mm"),
    (f64::INFINITY, "10 mm or more"),
];

const ANGLES: [(f64, &str); 5] = [
    (5.0, "jaw within 5 deg of across"),
    (10.0, "5-10 deg"),
    (20.0, "10-20 deg"),
    (45.0, "20-45 deg"),
    (f64::INFINITY, "45 deg or more"),
];

fn bin(x: f64, edges: &[(f64, &'static str)]) -> &'static str {
    edges
        .iter()
        .find(|(e, _)| x < *e)
        .map_or(edges[edges.len() - 1].1, |(_, name)| name)
}

fn names(edges: &[(f64, &'static str)]) -> Vec<&'static str> {
    edges.iter().map(|(_, n)| *n).collect()
}

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let exp = common::peg();
    let assembly = exp.assembly().unwrap().unwrap();
    let policy = &exp.evaluate.as_ref().expect("the peg evaluates").policy;
    let placement = &exp.render.as_ref().expect("the peg renders").placement;
    let solid = assembly.part.solid().unwrap();
    let com = solid.mass_properties().com;
    let gripper: &Gripper = &exp.gripper;
    let t_table_object = rest_on_table(&solid, &assembly.pick.resting(), [0.0, 0.0]).unwrap();
    println!(
        "gqcnn's image sampler ({CANDIDATES} candidates per frame, {FRAMES} frames, approach \
         {:?}, depth offsets {:?} m) against the 3D sampler; friction {}",
        policy.approach, policy.sampler.depth_offsets_m, exp.sampler.friction
    );
    for (camera_name, camera) in &exp.cameras {
        let k = camera.intrinsics.resolve().unwrap();
        let t_world_camera = camera.extrinsics.resolve().unwrap();
        let (mut all, mut depth, mut angle) = (
            Tally::default(),
            Tally::of(&names(&DEPTHS)),
            Tally::of(&names(&ANGLES)),
        );
        let mut place = Tally::of(&["on the thin part", "on the thick part"]);
        let mut causes: BTreeMap<String, usize> = BTreeMap::new();
        let (mut left, mut right) = (0, 0);
        let (mut fc_failures, mut fc_off_faces) = (0, 0);
        for i in 0..FRAMES {
            let t_world_object =
                frame_pose(&t_table_object, placement, &mut frame_rng(POSE, 7000 + i));
            let frame = render_part(&k, &t_world_camera, &solid, &t_world_object);
            let mask: Vec<bool> = frame.mask.iter().map(|&m| m != TABLE_ID).collect();
            let view = DepthView {
                width: frame.width,
                height: frame.height,
                depth: &frame.depth,
                mask: Some(&mask),
            };
            let scene = Scene::new("pick", t_world_object, &[]).unwrap();
            let sampler = Sampler::new(&solid, com, &scene, gripper, &exp.sampler);
            let top_z = solid
                .surface_triangles(&t_world_object)
                .iter()
                .flatten()
                .map(|p| p.z)
                .fold(f64::MIN, f64::max);
            let mut rng = ChaCha8Rng::seed_from_u64(i);
            let width_px = max_width_px(&view, &k, policy.sampler.gripper_width_m);
            for g in sample(&view, &k, &policy.sampler, CANDIDATES, &mut rng) {
                let table = Table::under(&t_world_camera, &view, &g, width_px);
                let t_world_tcp = t_world_camera * g.t_camera_grasp(&k, policy.approach, &table);
                let t_object_tcp = t_world_object.inverse() * t_world_tcp;
                let closed = sampler.close(&t_object_tcp);
                let held = closed.is_ok();
                all.add("all", held);
                let below_top_mm = (top_z - t_world_tcp.translation.z) * 1e3;
                depth.add(bin(below_top_mm, &DEPTHS), held);
                // The jaw across the peg is perpendicular to its long axis (object x).
                let jaw = t_object_tcp.rotation * Vector::Y;
                let error_deg = jaw.x.abs().clamp(0.0, 1.0).asin().to_degrees();
                angle.add(bin(error_deg, &ANGLES), held);
                let x = t_object_tcp.translation.x;
                place.add(
                    if x < THICK_PART_X {
                        "on the thin part"
                    } else {
                        "on the thick part"
                    },
                    held,
                );
                if let Err(failure) = &closed {
                    *causes.entry(failure.cause()).or_default() += 1;
                    match failure {
                        CloseFailure::OpenHandCollision { hits } => {
                            left += hits.iter().filter(|h| h.hand == "left finger").count();
                            right += hits.iter().filter(|h| h.hand == "right finger").count();
                        }
                        CloseFailure::NoForceClosure { .. } => {
                            fc_failures += 1;
                            // Does the jaws' line of action meet a face that faces the jaw
                            // (the sides), or leave through the top or an edge?
                            let faced = [1.0, -1.0].iter().all(|&side| {
                                sampler
                                    .line_contact(&t_object_tcp, side)
                                    .is_some_and(|c| c.normal_in.dot(jaw).abs() > 0.7)
                            });
                            if !faced {
                                fc_off_faces += 1;
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
        println!("\ncamera `{camera_name}`:");
        all.print("image sampler candidates");
        depth.print("by TCP depth below the part's top");
        angle.print("by the jaw's angle off across the peg");
        place.print("by where on the part");
        println!("  why the others do not hold:");
        for (cause, n) in &causes {
            println!("    {cause:<40} {n}");
        }
        println!("  open hand collisions by finger: left {left}, right {right}");
        println!(
            "  no force closure: {fc_failures}, of which {fc_off_faces} with the line of action \
             leaving through a face more than 45 deg off the jaw (the top, an edge) or missing"
        );
    }

    // The 3D antipodal sampler's grasps on the pick scene, closed the same way.
    let scene = assembly.pick_scene().build(&solid).unwrap();
    let sampler = Sampler::new(&solid, com, &scene, gripper, &exp.sampler);
    let mut tally = Tally::default();
    for seed in 0..10 {
        for g in sampler.run(seed, 20).0 {
            tally.add(
                "3D sampler grasps",
                sampler.close(&g.t_object_grasp).is_ok(),
            );
        }
    }
    println!("\nthe 3D antipodal sampler on the pick scene:");
    tally.print("closed as the evaluation closes them");
}
