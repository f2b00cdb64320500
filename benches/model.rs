//! `cargo bench --bench model [-- train|infer|finetune]`: GQCNN-2.0 on this machine's CPU, in
//! exact numerics and then in fast (`support/modes.rs`); the PyTorch side runs in the same pinned
//! environment.
//!
//! - train: samples per second of a full training step (batch 64, SGD with momentum) in tch,
//!   side by side with the same network in PyTorch eager (benches/gqcnn_pytorch.py, the
//!   project's venv), interleaved round by round so that both see the same machine load;
//! - batches: tch's training step at batches of 16, 32 and 64, interleaved round by round (what
//!   a recipe's batch size costs per sample on this CPU's caches);
//! - infer: the same at batch 256 without gradients;
//! - finetune: 60 epochs on a 6357-datapoint dataset (the paper's size, 1.57% positive) with
//!   the convolutions frozen, from files in the Dex-Net layout.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use orchestrate::dataset::dexnet::{Datapoint, SplitBy, TASK_LABELS, read_dataset, write_dataset};
use orchestrate::model::numerics::Numerics;
use orchestrate::model::train::{TrainConfig, finetune};
use orchestrate::model::{Architecture, Gqcnn};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::nn::OptimizerConfig;
use tch::{Kind, Reduction, Tensor, nn};

const ROUNDS: usize = 3;

#[path = "support/modes.rs"]
mod modes;

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    // As the worker does, so that the figures are the stages'.
    orchestrate::model::keep_freed_memory();
    let (Some(numerics), args) = modes::per_mode() else {
        return;
    };
    let only: Vec<&str> = args[1..]
        .iter()
        .map(String::as_str)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let wanted = |name: &str| only.is_empty() || only.contains(&name);
    println!("libtorch threads: {}", tch::get_num_threads());
    if wanted("train") {
        side_by_side("train", 64, 10, &numerics);
    }
    if wanted("batches") {
        batch_sizes(&[16, 32, 64], &numerics);
    }
    if wanted("infer") {
        side_by_side("infer", 256, 5, &numerics);
    }
    if wanted("finetune") {
        finetune_paper_sized(&numerics);
    }
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn side_by_side(mode: &str, batch: usize, steps: usize, numerics: &Numerics) {
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for _ in 0..ROUNDS {
        ours.push(tch_rate(mode, batch, steps, numerics));
        theirs.push(pytorch_rate(mode, batch, steps));
    }
    let (a, b) = (median(ours.clone()), median(theirs.clone()));
    println!(
        "{mode} batch {batch}: tch {a:.1} samples/s (rounds {ours:.1?}), PyTorch eager {b:.1} \
         samples/s (rounds {theirs:.1?}); ratio tch / PyTorch {:.2}",
        a / b
    );
}

fn batch_sizes(batches: &[usize], numerics: &Numerics) {
    let mut rounds = vec![Vec::new(); batches.len()];
    for _ in 0..ROUNDS {
        for (b, r) in batches.iter().zip(&mut rounds) {
            // About the same samples per round whatever the batch.
            r.push(tch_rate("train", *b, 640 / b, numerics));
        }
    }
    let rates: Vec<String> = batches
        .iter()
        .zip(rounds)
        .map(|(b, r)| {
            format!(
                "batch {b} {:.1} samples/s (rounds {r:.1?})",
                median(r.clone())
            )
        })
        .collect();
    println!("train, tch only: {}", rates.join("; "));
}

/// Median samples per second over `steps` steps after 3 warm-up steps.
fn tch_rate(mode: &str, batch: usize, steps: usize, numerics: &Numerics) -> f64 {
    let mut net = Gqcnn::new(Architecture::default(), 0).unwrap();
    net.set_numerics(numerics);
    let n = batch as i64;
    let images = Tensor::rand([n, 1, 32, 32], (Kind::Float, tch::Device::Cpu));
    let depths = Tensor::rand([n, 1], (Kind::Float, tch::Device::Cpu));
    let labels = Tensor::randint(2, [n], (Kind::Int64, tch::Device::Cpu));
    let mut opt = nn::Sgd {
        momentum: 0.9,
        dampening: 0.0,
        wd: 0.0005,
        nesterov: false,
    }
    .build(net.var_store(), 0.01)
    .unwrap();
    let mut step = || {
        if mode == "train" {
            let loss = net.logits(&images, &depths).cross_entropy_loss::<Tensor>(
                &labels,
                None,
                Reduction::Mean,
                -100,
                0.0,
            );
            opt.backward_step(&loss);
        } else {
            tch::no_grad(|| {
                let _ = net
                    .logits(&images, &depths)
                    .softmax(1, Kind::Float)
                    .select(1, 1);
            });
        }
    };
    for _ in 0..3 {
        step();
    }
    let times: Vec<f64> = (0..steps)
        .map(|_| {
            let start = Instant::now();
            step();
            start.elapsed().as_secs_f64()
        })
        .collect();
    batch as f64 / median(times)
}

fn pytorch_rate(mode: &str, batch: usize, steps: usize) -> f64 {
    let root = env!("CARGO_MANIFEST_DIR");
    // The setup installs only libtorch's libraries; Python's torch needs the whole wheel.
    let setup = Command::new(Path::new(root).join("scripts/setup"))
        .arg("--python-torch")
        .status()
        .expect("scripts/setup runs");
    assert!(setup.success(), "scripts/setup --python-torch failed");
    let out = Command::new(Path::new(root).join(".venv/bin/python"))
        .arg(Path::new(root).join("benches/gqcnn_pytorch.py"))
        .args([mode, &batch.to_string(), &steps.to_string()])
        .output()
        .expect("the project's venv (scripts/setup) runs the PyTorch side");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    line["samples_per_s"].as_f64().unwrap()
}

fn finetune_paper_sized(numerics: &Numerics) {
    const N: usize = 6357;
    let dir =
        std::env::temp_dir().join(format!("orchestrate-bench-finetune-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let points: Vec<Datapoint> = (0..N)
        .map(|i| Datapoint {
            image: (0..1024)
                .map(|_| 0.7 + rng.random_range(-0.01..0.01))
                .collect(),
            hand_pose: [16.0, 16.0, 0.68, 0.0, 0.0, 0.0, 20.0],
            label: (i % 64 == 0) as u8 as f32,
            frame: (i / 318) as u64,
            object: 0,
            pose: 0,
        })
        .collect();
    write_dataset(
        &dir.join("data"),
        &points,
        TASK_LABELS,
        SplitBy::Image,
        1,
        0.1,
    )
    .unwrap();
    let data = read_dataset(&dir.join("data"), None).unwrap();
    let mut net = Gqcnn::new(Architecture::default(), 1).unwrap();
    net.set_numerics(numerics);
    let start = Instant::now();
    let (curves, timings) = finetune(
        &mut net,
        "conv2_2",
        false,
        &data,
        &TrainConfig::new(60),
        1,
        &mut |_| {},
    )
    .unwrap();
    let seconds = start.elapsed().as_secs_f64();
    let rates = timings.samples_per_s;
    println!(
        "finetune GQCNN-2.0, {N} datapoints ({} train, {} val), 60 epochs, convolutions frozen: \
         {seconds:.1} s in all (frozen layers computed once in {:.1} s, x4 symmetries); \
         median {:.0} training samples/s per epoch",
        curves.train_size,
        curves.val_size,
        timings.frozen_seconds,
        median(rates)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
