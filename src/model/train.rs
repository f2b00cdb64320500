//! Training and fine-tuning as gqcnn does them: softmax cross-entropy, SGD with momentum and
//! L2 weight decay, a staircase exponential learning-rate decay, gqcnn's augmentation, and
//! validation metrics after every epoch; with Adam, balanced batches, a budget of samples and
//! learning-curve points as the alternatives the learning curves compare. A training resumes
//! from a [`Checkpoint`] at an epoch boundary and gives what an unbroken one gives.
//!
//! Fine-tuning with frozen base layers computes those layers' outputs once (one copy per
//! symmetry of the crops) and trains the rest on them: on this CPU the convolutions cost far
//! more than the fully connected layers, so recomputing them each epoch would dominate.

use std::time::Instant;

use anyhow::{Result, bail, ensure};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Reduction, Tensor};

use super::arch::{LAYERS, layer_index};
use super::metrics::{Metrics, classification};
use super::net::{Activations, Gqcnn, Normalisation};
use super::optim::OptimizerState;
use crate::dataset::dexnet::GraspDataset;
use crate::render::noise::{self};

pub use super::curves::{Checkpoint, CurvePoint, Curves, EpochRecord, Progress, Timings};
pub use super::recipe::{Augmentation, Batches, CurveSpec, Decay, TrainConfig};

/// The four symmetries of a square crop: identity, left-right, up-down, half-turn.
pub fn symmetry(image: &[f32], side: usize, which: u8) -> Vec<f32> {
    let mut out = vec![0.0; image.len()];
    for r in 0..side {
        for c in 0..side {
            let rr = if which & 2 != 0 { side - 1 - r } else { r };
            let cc = if which & 1 != 0 { side - 1 - c } else { c };
            out[r * side + c] = image[rr * side + cc];
        }
    }
    out
}

/// Mean and standard deviation of the training crops' pixels and depths.
pub fn normalisation(data: &GraspDataset, indices: &[usize]) -> Normalisation {
    let stats = |values: &mut dyn Iterator<Item = f32>| {
        let (mut n, mut sum, mut sq) = (0.0f64, 0.0f64, 0.0f64);
        for v in values {
            n += 1.0;
            sum += v as f64;
            sq += (v as f64).powi(2);
        }
        let mean = sum / n.max(1.0);
        let std = (sq / n.max(1.0) - mean * mean).max(0.0).sqrt();
        // A constant input carries no information; dividing by 1 keeps it finite.
        (mean as f32, if std > 1e-12 { std as f32 } else { 1.0 })
    };
    let (im_mean, im_std) = stats(&mut indices.iter().flat_map(|&i| data.image(i).iter().copied()));
    let (pose_mean, pose_std) = stats(&mut indices.iter().map(|&i| data.depths[i]));
    Normalisation {
        im_mean,
        im_std,
        pose_mean,
        pose_std,
    }
}

/// Where a batch's activations come from.
enum Feed {
    /// The inputs, augmented per batch.
    Raw,
    /// Outputs of the frozen prefix: `variants` blocks of the split's rows, one per symmetry.
    Frozen { acts: Activations, variants: usize },
}

impl Feed {
    /// The frozen prefix's outputs for the datapoints at `indices`, under `variants` symmetries.
    fn frozen(
        net: &Gqcnn,
        data: &GraspDataset,
        indices: &[usize],
        variants: u8,
        frozen: usize,
    ) -> Result<Feed> {
        let per_datapoint: usize = net.arch.output_shapes()[..frozen.min(5)]
            .last()
            .map(|(_, s)| s.iter().product())
            .unwrap_or(1);
        let bytes = indices.len() * variants as usize * per_datapoint * 4;
        ensure!(
            bytes < 8 << 30,
            "the frozen layers' outputs would take {:.1} GiB; freeze up to a later layer",
            bytes as f64 / (1u64 << 30) as f64
        );
        let blocks: Vec<Activations> = (0..variants)
            .map(|v| prefix_outputs(net, data, indices, v, frozen))
            .collect();
        Ok(Feed::Frozen {
            acts: Activations::cat(&blocks)?,
            variants: variants as usize,
        })
    }

