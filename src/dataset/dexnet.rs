//! The Dex-Net 2.0 dataset layout that gqcnn's trainer reads.
//!
//! `config.json`, `tensors/<field>_NNNNN.npz` (1000 datapoints per file, array `arr_0`) and
//! `splits/image_wise/{train,val}_indices.npz`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::crop::CROP_OUT;
use super::npz::{Element, read_npz, write_npz};

/// The dataset's description (fields, label, split), as in Dex-Net's tensor dataset layout.
pub const CONFIG_FILE: &str = "config.json";

pub const DATAPOINTS_PER_FILE: usize = 1000;
pub const IMAGE_FIELD: &str = "depth_ims_tf_table";
pub const POSE_FIELD: &str = "hand_poses";
/// The label field: 1 for a grasp that serves the task, 0 otherwise (gqcnn: a metric, threshold 0.5).
pub const LABEL_FIELD: &str = "grasp_labels";
/// Where each datapoint comes from: its image, its object, its stable pose.
const FRAME_FIELD: &str = "image_labels";
const OBJECT_FIELD: &str = "obj_labels";
const STABLE_POSE_FIELD: &str = "pose_labels";

/// One datapoint: a 32 x 32 crop, gqcnn's hand pose row, the label metric, and where it
/// comes from (its image, object and stable pose).
pub struct Datapoint {
    pub image: Vec<f32>,
    /// [row, col, depth, angle, row - cy, col - cx, width (px)].
    pub hand_pose: [f32; 7],
    /// The label metric: 0/1 for task labels, robust Ferrari-Canny for a Dex-Net corpus.
    pub label: f32,
    pub frame: u64,
    pub object: u32,
    pub pose: u32,
}

/// Which field holds the label metric and where it becomes positive.
#[derive(Clone, Copy, Debug)]
pub struct Labelling {
    pub field: &'static str,
    pub threshold: f32,
}

/// The build stage's 0/1 task labels.
pub const TASK_LABELS: Labelling = Labelling {
    field: LABEL_FIELD,
    threshold: 0.5,
};
/// Dex-Net 2.0's: robust Ferrari-Canny above 0.002.
pub const ROBUST_FERRARI_CANNY: Labelling = Labelling {
    field: "robust_ferrari_canny",
    threshold: 0.002,
};

/// What the validation split holds out: whole images, or whole objects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitBy {
    Image,
    Object,
}

