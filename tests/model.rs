//! Training and fine-tuning GQCNNs on datasets in the Dex-Net layout, end to end through the
//! files a build stage writes. Narrow variants keep this fast on two cores; the layer code is
//! the same as GQCNN-2.0's.

use std::path::Path;

use orchestrate::dataset::dexnet::{
    Datapoint, GraspDataset, SplitBy, TASK_LABELS, read_dataset, write_dataset,
};
use orchestrate::model::arch::LAYERS;
use orchestrate::model::train::{TrainConfig, finetune, normalisation, train};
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
    let curves = train(&mut net, &data, &config, 0, 1, &mut |_| calls += 1).unwrap();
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
        .unwrap();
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
    let err = train(&mut net, &data, &TrainConfig::new(1), 0, 1, &mut |_| {})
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
    let err = train(&mut net, &data, &bad, 0, 1, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("momentum: must be in [0, 1), got 1.5"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
