//! Training and fine-tuning GQCNNs on datasets in the Dex-Net layout, end to end through the
//! files a build stage writes. Narrow variants keep this fast on two cores; the layer code is
//! the same as GQCNN-2.0's.

use std::path::Path;

use orchestrate::dataset::dexnet::{
    Datapoint, GraspDataset, SplitBy, TASK_LABELS, read_dataset, write_dataset,
};
use orchestrate::model::arch::LAYERS;
use orchestrate::model::optim::{Optimizer, OptimizerState};
use orchestrate::model::train::{
    Batches, Checkpoint, CurveSpec, TrainConfig, finetune, normalisation, train,
};
use orchestrate::model::{Architecture, Gqcnn};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

fn small() -> Architecture {
    Architecture {
        filters: 16,
        fc: 64,
        ..Architecture::default()
    }
}

/// Crops of a table at `table` m with a 6 x 6 px block 3 cm closer to the camera: at the
/// centre for positives, off-centre for negatives. The label is a function of the image that
/// the flips of symmetrisation leave unchanged.
fn block_dataset(dir: &Path, n: usize, table: f32, seed: u64) -> GraspDataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points: Vec<Datapoint> = (0..n)
        .map(|i| {
            let positive = i % 2 == 0;
            let (r0, c0) = if positive {
                (13, 13)
            } else {
                loop {
                    let (r, c) = (rng.random_range(0..26), rng.random_range(0..26));
                    if (r as i32 - 13).abs() > 5 || (c as i32 - 13).abs() > 5 {
                        break (r, c);
                    }
                }
            };
            let mut image: Vec<f32> = (0..1024)
                .map(|_| table + rng.random_range(-0.002..0.002))
                .collect();
            for r in r0..r0 + 6 {
                for c in c0..c0 + 6 {
                    image[r * 32 + c] -= 0.03;
                }
            }
            Datapoint {
                image,
                hand_pose: [16.0, 16.0, table - 0.02, 0.0, 0.0, 0.0, 20.0],
                label: positive as u8 as f32,
                frame: (i / 10) as u64,
                object: 0,
                pose: 0,
            }
        })
        .collect();
    write_dataset(dir, &points, TASK_LABELS, SplitBy::Image, seed, 0.2).unwrap();
    read_dataset(dir, None).unwrap()
}

fn bits(net: &Gqcnn, name: &str) -> Vec<u32> {
    Vec::<f32>::try_from(net.param(name).flatten(0, -1))
        .unwrap()
        .iter()
        .map(|x| x.to_bits())
        .collect()
}