impl SplitBy {
    fn folder(self) -> &'static str {
        match self {
            SplitBy::Image => "image_wise",
            SplitBy::Object => "object_wise",
        }
    }

    fn group(self, p: &Datapoint) -> u64 {
        match self {
            SplitBy::Image => p.frame,
            SplitBy::Object => p.object as u64,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    pub datapoints: usize,
    pub positives: usize,
    pub positive_rate: f64,
    pub train: usize,
    pub val: usize,
    /// The images (image-wise) or objects (object-wise) held out for validation.
    #[serde(default)]
    pub val_groups: Vec<u64>,
}

/// Writes the dataset into `dir`; the validation split is `val_fraction` of the images (or
/// objects), drawn with `seed`, so no image (object) has datapoints on both sides.
pub fn write_dataset(
    dir: &Path,
    points: &[Datapoint],
    labelling: Labelling,
    split_by: SplitBy,
    seed: u64,
    val_fraction: f64,
) -> Result<DatasetStats> {
    let mut groups: Vec<u64> = points.iter().map(|p| split_by.group(p)).collect();
    groups.sort_unstable();
    groups.dedup();
    let mut shuffled = groups.clone();
    shuffled.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let val_count = ((groups.len() as f64 * val_fraction).round() as usize).clamp(
        usize::from(groups.len() > 1),
        groups.len().saturating_sub(1),
    );
    let val_groups: std::collections::HashSet<u64> =
        shuffled[..val_count].iter().copied().collect();
    let validates: Vec<bool> = points
        .iter()
        .map(|p| val_groups.contains(&split_by.group(p)))
        .collect();
    write_split_dataset(dir, points, &validates, labelling, split_by)
}

/// Writes the dataset into `dir` with the split given: datapoint `i` validates where
/// `validates[i]`.
fn write_split_dataset(
    dir: &Path,
    points: &[Datapoint],
    validates: &[bool],
    labelling: Labelling,
    split_by: SplitBy,
) -> Result<DatasetStats> {
    let split_dir = dir.join("splits").join(split_by.folder());
    std::fs::create_dir_all(dir.join("tensors"))?;
    std::fs::create_dir_all(&split_dir)?;
    for (file, chunk) in points.chunks(DATAPOINTS_PER_FILE).enumerate() {
        let n = chunk.len();
        let images: Vec<f32> = chunk.iter().flat_map(|p| p.image.iter().copied()).collect();
        let poses: Vec<f32> = chunk.iter().flat_map(|p| p.hand_pose).collect();
        let labels: Vec<f32> = chunk.iter().map(|p| p.label).collect();
        let frames: Vec<u32> = chunk.iter().map(|p| p.frame as u32).collect();
        let objects: Vec<u32> = chunk.iter().map(|p| p.object).collect();
        let stable: Vec<u32> = chunk.iter().map(|p| p.pose).collect();
        let t = |field: &str| dir.join("tensors").join(format!("{field}_{file:05}.npz"));
        write_npz(&t(IMAGE_FIELD), &images, &[n, CROP_OUT, CROP_OUT, 1])?;
        write_npz(&t(POSE_FIELD), &poses, &[n, 7])?;
        write_npz(&t(labelling.field), &labels, &[n])?;
        write_npz(&t(FRAME_FIELD), &frames, &[n])?;
        write_npz(&t(OBJECT_FIELD), &objects, &[n])?;
        write_npz(&t(STABLE_POSE_FIELD), &stable, &[n])?;
    }
    let (val, train): (Vec<i64>, Vec<i64>) =
        (0..points.len() as i64).partition(|&i| validates[i as usize]);
    write_npz(&split_dir.join("train_indices.npz"), &train, &[train.len()])?;
    write_npz(&split_dir.join("val_indices.npz"), &val, &[val.len()])?;
    let config = json!({
        "datapoints_per_file": DATAPOINTS_PER_FILE,
        "num_datapoints": points.len(),
        "target_metric_name": labelling.field,
        "metric_thresh": labelling.threshold,
        "fields": {
            IMAGE_FIELD: {"dtype": "float32", "height": CROP_OUT, "width": CROP_OUT, "channels": 1},
            POSE_FIELD: {"dtype": "float32", "height": 7},
            labelling.field: {"dtype": "float32"},
            FRAME_FIELD: {"dtype": "uint32"},
            OBJECT_FIELD: {"dtype": "uint32"},
            STABLE_POSE_FIELD: {"dtype": "uint32"},
        },
    });
    std::fs::write(dir.join(CONFIG_FILE), serde_json::to_vec_pretty(&config)?)?;
    let positives = points
        .iter()
        .filter(|p| p.label > labelling.threshold)
        .count();
    let mut val_groups: Vec<u64> = val
        .iter()
        .map(|&i| split_by.group(&points[i as usize]))
        .collect();
    val_groups.sort_unstable();
    val_groups.dedup();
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
        val_groups,
    })
}

/// Task datasets (the build stage's, 0/1 labels, split by image) as one, for one network over
/// several of them (an assembly's steps): each part's datapoints in order, each keeping its
/// side of its split, its images numbered after the parts' before it and its object the
/// part's index, so that no image of two parts shares a number.
pub fn merge_task_datasets(dir: &Path, parts: &[PathBuf]) -> Result<DatasetStats> {
    let mut points = Vec::new();
    let mut validates = Vec::new();
    let mut first_frame = 0;
    for (object, part) in parts.iter().enumerate() {
        let (mut part_points, part_validates) = read_task_datapoints(part)?;
        let frames = part_points.iter().map(|p| p.frame + 1).max().unwrap_or(0);
        for p in &mut part_points {
            p.frame += first_frame;
            p.object = object as u32;
        }
        first_frame += frames;
        points.extend(part_points);
        validates.extend(part_validates);
    }
    write_split_dataset(dir, &points, &validates, TASK_LABELS, SplitBy::Image)
}

