//! The Dex-Net 2.0 dataset layout that gqcnn's trainer reads.
//!
//! `config.json`, `tensors/<field>_NNNNN.npz` (1000 datapoints per file, array `arr_0`) and
//! `splits/image_wise/{train,val}_indices.npz`.

use std::path::Path;

use anyhow::Result;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::crop::CROP_OUT;
use super::npz::write_npz;

pub const DATAPOINTS_PER_FILE: usize = 1000;
/// The label field: 1 for a grasp that serves the task, 0 otherwise (gqcnn: a metric, threshold 0.5).
pub const LABEL_FIELD: &str = "grasp_labels";

/// One datapoint: a 32 x 32 crop, gqcnn's hand pose row, the label, and its image.
pub struct Datapoint {
    pub image: Vec<f32>,
    /// [row, col, depth, angle, row - cy, col - cx, width (px)].
    pub hand_pose: [f32; 7],
    pub label: f32,
    pub frame: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    pub datapoints: usize,
    pub positives: usize,
    pub positive_rate: f64,
    pub train: usize,
    pub val: usize,
}

/// Writes the dataset into `dir`; the validation split is `val_fraction` of the frames, drawn
/// with `seed`, so no image has datapoints on both sides.
pub fn write_dataset(
    dir: &Path,
    points: &[Datapoint],
    seed: u64,
    val_fraction: f64,
) -> Result<DatasetStats> {
    std::fs::create_dir_all(dir.join("tensors"))?;
    std::fs::create_dir_all(dir.join("splits/image_wise"))?;
    for (file, chunk) in points.chunks(DATAPOINTS_PER_FILE).enumerate() {
        let n = chunk.len();
        let images: Vec<f32> = chunk.iter().flat_map(|p| p.image.iter().copied()).collect();
        let poses: Vec<f32> = chunk.iter().flat_map(|p| p.hand_pose).collect();
        let labels: Vec<f32> = chunk.iter().map(|p| p.label).collect();
        let frames: Vec<u32> = chunk.iter().map(|p| p.frame as u32).collect();
        let t = |field: &str| dir.join("tensors").join(format!("{field}_{file:05}.npz"));
        write_npz(
            &t("depth_ims_tf_table"),
            &images,
            &[n, CROP_OUT, CROP_OUT, 1],
        )?;
        write_npz(&t("hand_poses"), &poses, &[n, 7])?;
        write_npz(&t(LABEL_FIELD), &labels, &[n])?;
        write_npz(&t("image_labels"), &frames, &[n])?;
    }
    let mut frames: Vec<u64> = points.iter().map(|p| p.frame).collect();
    frames.sort_unstable();
    frames.dedup();
    let mut shuffled = frames.clone();
    shuffled.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let val_count = ((frames.len() as f64 * val_fraction).round() as usize).clamp(
        usize::from(frames.len() > 1),
        frames.len().saturating_sub(1),
    );
    let val_frames = &shuffled[..val_count];
    let (val, train): (Vec<i64>, Vec<i64>) =
        (0..points.len() as i64).partition(|&i| val_frames.contains(&points[i as usize].frame));
    write_npz(
        &dir.join("splits/image_wise/train_indices.npz"),
        &train,
        &[train.len()],
    )?;
    write_npz(
        &dir.join("splits/image_wise/val_indices.npz"),
        &val,
        &[val.len()],
    )?;
    let config = json!({
        "datapoints_per_file": DATAPOINTS_PER_FILE,
        "num_datapoints": points.len(),
        "target_metric_name": LABEL_FIELD,
        "metric_thresh": 0.5,
        "fields": {
            "depth_ims_tf_table": {"dtype": "float32", "height": CROP_OUT, "width": CROP_OUT, "channels": 1},
            "hand_poses": {"dtype": "float32", "height": 7},
            LABEL_FIELD: {"dtype": "float32"},
            "image_labels": {"dtype": "uint32"},
        },
    });
    std::fs::write(dir.join("config.json"), serde_json::to_vec_pretty(&config)?)?;
    let positives = points.iter().filter(|p| p.label > 0.5).count();
    Ok(DatasetStats {
        datapoints: points.len(),
        positives,
        positive_rate: if points.is_empty() {
            0.0
        } else {
            positives as f64 / points.len() as f64
        },
        train: train.len(),
        val: val.len(),
    })
}