#[test]
fn a_label_that_is_a_function_of_the_image_is_learned() {
    let dir = common::scratch("learn");
    let data = block_dataset(&dir, 800, 0.7, 1);
    let mut net = Gqcnn::new(small(), 1).unwrap();
    let mut config = TrainConfig::new(6);
    config.decay.every_epochs = 1.0;
    let mut calls = 0;
    let curves = train(&mut net, &data, &config, 0, 1, None, &mut |_| calls += 1)
        .unwrap()
        .0
        .curves;
    let last = curves.epochs.last().unwrap().val;
    assert!(
        last.accuracy >= 0.95 && last.balanced_accuracy >= 0.95,
        "{:#?}",
        curves.epochs
    );
    assert!(last.roc_auc.unwrap() > 0.98);
    assert_eq!(calls, 6 * data.train.len().div_ceil(64));
    assert!(curves.epochs.last().unwrap().learning_rate < 0.01);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fine_tuning_keeps_frozen_layers_bit_identical_and_recomputes_the_normalisation() {
    let dir = common::scratch("finetune");
    let base_data = block_dataset(&dir.join("base"), 400, 0.7, 2);
    let mut base = Gqcnn::new(small(), 2).unwrap();
    train(
        &mut base,
        &base_data,
        &TrainConfig::new(1),
        0,
        2,
        None,
        &mut |_| {},
    )
    .unwrap();
    base.save(&dir.join("net"), serde_json::Value::Null)
        .unwrap();

    // The task data lie 10 cm further away: a new normalisation.
    let task = block_dataset(&dir.join("task"), 300, 0.8, 3);
    let tune = || {
        let (mut net, _) = Gqcnn::load(&dir.join("net")).unwrap();
        let curves = finetune(
            &mut net,
            "conv2_2",
            false,
            &task,
            &TrainConfig::new(2),
            5,
            &mut |_| {},
        )
        .unwrap()
        .0;
        (net, curves)
    };
    let (tuned, curves) = tune();
    for layer in &LAYERS[..4] {
        for field in ["weight", "bias"] {
            let name = format!("{layer}.{field}");
            assert_eq!(bits(&tuned, &name), bits(&base, &name), "{name} moved");
        }
    }
    for name in ["fc3.weight", "pc1.weight", "fc4.weight_image", "fc5.weight"] {
        assert_ne!(
            bits(&tuned, name),
            bits(&base, name),
            "{name} did not train"
        );
    }
    assert_eq!(tuned.norm, normalisation(&task, &task.train));
    assert!((tuned.norm.im_mean - base.norm.im_mean - 0.1).abs() < 0.01);
    assert_eq!(
        curves.frozen_layers,
        ["conv1_1", "conv1_2", "conv2_1", "conv2_2"]
    );
    assert_eq!(curves.epochs.len(), 2);

    // The same seed gives the same model, bit for bit.
    let (again, _) = tune();
    for (name, _) in tuned.named_parameters() {
        assert_eq!(bits(&tuned, name), bits(&again, name), "{name} differs");
    }

    // Training the base layers too moves them.
    let (mut net, _) = Gqcnn::load(&dir.join("net")).unwrap();
    finetune(
        &mut net,
        "fc3",
        true,
        &task,
        &TrainConfig::new(1),
        5,
        &mut |_| {},
    )
    .unwrap();
    assert_ne!(bits(&net, "conv1_1.weight"), bits(&base, "conv1_1.weight"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn mismatched_data_and_settings_are_refused_with_the_reason() {
    let dir = common::scratch("mismatch");
    let data = block_dataset(&dir, 100, 0.7, 4);
    let mut net = Gqcnn::new(
        Architecture {
            image_size: 24,
            ..small()
        },
        1,
    )
    .unwrap();
    let err = train(
        &mut net,
        &data,
        &TrainConfig::new(1),
        0,
        1,
        None,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains(
            "the crops are 32 x 32 px, the model (GQCNN-2.0-24px-f16-fc64-p16) takes 24 x 24"
        ),
        "{err}"
    );

    let mut net = Gqcnn::new(small(), 1).unwrap();
    let mut noisy = TrainConfig::new(1);
    noisy.augment.gamma_shape = Some(1000.0);
    let err = finetune(&mut net, "conv2_2", false, &data, &noisy, 1, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("frozen layers (conv1_1, conv1_2, conv2_1, conv2_2) are computed once"),
        "{err}"
    );
    let err = finetune(&mut net, "conv3_1", false, &data, &noisy, 1, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("`conv3_1` is not a GQCNN layer"), "{err}");

    let mut bad = TrainConfig::new(1);
    bad.momentum = 1.5;
    let err = train(&mut net, &data, &bad, 0, 1, None, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("momentum: must be in [0, 1), got 1.5"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Trains `epochs` epochs, in pieces of `pieces` epochs, each resumed from the last one's
/// checkpoint and weights on disk; returns the weights' bits and the curves.
fn train_in_pieces(
    data: &GraspDataset,
    config: &TrainConfig,
    epochs: usize,
    pieces: usize,
    dir: &Path,
) -> (Vec<u32>, orchestrate::model::Curves) {
    let mut net = Gqcnn::new(small(), 7).unwrap();
    let mut start = None;
    let mut done = 0;
    while done < epochs {
        let mut piece = config.clone();
        piece.epochs = pieces.min(epochs - done);
        let (Checkpoint { curves, optimizer }, _) =
            train(&mut net, data, &piece, 0, 7, start.take(), &mut |_| {}).unwrap();
        done += piece.epochs;
        // Through the files, as the worker of the next chunk reads them.
        net.save(&dir.join("net"), serde_json::Value::Null).unwrap();
        optimizer.save(&dir.join("optimizer.safetensors")).unwrap();
        net = Gqcnn::load(&dir.join("net")).unwrap().0;
        let optimizer = OptimizerState::load(
            &dir.join("optimizer.safetensors"),
            config.optimizer,
            config.momentum,
            config.weight_decay,
            tch::Device::Cpu,
        )
        .unwrap();
        start = Some(Checkpoint { curves, optimizer });
    }
    let curves = start.unwrap().curves;
    let bits = LAYERS
        .iter()
        .flat_map(|l| [format!("{l}.weight"), format!("{l}.bias")])
        .filter(|n| net.named_parameters().any(|(p, _)| p == n))
        .flat_map(|n| bits(&net, &n))
        .collect();
    (bits, curves)
}

#[test]
fn a_training_resumed_at_every_epoch_equals_an_unbroken_one_for_each_optimiser() {
    let dir = common::scratch("resume");
    let data = block_dataset(&dir.join("data"), 300, 0.7, 6);
    for (optimizer, batches) in [
        (Optimizer::Sgd, Batches::Shuffled),
        (Optimizer::Adam, Batches::Balanced),
    ] {
        let mut config = TrainConfig::new(3);
        config.optimizer = optimizer;
        config.batches = batches;
        config.base_lr = if optimizer == Optimizer::Adam {
            1e-3
        } else {
            0.01
        };
        let (whole, whole_curves) = train_in_pieces(&data, &config, 3, 3, &dir.join("whole"));
        let (pieces, piece_curves) = train_in_pieces(&data, &config, 3, 1, &dir.join("pieces"));
        assert!(whole == pieces, "{optimizer:?}: the resumed weights differ");
        let losses = |c: &orchestrate::model::Curves| -> Vec<f64> {
            c.epochs.iter().map(|e| e.train_loss).collect()
        };
        assert_eq!(losses(&whole_curves), losses(&piece_curves));
        assert_eq!(
            whole_curves
                .epochs
                .iter()
                .map(|e| e.samples_seen)
                .collect::<Vec<_>>(),
            [1, 2, 3].map(|e| e * data.train.len())
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_budget_stops_mid_epoch_and_the_curve_has_a_point_per_interval() {
    let dir = common::scratch("budget");
    let data = block_dataset(&dir, 300, 0.7, 8);
    let mut config = TrainConfig::new(5);
    config.max_samples = Some(300);
    config.curve = Some(CurveSpec {
        every_samples: 100,
        val_datapoints: Some(20),
    });
    let mut net = Gqcnn::new(small(), 1).unwrap();
    let curves = train(&mut net, &data, &config, 0, 1, None, &mut |_| {})
        .unwrap()
        .0
        .curves;
    // 240 training datapoints: one whole epoch and 60 samples of the next.
    assert_eq!(data.train.len(), 240);
    assert_eq!(
        curves
            .epochs
            .iter()
            .map(|e| e.samples_seen)
            .collect::<Vec<_>>(),
        [240, 300]
    );
    // The start, then every 100 samples (batches of 64 cross 100 at 128, 200 at 240, 300).
    let at: Vec<usize> = curves.points.iter().map(|p| p.samples_seen).collect();
    assert_eq!(at, [0, 128, 240, 300]);
    assert!(curves.points.iter().all(|p| p.val.count == 20));
    assert_eq!(curves.points[0].train_loss, None);
    assert_eq!(curves.epochs[0].val.count, data.val.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_base_loads_its_manifest_agrees_and_it_scores_crops() {
    let dir = Path::new("models/gqcnn-2.0-base");
    let (net, meta) = Gqcnn::load(dir).unwrap();
    assert_eq!(net.arch, Architecture::default(), "the published widths");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    for key in ["train_key", "corpus_key"] {
        let hex = manifest[key].as_str().unwrap();
        assert!(
            hex.len() == 64 && hex.chars().all(|c| c.is_ascii_hexdigit()),
            "{key}"
        );
    }
    assert_eq!(manifest["experiment"], "experiments/pretrain.yaml");
    let val = &manifest["validation_on_held_out_objects"];
    // The manifest's figures are the model's own, recorded when it was trained.
    assert_eq!(val, &meta.provenance["validation"]);
    assert_eq!(manifest["threshold"], val["best_threshold"]);
    let training = &manifest["training"];
    assert_eq!(
        training["samples_seen"].as_u64().unwrap(),
        meta.provenance["samples_seen"].as_u64().unwrap()
    );
    assert!(
        training["samples_seen"].as_u64().unwrap() >= manifest["corpus"]["train"].as_u64().unwrap()
    );
    let auc = val["roc_auc"].as_f64().unwrap();
    let balanced = val["best_balanced_accuracy"].as_f64().unwrap();
    let targets = &manifest["targets"];
    assert_eq!(
        targets["met"].as_bool().unwrap(),
        auc >= targets["roc_auc"].as_f64().unwrap()
            && balanced
                >= targets["balanced_accuracy_at_best_threshold"]
                    .as_f64()
                    .unwrap()
    );
    // It ranks grasps on objects it never saw (the base before it: 0.63).
    assert!(auc > 0.65, "held-out ROC AUC {auc}");

    // A forward pass: a table 0.7 m away with a block at the centre, at several depths.
    let mut images = Vec::new();
    let mut depths = Vec::new();
    for k in 0..8 {
        let mut image = vec![0.7f32; 32 * 32];
        for r in 12..20 {
            for c in 10..22 {
                image[r * 32 + c] = 0.67;
            }
        }
        images.extend(image);
        depths.push(0.66 + 0.005 * k as f32);
    }
    let q = net.predict(&images, &depths, 4);
    assert_eq!(q.len(), 8);
    assert!(
        q.iter().all(|q| q.is_finite() && (0.0..=1.0).contains(q)),
        "{q:?}"
    );
}