/// A task dataset's datapoints as written, and which of them validate.
fn read_task_datapoints(dir: &Path) -> Result<(Vec<Datapoint>, Vec<bool>)> {
    let d = read_dataset(dir, Some(SplitBy::Image.folder()))?;
    let config: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(CONFIG_FILE))?)?;
    if config["target_metric_name"].as_str() != Some(TASK_LABELS.field) {
        bail!(
            "{}: labelled by `{}`, not by task labels (`{}`): only task datasets merge",
            dir.display(),
            config["target_metric_name"],
            TASK_LABELS.field
        );
    }
    let (poses, pose_shape) = read_field::<f32>(dir, POSE_FIELD)?;
    if pose_shape[1..] != [7] {
        bail!(
            "{}: field `{POSE_FIELD}` has shape {pose_shape:?}, expected (N, 7)",
            dir.display()
        );
    }
    let (frames, _) = read_field::<u32>(dir, FRAME_FIELD)?;
    let (objects, _) = read_field::<u32>(dir, OBJECT_FIELD)?;
    let (stable, _) = read_field::<u32>(dir, STABLE_POSE_FIELD)?;
    let n = d.len();
    for (field, len) in [
        (FRAME_FIELD, frames.len()),
        (OBJECT_FIELD, objects.len()),
        (STABLE_POSE_FIELD, stable.len()),
    ] {
        if len != n {
            bail!(
                "{}: field `{field}` has {len} entries, the labels {n}",
                dir.display()
            );
        }
    }
    let points = (0..n)
        .map(|i| Datapoint {
            image: d.image(i).to_vec(),
            hand_pose: poses[i * 7..(i + 1) * 7]
                .try_into()
                .expect("7 columns, checked above"),
            label: f32::from(u8::from(d.labels[i])),
            frame: u64::from(frames[i]),
            object: objects[i],
            pose: stable[i],
        })
        .collect();
    let mut validates = vec![false; n];
    for &i in &d.val {
        validates[i] = true;
    }
    Ok((points, validates))
}

/// A Dex-Net dataset in memory, as a trainer reads it: the crops, the grasp depths (the one
/// column of `hand_poses` a parallel-jaw GQCNN reads), the labels and one split.
#[derive(Clone, Debug)]
pub struct GraspDataset {
    pub dir: PathBuf,
    pub image_size: usize,
    /// `len() * image_size^2` depths (m), row-major per crop.
    pub images: Vec<f32>,
    pub depths: Vec<f32>,
    pub labels: Vec<bool>,
    pub train: Vec<usize>,
    pub val: Vec<usize>,
}

impl GraspDataset {
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// The crop of datapoint `i`.
    pub fn image(&self, i: usize) -> &[f32] {
        let n = self.image_size * self.image_size;
        &self.images[i * n..(i + 1) * n]
    }
}

/// Reads the dataset folder `dir` (this crate's or gqcnn's): the label is `target_metric_name`
/// from config.json above `metric_thresh`; `split` names a folder in `splits/` (the only one
/// when `None`).
pub fn read_dataset(dir: &Path, split: Option<&str>) -> Result<GraspDataset> {
    let config_path = dir.join(CONFIG_FILE);
    let config: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&config_path).with_context(|| {
            format!(
                "{} is not a Dex-Net dataset folder (cannot read config.json)",
                dir.display()
            )
        })?)
        .with_context(|| format!("{}: not JSON", config_path.display()))?;
    let label_field = config["target_metric_name"].as_str().unwrap_or(LABEL_FIELD);
    let threshold = config["metric_thresh"]
        .as_f64()
        .unwrap_or(TASK_LABELS.threshold as f64) as f32;

    let (images, image_shape) = read_field::<f32>(dir, IMAGE_FIELD)?;
    let (poses, pose_shape) = read_field::<f32>(dir, POSE_FIELD)?;
    let (metric, _) = read_field::<f32>(dir, label_field)?;
    let n = metric.len();
    let field_error = |field: &str, shape: &[usize], want: &str| {
        anyhow::anyhow!(
            "{}: field `{field}` has shape {shape:?}, expected {want} ({n} datapoints as in `{label_field}`)",
            dir.display()
        )
    };
    if image_shape.len() != 4
        || image_shape[0] != n
        || image_shape[1] != image_shape[2]
        || image_shape[3] != 1
    {
        return Err(field_error(IMAGE_FIELD, &image_shape, "(N, side, side, 1)"));
    }
    if pose_shape.len() != 2 || pose_shape[0] != n || pose_shape[1] < 3 {
        return Err(field_error(
            POSE_FIELD,
            &pose_shape,
            "(N, 7) with the grasp depth in column 2",
        ));
    }
    let width = pose_shape[1];
    let depths = (0..n).map(|i| poses[i * width + 2]).collect();
    let labels = metric.iter().map(|&m| m > threshold).collect();

    let split_dir = choose_split(dir, split)?;
    let indices = |name: &str| -> Result<Vec<usize>> {
        let path = split_dir.join(name);
        let (idx, _) = read_npz::<i64>(&path)?;
        idx.iter()
            .map(|&i| {
                usize::try_from(i)
                    .ok()
                    .filter(|&i| i < n)
                    .with_context(|| format!("{}: index {i} outside 0..{n}", path.display()))
            })
            .collect()
    };
    Ok(GraspDataset {
        dir: dir.to_path_buf(),
        image_size: image_shape[1],
        images,
        depths,
        labels,
        train: indices("train_indices.npz")?,
        val: indices("val_indices.npz")?,
    })
}