    /// The activations of the training rows `rows`: each row's symmetry drawn (and with raw
    /// crops its noise) from `rng`, in the rows' order.
    fn batch(
        &self,
        net: &Gqcnn,
        data: &GraspDataset,
        rows: &[usize],
        variants: u8,
        noise: Option<&noise::NoiseSpec>,
        rng: &mut ChaCha8Rng,
    ) -> Activations {
        match self {
            Feed::Raw => {
                let side = net.arch.image_size;
                let mut images = Vec::with_capacity(rows.len() * side * side);
                for &row in rows {
                    let which = if variants > 1 {
                        rng.random_range(0..4)
                    } else {
                        0
                    };
                    let mut crop = symmetry(data.image(data.train[row]), side, which);
                    if let Some(spec) = noise {
                        noise::apply(&mut crop, side, side, spec, rng);
                    }
                    images.extend(crop);
                }
                raw_inputs(net, data, &images, rows.iter().map(|&r| data.train[r]))
            }
            Feed::Frozen { acts, variants } => {
                let n = data.train.len();
                let index: Vec<i64> = rows
                    .iter()
                    .map(|&row| (rng.random_range(0..*variants) * n + row) as i64)
                    .collect();
                acts.select(&Tensor::from_slice(&index).to_device(net.device()))
            }
        }
    }
}

