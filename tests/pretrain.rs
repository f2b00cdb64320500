//! Pretraining end to end on a tiny corpus: the corpus stage, then a narrow GQCNN trained on it
//! in the worker; the corpus is the same for the same seed and its split shares no object.

use std::collections::HashSet;
use std::path::Path;

mod common;
use common::{CUBE_MM, out_dir, run_file};
use orchestrate::dataset::npz::read_npz;
use orchestrate::model::Gqcnn;
use orchestrate::model::job::TrainedOutput;
use orchestrate::stages::CorpusOutput;

const TINY: &str = "seed: 3
pretrain:
  corpus:
    objects: 4
    meshes: [{file: cube.obj, unit: mm}]
    stable_poses: 2
    grasps_per_pose: 5
    images_per_pose: 2
    sampler: {robust_samples: 4}
    max_approach_angle_deg: 25
    val_fraction: 0.25
  architecture: {filters: 8, fc: 32}
  train: {epochs: 1}
";

fn dataset_dir(cache: &Path, dag: &orchestrate::engine::Dag) -> std::path::PathBuf {
    CorpusOutput::at(&out_dir(cache, dag, "tiny/corpus")).dataset()
}

#[test]
fn a_tiny_corpus_trains_a_base_model_and_is_reproducible() {
    let dir = common::scratch("pretrain");
    let file = dir.join("tiny.yaml");
    std::fs::write(&file, TINY).unwrap();
    // A 30 mm cube: the corpus gripper opens to 50 mm.
    std::fs::write(dir.join("cube.obj"), CUBE_MM.replace("40", "30")).unwrap();
    let (dag, report) = run_file(&file, &[], &dir.join("a"));
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(report.built(), 2);

    let record = CorpusOutput::at(&out_dir(&dir.join("a"), &dag, "tiny/corpus"))
        .record()
        .unwrap();
    assert_eq!(record.objects.len(), 5);
    // The cube from the mesh file, after the procedural objects: 6 faces to rest on.
    assert_eq!(record.objects[4].stable_pose_probabilities.len(), 6);
    assert!(record.objects[4].datapoints > 0, "{:?}", record.objects[4]);
    for o in &record.objects {
        let sum: f64 = o.stable_pose_probabilities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-9, "{o:?}");
    }
    assert!(record.dataset.datapoints > 0);
    assert_eq!(record.dataset.val_groups.len(), 1);

    // Object-wise: no object on both sides.
    let data = dataset_dir(&dir.join("a"), &dag);
    let (objects, _) = read_npz::<u32>(&data.join("tensors/obj_labels_00000.npz")).unwrap();
    let (train, _) = read_npz::<i64>(&data.join("splits/object_wise/train_indices.npz")).unwrap();
    let (val, _) = read_npz::<i64>(&data.join("splits/object_wise/val_indices.npz")).unwrap();
    let side = |idx: &[i64]| -> HashSet<u32> { idx.iter().map(|&i| objects[i as usize]).collect() };
    assert!(side(&train).is_disjoint(&side(&val)));
    assert_eq!(side(&val).len(), 1);

    let pretrained_dir = out_dir(&dir.join("a"), &dag, "tiny/pretrain");
    let pretrained = TrainedOutput::at(&pretrained_dir);
    let (model, meta) = Gqcnn::load(&pretrained.model()).unwrap();
    assert_eq!(meta.provenance["recipe"], "train");
    assert!(model.norm.im_mean > 0.5);
    let curves = pretrained.curves().unwrap();
    assert_eq!(curves.epochs.len(), 1);

    // The same seed in another cache: byte-identical dataset files.
    let (dag_b, report_b) = run_file(&file, &[], &dir.join("b"));
    assert!(report_b.ok());
    let data_b = dataset_dir(&dir.join("b"), &dag_b);
    for name in [
        "config.json",
        "tensors/depth_ims_tf_table_00000.npz",
        "tensors/robust_ferrari_canny_00000.npz",
    ] {
        assert_eq!(
            std::fs::read(data.join(name)).unwrap(),
            std::fs::read(data_b.join(name)).unwrap(),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_experiment_with_half_a_task_is_refused() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"))
        .args([
            "check",
            "experiments/pretrain.yaml",
            "--set",
            "part={parts: [{shape: {sphere: {radius: 0.01}}}]}",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("`part`, `pick` and `place` go together; missing: `pick`, `place`"),
        "{err}"
    );
}