/// Concatenates `tensors/<field>_00000.npz`, `_00001.npz`, ... in order.
fn read_field<T: Element>(dir: &Path, field: &str) -> Result<(Vec<T>, Vec<usize>)> {
    let tensors = dir.join("tensors");
    let mut data = Vec::new();
    let mut shape: Option<Vec<usize>> = None;
    for file in 0.. {
        let path = tensors.join(format!("{field}_{file:05}.npz"));
        if !path.exists() {
            break;
        }
        let (part, part_shape) = read_npz::<T>(&path)?;
        match &mut shape {
            None => shape = Some(part_shape),
            Some(s) if s[1..] == part_shape[1..] => s[0] += part_shape[0],
            Some(s) => bail!(
                "{}: shape {part_shape:?} does not continue the earlier files' {s:?}",
                path.display()
            ),
        }
        data.extend(part);
    }
    let shape = shape.with_context(|| {
        format!(
            "{}: the dataset has no field `{field}` (no {}/{field}_00000.npz)",
            dir.display(),
            tensors.display()
        )
    })?;
    Ok((data, shape))
}

fn choose_split(dir: &Path, split: Option<&str>) -> Result<PathBuf> {
    let splits = dir.join("splits");
    let mut names: Vec<String> = std::fs::read_dir(&splits)
        .with_context(|| format!("{}: the dataset has no splits/ folder", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    match (split, names.as_slice()) {
        (Some(s), _) if names.iter().any(|n| n == s) => Ok(splits.join(s)),
        (None, [only]) => Ok(splits.join(only)),
        (Some(s), _) => bail!(
            "{}: no split `{s}`; it has: {}",
            splits.display(),
            names.join(", ")
        ),
        (None, []) => bail!("{}: no split folders", splits.display()),
        (None, _) => bail!(
            "{}: several splits ({}); name one with `split`",
            splits.display(),
            names.join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(n: usize) -> Vec<Datapoint> {
        (0..n)
            .map(|i| Datapoint {
                image: vec![i as f32; CROP_OUT * CROP_OUT],
                hand_pose: [0.0, 0.0, 0.5 + i as f32, 0.0, 0.0, 0.0, 10.0],
                label: (i % 3 == 0) as u8 as f32,
                frame: (i / 4) as u64,
                object: (i / 100) as u32,
                pose: 0,
            })
            .collect()
    }

    #[test]
    fn a_written_dataset_reads_back_with_its_split() {
        let dir = std::env::temp_dir().join(format!("orchestrate-dexnet-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_dataset(&dir, &points(2500), TASK_LABELS, SplitBy::Image, 1, 0.2).unwrap();
        let d = read_dataset(&dir, None).unwrap();
        assert_eq!((d.len(), d.image_size), (2500, CROP_OUT));
        assert_eq!(d.image(1234)[17], 1234.0);
        assert_eq!(d.depths[7], 7.5);
        assert_eq!(d.labels[3], true);
        assert_eq!(d.labels[4], false);
        assert_eq!(d.train.len() + d.val.len(), 2500);
        let err = read_dataset(&dir, Some("object_wise"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no split `object_wise`; it has: image_wise"),
            "{err}"
        );
        std::fs::remove_file(dir.join("tensors/hand_poses_00001.npz")).unwrap();
        std::fs::remove_file(dir.join("tensors/hand_poses_00002.npz")).unwrap();
        let err = read_dataset(&dir, None).unwrap_err().to_string();
        assert!(
            err.contains("field `hand_poses` has shape [1000, 7]"),
            "{err}"
        );
        std::fs::remove_file(dir.join("tensors/hand_poses_00000.npz")).unwrap();
        let err = read_dataset(&dir, None).unwrap_err().to_string();
        assert!(err.contains("no field `hand_poses`"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_object_wise_split_shares_no_object() {
        let dir = std::env::temp_dir().join(format!("orchestrate-objects-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut pts = points(2000);
        for p in &mut pts {
            p.label = if p.frame % 5 == 0 { 0.004 } else { 0.001 };
        }
        let stats =
            write_dataset(&dir, &pts, ROBUST_FERRARI_CANNY, SplitBy::Object, 2, 0.25).unwrap();
        assert_eq!(
            stats.positives,
            pts.iter().filter(|p| p.label > 0.002).count()
        );
        let d = read_dataset(&dir, None).unwrap();
        assert_eq!(d.labels.iter().filter(|&&l| l).count(), stats.positives);
        let object = |i: &usize| pts[*i].object;
        let train: std::collections::HashSet<u32> = d.train.iter().map(object).collect();
        let val: std::collections::HashSet<u32> = d.val.iter().map(object).collect();
        assert!(train.is_disjoint(&val) && val.len() == 5 && train.len() == 15);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn merged_task_datasets_keep_each_parts_split_and_images_apart() {
        let root = std::env::temp_dir().join(format!("orchestrate-merge-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (a, b, merged) = (root.join("a"), root.join("b"), root.join("ab"));
        let sa = write_dataset(&a, &points(1500), TASK_LABELS, SplitBy::Image, 1, 0.2).unwrap();
        let sb = write_dataset(&b, &points(300), TASK_LABELS, SplitBy::Image, 2, 0.3).unwrap();
        let stats = merge_task_datasets(&merged, &[a.clone(), b.clone()]).unwrap();
        assert_eq!(stats.datapoints, 1800);
        assert_eq!(stats.positives, sa.positives + sb.positives);
        assert_eq!(
            (stats.train, stats.val),
            (sa.train + sb.train, sa.val + sb.val)
        );
        let (da, db, d) = (
            read_dataset(&a, None).unwrap(),
            read_dataset(&b, None).unwrap(),
            read_dataset(&merged, None).unwrap(),
        );
        let shifted: Vec<usize> = db.val.iter().map(|i| i + 1500).collect();
        assert_eq!(d.val, [da.val.clone(), shifted].concat());
        assert_eq!(d.image(1500 + 7), db.image(7));
        assert_eq!(d.labels[1500..], db.labels[..]);
        // Part a's 375 images are 0..375, part b's follow them.
        let (frames, _) = read_field::<u32>(&merged, FRAME_FIELD).unwrap();
        assert_eq!((frames[1499], frames[1500], frames[1799]), (374, 375, 449));
        let (objects, _) = read_field::<u32>(&merged, OBJECT_FIELD).unwrap();
        assert_eq!((objects[0], objects[1500]), (0, 1));
        assert_eq!(
            stats.val_groups.iter().filter(|&&g| g >= 375).count(),
            sb.val_groups.len()
        );
        let corpus = root.join("corpus");
        write_dataset(
            &corpus,
            &points(10),
            ROBUST_FERRARI_CANNY,
            SplitBy::Image,
            1,
            0.2,
        )
        .unwrap();
        let err = merge_task_datasets(&root.join("bad"), &[a, corpus]).unwrap_err();
        assert!(
            format!("{err:#}").contains("only task datasets merge"),
            "{err:#}"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
