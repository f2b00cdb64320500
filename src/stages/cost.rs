//! What a stage expects to take before a trace of its own says better (`plan`'s and the
//! progress bar's estimate, the scheduler's priorities): figures measured on the 2-core
//! development machine in exact numerics, applied to the sizes the wiring knows before anything
//! runs. Upper bounds where a size is only bounded (a sampler's grasps, before deduplication).

/// Starting the libtorch worker: the process, libtorch's libraries, the re-execution with the
/// pinned numerics, the model's load.
const WORKER_START_S: f64 = 2.0;

/// Crops per second through the frozen convolutions (inference, batches of 256), and training
/// samples per second of the fully connected head on their outputs: the paper-sized fine-tune
/// of `cargo bench --bench model` (6357 datapoints x 4 symmetries in 43 s, the head's median
/// epoch at 2870 samples/s, before exact numerics cost it 1.08x).
const PREFIX_CROPS_PER_S: f64 = 550.0;
const HEAD_SAMPLES_PER_S: f64 = 2600.0;

/// Training samples per second of the whole network (batch 64, SGD).
const FULL_SAMPLES_PER_S: f64 = 130.0;

/// Seconds of planning per frame with the peg's search (250 seeds, 3 rounds of 50).
const POLICY_S_PER_FRAME: f64 = 1.0;

/// Seconds per stable pose of a corpus object (grasps sampled and labelled by robust
/// Ferrari-Canny), and per image of it (rendered, each grasp cropped), on 2 cores: the shipped
/// corpus (480 poses x 12 images) built in 67 s.
const CORPUS_S_PER_POSE: f64 = 0.02;
const CORPUS_S_PER_IMAGE: f64 = 0.01;

/// A dataset's size as the wiring bounds it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DatasetSize {
    pub datapoints: f64,
    pub train: f64,
}

impl DatasetSize {
    /// What a build makes at most: every pick grasp in every frame, once as labelled and once
    /// per turned negative and per extra depth; `val_fraction` of it held out.
    pub fn of_build(frames: usize, grasps: usize, per_grasp: usize, val_fraction: f64) -> Self {
        let datapoints = (frames * grasps * per_grasp) as f64;
        DatasetSize {
            datapoints,
            train: datapoints * (1.0 - val_fraction),
        }
    }
}

/// The share of a corpus's grasps and views that give a datapoint (a grasp on the object's
/// far side gives none): the shipped corpus's 132,298 of 172,800.
const CORPUS_YIELD: f64 = 0.77;

impl DatasetSize {
    /// What a corpus makes: `objects` x `poses` stable poses x `grasps` x `images` views,
    /// `val_fraction` of the objects held out.
    pub fn of_corpus(
        objects: usize,
        poses: usize,
        grasps: usize,
        images: usize,
        val_fraction: f64,
    ) -> Self {
        let datapoints = (objects * poses * grasps * images) as f64 * CORPUS_YIELD;
        DatasetSize {
            datapoints,
            train: datapoints * (1.0 - val_fraction),
        }
    }
}

impl std::iter::Sum for DatasetSize {
    fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
        iter.fold(DatasetSize::default(), |a, b| DatasetSize {
            datapoints: a.datapoints + b.datapoints,
            train: a.train + b.train,
        })
    }
}

/// A fine-tune on `data` for `epochs`: with the convolutions frozen, their outputs once per
/// symmetry and then the head; else the whole network every step.
pub fn finetune_seconds(data: DatasetSize, epochs: usize, symmetries: usize, frozen: bool) -> f64 {
    let samples = data.train * epochs as f64;
    let training = if frozen {
        data.datapoints * symmetries as f64 / PREFIX_CROPS_PER_S + samples / HEAD_SAMPLES_PER_S
    } else {
        samples / FULL_SAMPLES_PER_S
    };
    WORKER_START_S + training
}

/// A pretraining chunk: `samples` training samples, and `validated` held-out datapoints
/// scored (the curve's points and the epochs' ends).
pub fn pretrain_seconds(samples: f64, validated: f64) -> f64 {
    WORKER_START_S + samples / FULL_SAMPLES_PER_S + validated / PREFIX_CROPS_PER_S
}

pub fn policy_seconds(frames: u64) -> f64 {
    WORKER_START_S + POLICY_S_PER_FRAME * frames as f64
}

pub fn corpus_seconds(objects: usize, poses: usize, images_per_pose: usize) -> f64 {
    let poses = (objects * poses) as f64;
    poses * (CORPUS_S_PER_POSE + CORPUS_S_PER_IMAGE * images_per_pose as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pegs_finetune_is_expected_near_what_it_takes() {
        // The peg: 20 frames, at most 30 pick grasps, 13 datapoints each (5720 built); 60
        // epochs took about 150 s on 2 cores (298 CPU s).
        let s = finetune_seconds(DatasetSize::of_build(20, 30, 13, 0.1), 60, 4, true);
        assert!((120.0..260.0).contains(&s), "{s}");
    }

    #[test]
    fn a_short_finetune_is_mostly_its_frozen_prefix() {
        // The tutorial's bracket with 2 epochs (7020 datapoints built): about 80 s on a quiet
        // machine, of which the frozen prefix most; the estimate from epochs alone said 5 s.
        let s = finetune_seconds(DatasetSize::of_build(20, 30, 13, 0.1), 2, 4, true);
        assert!((40.0..120.0).contains(&s), "{s}");
    }

    #[test]
    fn a_finetune_grows_with_its_data_and_its_epochs() {
        let peg = DatasetSize::of_build(20, 22, 13, 0.1);
        let base = finetune_seconds(peg, 2, 4, true);
        let twice: DatasetSize = [peg, peg].into_iter().sum();
        assert_eq!(twice, DatasetSize::of_build(40, 22, 13, 0.1));
        assert!(finetune_seconds(twice, 2, 4, true) > base);
        assert!(finetune_seconds(peg, 4, 4, true) > base);
        assert!(finetune_seconds(peg, 2, 4, false) > base);
        // Even a tiny one starts a worker.
        assert!(finetune_seconds(DatasetSize::default(), 1, 1, true) >= WORKER_START_S);
    }

    #[test]
    fn a_pretraining_chunk_is_its_samples_at_the_full_networks_rate() {
        let s = pretrain_seconds(130_000.0, 0.0);
        assert!((s - (1000.0 + WORKER_START_S)).abs() < 1e-9);
        assert!(pretrain_seconds(130_000.0, 20_000.0) > s);
        // The shipped corpus: 160 objects, 3 poses, 30 grasps, 12 views, 20% held out.
        let shipped = DatasetSize::of_corpus(160, 3, 30, 12, 0.2);
        assert!(
            (shipped.datapoints - 132_298.0).abs() < 1_000.0,
            "{shipped:?}"
        );
    }

    #[test]
    fn the_policy_and_the_corpus_scale_with_their_work() {
        assert_eq!(policy_seconds(0), WORKER_START_S);
        assert!(policy_seconds(20) > policy_seconds(2));
        assert!(corpus_seconds(960, 3, 2) > corpus_seconds(160, 3, 2));
        assert!(corpus_seconds(160, 3, 12) > corpus_seconds(160, 3, 2));
    }
}