/// Trains `net` on `data`; layers before `frozen` (an index into [`LAYERS`]) keep their weights.
/// The input normalisation is recomputed on the training split. With `start`, the training
/// continues after the checkpoint's last epoch (`net` holding the weights it ended with) for
/// `config.epochs` more; every epoch's order and draws come from `seed` and the epoch's
/// number, so resumed and unbroken trainings take the same steps. Returns where the training
/// ends and how fast this run of it went.
pub fn train(
    net: &mut Gqcnn,
    data: &GraspDataset,
    config: &TrainConfig,
    frozen: usize,
    seed: u64,
    start: Option<Checkpoint>,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<(Checkpoint, Timings)> {
    config.validate()?;
    if data.image_size != net.arch.image_size {
        bail!(
            "{}: the crops are {crop} x {crop} px, the model ({}) takes {side} x {side}",
            data.dir.display(),
            net.arch.name(),
            crop = data.image_size,
            side = net.arch.image_size,
        );
    }
    ensure!(
        !data.train.is_empty() && !data.val.is_empty(),
        "{}: the split has {} training and {} validation datapoints; both need at least one",
        data.dir.display(),
        data.train.len(),
        data.val.len()
    );
    let (positive_rows, negative_rows): (Vec<usize>, Vec<usize>) =
        (0..data.train.len()).partition(|&r| data.labels[data.train[r]]);
    ensure!(
        !positive_rows.is_empty(),
        "{}: the training split has no positive among its {} datapoints, so a network trained on \
         it learns only to say no; label some grasps valid first (the label stage's message says \
         how far the nearest pick and place grasps were)",
        data.dir.display(),
        data.train.len()
    );
    let noise = config.augment.noise();
    if frozen > 0 && noise.is_some() {
        bail!(
            "augment: Gamma and correlated noise change every epoch's crops, but the frozen layers \
             ({}) are computed once; switch the noise off or train the base layers",
            LAYERS[..frozen].join(", ")
        );
    }
    for (i, layer) in LAYERS.iter().enumerate() {
        net.set_trainable(layer, i >= frozen);
    }
    net.norm = normalisation(data, &data.train);

    let started = Instant::now();
    let Checkpoint {
        mut curves,
        optimizer: mut opt,
    } = match start {
        Some(c) => {
            ensure!(
                c.curves.train_size == data.train.len()
                    && c.optimizer.optimizer == config.optimizer,
                "the checkpoint was trained on {} datapoints with {:?}, this training has {} \
                 with {:?}: a training resumes only on its own dataset and recipe",
                c.curves.train_size,
                c.optimizer.optimizer,
                data.train.len(),
                config.optimizer
            );
            c
        }
        None => Checkpoint {
            curves: Curves {
                train_size: data.train.len(),
                val_size: data.val.len(),
                frozen_layers: LAYERS[..frozen].iter().map(|s| s.to_string()).collect(),
                ..Curves::default()
            },
            optimizer: OptimizerState::new(config.optimizer, config.momentum, config.weight_decay),
        },
    };
    let variants: u8 = if config.augment.symmetrize { 4 } else { 1 };
    let (train_feed, val_feed) = if frozen == 0 {
        (Feed::Raw, Feed::Raw)
    } else {
        (
            Feed::frozen(net, data, &data.train, variants, frozen)?,
            Feed::frozen(net, data, &data.val, 1, frozen)?,
        )
    };
    let mut timings = Timings {
        frozen_seconds: started.elapsed().as_secs_f64(),
        samples_per_s: Vec::new(),
    };

    let all_val: Vec<usize> = (0..data.val.len()).collect();
    let curve_val: Vec<usize> = config.curve.as_ref().map_or_else(Vec::new, |c| {
        evenly(data.val.len(), c.val_datapoints.unwrap_or(data.val.len()))
    });
    let mut samples_seen = curves.samples_seen();
    let budget = config.max_samples.unwrap_or(usize::MAX);
    let mut point_loss = (0.0, 0usize);
    if config.curve.is_some() && curves.points.is_empty() {
        curves.points.push(CurvePoint {
            samples_seen,
            train_loss: None,
            val: evaluate(net, data, &curve_val, &val_feed, frozen),
        });
    }
    let device = net.device();
    let class_weights =
        Tensor::from_slice(&[1.0f32, config.positive_weight as f32]).to_device(device);
    let steps = data.train.len().div_ceil(config.batch_size);
    let first_epoch = curves.epochs.len();
    for epoch in first_epoch..first_epoch + config.epochs {
        if samples_seen >= budget {
            break;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(epoch as u64);
        let order = epoch_order(config.batches, &positive_rows, &negative_rows, &mut rng);
        let epoch_start = Instant::now();
        // Time spent on learning-curve points, which the training rate leaves out.
        let mut curve_seconds = 0.0;
        let training_seconds =
            |curve_seconds: f64| (epoch_start.elapsed().as_secs_f64() - curve_seconds).max(1e-9);
        let (mut loss_sum, mut epoch_samples) = (0.0, 0usize);
        let mut learning_rate = config.base_lr;
        for (step, rows) in order.chunks(config.batch_size).enumerate() {
            let rows = &rows[..rows.len().min(budget - samples_seen)];
            if rows.is_empty() {
                break;
            }
            learning_rate = config.learning_rate(samples_seen, data.train.len());
            let acts = train_feed.batch(net, data, rows, variants, noise.as_ref(), &mut rng);
            let targets =
                labels_tensor(rows.iter().map(|&r| data.labels[data.train[r]])).to_device(device);
            let logits = logits_from(net, frozen, acts);
            let loss = logits.cross_entropy_loss(
                &targets,
                Some(&class_weights),
                Reduction::Mean,
                -100,
                0.0,
            );
            loss.backward();
            opt.step(net.named_parameters(), learning_rate);
            let loss = loss.double_value(&[]);
            if !loss.is_finite() {
                bail!(
                    "the training loss became {loss} at epoch {}, step {step}; lower base_lr",
                    epoch + 1
                );
            }
            loss_sum += loss * rows.len() as f64;
            epoch_samples += rows.len();
            point_loss = (
                point_loss.0 + loss * rows.len() as f64,
                point_loss.1 + rows.len(),
            );
            let before = samples_seen;
            samples_seen += rows.len();
            if let Some(c) = &config.curve
                && samples_seen / c.every_samples > before / c.every_samples
            {
                let at = Instant::now();
                curves.points.push(CurvePoint {
                    samples_seen,
                    train_loss: Some(point_loss.0 / point_loss.1 as f64),
                    val: evaluate(net, data, &curve_val, &val_feed, frozen),
                });
                curve_seconds += at.elapsed().as_secs_f64();
                point_loss = (0.0, 0);
            }
            on_progress(&Progress {
                epoch: epoch + 1,
                epochs: first_epoch + config.epochs,
                step: step + 1,
                steps,
                loss,
                samples_per_s: epoch_samples as f64 / training_seconds(curve_seconds),
            });
        }
        timings
            .samples_per_s
            .push(epoch_samples as f64 / training_seconds(curve_seconds));
        curves.epochs.push(EpochRecord {
            epoch: epoch + 1,
            learning_rate,
            train_loss: loss_sum / epoch_samples as f64,
            samples_seen,
            val: evaluate(net, data, &all_val, &val_feed, frozen),
        });
    }
    Ok((
        Checkpoint {
            curves,
            optimizer: opt,
        },
        timings,
    ))
}

/// The training rows of one epoch, in the order they are fed.
fn epoch_order(
    batches: Batches,
    positive_rows: &[usize],
    negative_rows: &[usize],
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    match batches {
        Batches::Shuffled => {
            let mut order: Vec<usize> =
                positive_rows.iter().chain(negative_rows).copied().collect();
            order.sort_unstable();
            order.shuffle(rng);
            order
        }
        Batches::Balanced => {
            let mut positives = positive_rows.to_vec();
            let mut negatives = negative_rows.to_vec();
            positives.shuffle(rng);
            negatives.shuffle(rng);
            let total = positives.len() + negatives.len();
            let classes = [&negatives, &positives];
            (0..total)
                .map(|i| {
                    // A split of one class only falls back to that class.
                    let class = classes[i % 2];
                    let class = if class.is_empty() {
                        classes[1 - i % 2]
                    } else {
                        class
                    };
                    class[(i / 2) % class.len()]
                })
                .collect()
        }
    }
}

/// `count` of the positions `0..len`, spread evenly (all of them when `count >= len`).
fn evenly(len: usize, count: usize) -> Vec<usize> {
    if count >= len {
        return (0..len).collect();
    }
    (0..count).map(|i| i * len / count).collect()
}

/// Keeps the layers up to and including `base_layer`, re-initialises the rest (with `seed`)
/// and trains; with `optimize_base_layers` false the kept layers stay frozen.
pub fn finetune(
    net: &mut Gqcnn,
    base_layer: &str,
    optimize_base_layers: bool,
    data: &GraspDataset,
    config: &TrainConfig,
    seed: u64,
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<(Curves, Timings)> {
    let kept = layer_index(base_layer)? + 1;
    net.reinitialise(&LAYERS[kept..], seed);
    let frozen = if optimize_base_layers { 0 } else { kept };
    let (end, timings) = train(net, data, config, frozen, seed, None, on_progress)?;
    Ok((end.curves, timings))
}

/// Quality and the mean unweighted loss of `net` on the validation datapoints at `rows`
/// (positions in the validation split).
fn evaluate(
    net: &Gqcnn,
    data: &GraspDataset,
    rows: &[usize],
    feed: &Feed,
    frozen: usize,
) -> Metrics {
    const BATCH: usize = 256;
    let mut scores = Vec::with_capacity(rows.len());
    let mut loss_sum = 0.0;
    tch::no_grad(|| {
        for chunk in rows.chunks(BATCH) {
            let acts = match feed {
                Feed::Raw => {
                    let images: Vec<f32> = chunk
                        .iter()
                        .flat_map(|&r| data.image(data.val[r]).iter().copied())
                        .collect();
                    raw_inputs(net, data, &images, chunk.iter().map(|&r| data.val[r]))
                }
                Feed::Frozen { acts, .. } => {
                    let index: Vec<i64> = chunk.iter().map(|&r| r as i64).collect();
                    acts.select(&Tensor::from_slice(&index).to_device(net.device()))
                }
            };
            let logits = logits_from(net, frozen, acts);
            let targets = labels_tensor(chunk.iter().map(|&r| data.labels[data.val[r]]))
                .to_device(net.device());
            loss_sum += logits
                .cross_entropy_loss::<Tensor>(&targets, None, Reduction::Sum, -100, 0.0)
                .double_value(&[]);
            let q = logits.softmax(1, Kind::Float).select(1, 1);
            scores
                .extend(Vec::<f32>::try_from(q.to_device(tch::Device::Cpu)).expect("float tensor"));
        }
    });
    let labels: Vec<bool> = rows.iter().map(|&r| data.labels[data.val[r]]).collect();
    classification(&scores, &labels, loss_sum / rows.len().max(1) as f64)
}

/// The frozen prefix's outputs for `indices`, with symmetry `which` applied to the crops.
fn prefix_outputs(
    net: &Gqcnn,
    data: &GraspDataset,
    indices: &[usize],
    which: u8,
    frozen: usize,
) -> Activations {
    const BATCH: usize = 256;
    let side = net.arch.image_size;
    tch::no_grad(|| {
        let parts: Vec<Activations> = indices
            .chunks(BATCH)
            .map(|chunk| {
                let images: Vec<f32> = chunk
                    .iter()
                    .flat_map(|&i| symmetry(data.image(i), side, which))
                    .collect();
                let acts = raw_inputs(net, data, &images, chunk.iter().copied());
                net.forward_range(0, frozen, acts).detach()
            })
            .collect();
        Activations::cat(&parts).expect("blocks taken at one layer")
    })
}

fn raw_inputs(
    net: &Gqcnn,
    data: &GraspDataset,
    images: &[f32],
    indices: impl Iterator<Item = usize>,
) -> Activations {
    let side = net.arch.image_size as i64;
    let depths: Vec<f32> = indices.map(|i| data.depths[i]).collect();
    let n = depths.len() as i64;
    net.input(
        &Tensor::from_slice(images).reshape([n, 1, side, side]),
        &Tensor::from_slice(&depths).reshape([n, 1]),
    )
}

fn logits_from(net: &Gqcnn, frozen: usize, acts: Activations) -> Tensor {
    match net.forward_range(frozen, LAYERS.len(), acts) {
        Activations::Merged(t) => t,
        Activations::Streams { .. } => unreachable!("fc4 merges the streams"),
    }
}

fn labels_tensor(labels: impl Iterator<Item = bool>) -> Tensor {
    let v: Vec<i64> = labels.map(i64::from).collect();
    Tensor::from_slice(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetries_flip_rows_and_columns() {
        let im: Vec<f32> = (0..9).map(|i| i as f32).collect();
        assert_eq!(symmetry(&im, 3, 0), im);
        assert_eq!(
            symmetry(&im, 3, 1),
            vec![2., 1., 0., 5., 4., 3., 8., 7., 6.]
        );
        assert_eq!(
            symmetry(&im, 3, 2),
            vec![6., 7., 8., 3., 4., 5., 0., 1., 2.]
        );
        assert_eq!(
            symmetry(&im, 3, 3),
            (0..9).rev().map(|i| i as f32).collect::<Vec<_>>()
        );
    }

    #[test]
    fn balanced_epochs_alternate_the_classes_and_shuffled_ones_are_permutations() {
        let positives = [1, 5];
        let negatives = [0, 2, 3, 4, 6, 7];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let order = epoch_order(Batches::Balanced, &positives, &negatives, &mut rng);
        assert_eq!(order.len(), 8);
        for (i, row) in order.iter().enumerate() {
            assert_eq!(positives.contains(row), i % 2 == 1, "{order:?}");
        }
        // Four distinct negatives, each positive twice.
        let mut negs: Vec<usize> = order.iter().step_by(2).copied().collect();
        negs.sort();
        negs.dedup();
        assert_eq!(negs.len(), 4);
        assert_eq!(order.iter().filter(|&&r| r == 1).count(), 2);
        let mut order = epoch_order(Batches::Shuffled, &positives, &negatives, &mut rng);
        order.sort();
        assert_eq!(order, (0..8).collect::<Vec<_>>());
        // One class only: that class throughout.
        let order = epoch_order(Batches::Balanced, &[], &negatives, &mut rng);
        assert_eq!(order.len(), 6);
    }

    #[test]
    fn evenly_spreads_the_positions() {
        assert_eq!(evenly(10, 4), [0, 2, 5, 7]);
        assert_eq!(evenly(3, 5), [0, 1, 2]);
    }

    #[test]
    fn the_learning_rate_decays_in_stairs() {
        let c = TrainConfig::new(10);
        assert_eq!(c.learning_rate(0, 1000), 0.01);
        assert_eq!(c.learning_rate(659, 1000), 0.01);
        assert!((c.learning_rate(660, 1000) - 0.0095).abs() < 1e-12);
        assert!((c.learning_rate(1400, 1000) - 0.01 * 0.95f64.powi(2)).abs() < 1e-12);
    }
}
