//! `cargo bench --bench policy`: planning one grasp on a 640 x 480 depth frame of the peg with
//! the shipped GQCNN-2.0 (models/gqcnn-2.0-base) and the peg experiment's policy: the whole
//! plan (sampler, 3 rounds of mixture refits, 400 crops scored), and its parts, the antipodal
//! sampler alone and one batch of 400 crops through the network, and the whole plan again with
//! the open fingers checked against the image (`policy.hand`). Medians over 10 frames, the
//! part at a new pose in each, in this process, in exact numerics and then in fast
//! (`support/modes.rs`). Last, the ranking that bfloat16 convolutions keep: Spearman's correlation of
//! the last frame's crops' qualities in bf16 and fp32 (whatever the CPU; where it lacks bf16
//! kernels that pass is slow).

use std::path::Path;
use std::time::Instant;

use orchestrate::dataset::crop::{DepthImage, grasp_crop};
use orchestrate::model::Gqcnn;
use orchestrate::model::planner::SCORING_BATCH;
use orchestrate::policy::ImageGrasp;
use orchestrate::policy::cem::plan;
use orchestrate::policy::hand::HandSpec;
use orchestrate::policy::sampler::{DepthView, sample};
use orchestrate::policy::spec::PolicySpec;
use orchestrate::policy::table::Plane;
use orchestrate::render::depth::{Drawable, TABLE_ID, render};
use orchestrate::render::frames::{POSE, frame_pose, frame_rng};
use orchestrate::scene::rest_on_table;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;
use common::median;

const FRAMES: u64 = 10;
const BATCHES: [usize; 4] = [16, 32, 64, 128];

