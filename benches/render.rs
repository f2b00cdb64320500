//! `cargo bench --bench render`: 640 x 480 depth frames of the peg on the table per second,
//! rasterised on 2 threads (one frame per thread at a time), the part at a new (x, y, yaw) in
//! every frame; and grasp crops per second.

use std::hint::black_box;
use std::time::{Duration, Instant};

use orchestrate::dataset::crop::{DepthImage, grasp_crop};
use orchestrate::render::camera::{IntrinsicsSpec, look_at};
use orchestrate::render::depth::{Drawable, render};
use orchestrate::scene::{Resting, rest_on_table};
use parry3d_f64::math::{Pose3, Rot3, Vector};

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;

const THREADS: usize = 2;
const FRAMES: usize = 200;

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
    let t_table_object = rest_on_table(&solid, &Resting::MostProbable, [0.0, 0.0]).unwrap();
    let k = IntrinsicsSpec::Primesense.resolve().unwrap();
    let camera = look_at(Vector::new(0.5, 0.0, 0.7), Vector::new(0.5, 0.0, 0.0)).unwrap();
    let frame = |i: usize| {
        let t = i as f64;
        let place = Pose3::from_parts(
            Vector::new(0.45 + 0.001 * (t % 100.0), -0.05 + 0.0007 * t % 0.1, 0.0),
            Rot3::from_rotation_z(t),
        );
        let triangles = solid.surface_triangles(&(place * t_table_object));
        black_box(render(
            &k,
            &camera,
            &[Drawable {
                id: 1,
                triangles: &triangles,
            }],
        ));
    };
    let rounds: Vec<Duration> = (0..5)
        .map(|_| {
            let start = Instant::now();
            std::thread::scope(|s| {
                for th in 0..THREADS {
                    let frame = &frame;
                    s.spawn(move || (th..FRAMES).step_by(THREADS).for_each(frame));
                }
            });
            start.elapsed()
        })
        .collect();
    let mut rounds = rounds;
    rounds.sort();
    let fps = FRAMES as f64 / rounds[rounds.len() / 2].as_secs_f64();

    // Grasp crops: 128 px squares turned and resampled to 32 x 32 from a frame of the peg.
    let t_world_object = Pose3::from_translation(Vector::new(0.5, 0.0, 0.0)) * t_table_object;
    let triangles = solid.surface_triangles(&t_world_object);
    let depth = render(
        &k,
        &camera,
        &[Drawable {
            id: 1,
            triangles: &triangles,
        }],
    )
    .depth;
    let image = DepthImage {
        width: 640,
        height: 480,
        depth: &depth,
    };
    const CROPS: usize = 20_000;
    let mut crop_rounds: Vec<Duration> = (0..5)
        .map(|_| {
            let start = Instant::now();
            std::thread::scope(|s| {
                for th in 0..THREADS {
                    let image = &image;
                    s.spawn(move || {
                        for i in (th..CROPS).step_by(THREADS) {
                            let t = i as f64;
                            black_box(grasp_crop(
                                image,
                                300.0 + t % 40.0,
                                220.0 + t % 30.0,
                                t * 0.01,
                                128,
                            ));
                        }
                    });
                }
            });
            start.elapsed()
        })
        .collect();
    crop_rounds.sort();
    let crops = CROPS as f64 / crop_rounds[2].as_secs_f64();
    println!("render benchmark: peg on the table, 640 x 480, {THREADS} threads");
    println!("  depth + mask + shade frames   {fps:8.0} per second (median of 5)   target >= 300");
    println!(
        "  grasp crops 128 -> 32 x 32    {crops:8.0} per second (median of 5)   target >= 20000"
    );
}