#[path = "support/modes.rs"]
mod modes;

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let (Some(numerics), _) = modes::per_mode() else {
        return;
    };
    let exp = &common::peg();
    let assembly = exp
        .assembly()
        .unwrap()
        .expect("the peg experiment has an assembly");
    let render_spec = exp.render.as_ref().expect("the peg renders frames");
    let policy = &exp.evaluate.as_ref().expect("the peg evaluates").policy;
    let camera = &exp.cameras[&render_spec.camera];
    let k = camera.intrinsics.resolve().unwrap();
    let t_world_camera = camera.extrinsics.resolve().unwrap();
    let solid = assembly.part.solid().unwrap();
    let t_table_object = rest_on_table(&solid, &assembly.pick.resting(), [0.0, 0.0]).unwrap();
    let (mut net, _) = Gqcnn::load(Path::new("models/gqcnn-2.0-base")).unwrap();
    net.set_numerics(&numerics);
    let crop_size = 96;
    println!(
        "libtorch threads: {}; {} x {} frames, crops {crop_size} px",
        tch::get_num_threads(),
        k.width,
        k.height
    );
    let with_hand = PolicySpec {
        hand: Some(HandSpec::default()),
        ..policy.clone()
    };
    let (mut whole, mut sampling, mut scoring) = (Vec::new(), Vec::new(), Vec::new());
    let (mut whole_with_hand, mut refused) = (Vec::new(), 0);
    let mut scored = 0;
    let mut by_batch = vec![Vec::new(); BATCHES.len()];
    let mut last_crops = (Vec::new(), Vec::new());
    for i in 0..FRAMES {
        let t_world_object = frame_pose(
            &t_table_object,
            &render_spec.placement,
            &mut frame_rng(POSE, 5000 + i),
        );
        let triangles = solid.surface_triangles(&t_world_object);
        let frame = render(
            &k,
            &t_world_camera,
            &[Drawable {
                id: 1,
                triangles: &triangles,
            }],
        );
        let mask: Vec<bool> = frame.mask.iter().map(|&m| m != TABLE_ID).collect();
        let view = DepthView {
            width: frame.width,
            height: frame.height,
            depth: &frame.depth,
            mask: Some(&mask),
        };
        let image = DepthImage {
            width: frame.width,
            height: frame.height,
            depth: &frame.depth,
        };
        let quality_in = |grasps: &[ImageGrasp], batch: usize| {
            let crops: Vec<f32> = grasps
                .iter()
                .flat_map(|g| grasp_crop(&image, g.u, g.v, g.angle, crop_size))
                .collect();
            let depths: Vec<f32> = grasps.iter().map(|g| g.depth as f32).collect();
            net.predict(&crops, &depths, batch)
        };
        let quality = |grasps: &[ImageGrasp]| quality_in(grasps, SCORING_BATCH);
        let start = Instant::now();
        let p = plan(
            &view,
            &k,
            policy,
            None,
            &mut ChaCha8Rng::seed_from_u64(i),
            &mut |g| Ok(quality(g)),
        )
        .unwrap()
        .expect("the peg has antipodal grasps");
        whole.push(start.elapsed().as_secs_f64());
        scored = p.scored;

        let start = Instant::now();
        let checked = plan(
            &view,
            &k,
            &with_hand,
            Some(Plane::from_pose(&t_world_camera).up),
            &mut ChaCha8Rng::seed_from_u64(i),
            &mut |g| Ok(quality(g)),
        )
        .unwrap()
        .expect("the peg has grasps the hand can execute");
        whole_with_hand.push(start.elapsed().as_secs_f64());
        refused += checked.refused_by_hand;

        let start = Instant::now();
        let seeds = sample(
            &view,
            &k,
            &policy.sampler,
            policy.seed_samples,
            &mut ChaCha8Rng::seed_from_u64(i),
        );
        sampling.push(start.elapsed().as_secs_f64());

        let batch: Vec<ImageGrasp> = seeds.iter().cycle().take(p.scored).copied().collect();
        let start = Instant::now();
        std::hint::black_box(quality(&batch));
        scoring.push(start.elapsed().as_secs_f64());
        for (j, b) in BATCHES.iter().enumerate() {
            let start = Instant::now();
            std::hint::black_box(quality_in(&batch, *b));
            by_batch[j].push(start.elapsed().as_secs_f64());
        }
        last_crops = (
            batch
                .iter()
                .flat_map(|g| grasp_crop(&image, g.u, g.v, g.angle, crop_size))
                .collect(),
            batch.iter().map(|g| g.depth as f32).collect(),
        );
    }
    let (plain, checked) = (median(whole), median(whole_with_hand));
    println!(
        "plan: median {:.3} s per frame ({scored} candidates scored; target 1 s)",
        plain
    );
    println!(
        "plan with the hand check: median {checked:.3} s per frame, {:.2}x without it (target \
         1.2x); {refused} candidates refused over the {FRAMES} frames",
        checked / plain
    );
    println!(
        "  antipodal sampler: median {:.3} s; {scored} crops through GQCNN-2.0 in batches of \
         {SCORING_BATCH}: median {:.3} s",
        median(sampling),
        median(scoring)
    );
    for (b, times) in BATCHES.iter().zip(by_batch) {
        println!(
            "  the same crops in batches of {b}: median {:.3} s",
            median(times)
        );
    }
    if numerics.mode == orchestrate::model::numerics::Mode::Fast {
        let (crops, depths) = &last_crops;
        let mut qualities = Vec::new();
        for kind in [tch::Kind::Float, tch::Kind::BFloat16] {
            net.conv_kind = kind;
            qualities.push(net.predict(crops, depths, SCORING_BATCH));
        }
        let worst = qualities[0]
            .iter()
            .zip(&qualities[1])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        println!(
            "bf16 convolutions against fp32 on the last frame's {} crops: Spearman {:.4}, \
             largest quality difference {worst:.4}",
            depths.len(),
            spearman(&qualities[0], &qualities[1])
        );
    }
}

/// Spearman's rank correlation (ties take their mean rank).
fn spearman(a: &[f32], b: &[f32]) -> f64 {
    let ranks = |x: &[f32]| {
        let mut order: Vec<usize> = (0..x.len()).collect();
        order.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        let mut i = 0;
        while i < order.len() {
            let mut j = i;
            while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
                j += 1;
            }
            for &k in &order[i..=j] {
                r[k] = (i + j) as f64 / 2.0;
            }
            i = j + 1;
        }
        r
    };
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let mean = (n - 1.0) / 2.0;
    let cov: f64 = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| (x - mean) * (y - mean))
        .sum();
    let var = |r: &[f64]| r.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
    cov / (var(&ra) * var(&rb)).sqrt()
}
