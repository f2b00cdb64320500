//! Pretraining end to end on a tiny corpus: the corpus stage, then a narrow GQCNN trained on it
//! in the worker; the corpus is the same for the same seed and its split shares no object.

use std::collections::HashSet;
use std::path::Path;

mod common;
use common::{CUBE_MM, out_dir, run_file};
use orchestrate::dataset::npz::read_npz;
use orchestrate::engine::Output;
use orchestrate::model::Gqcnn;
use orchestrate::model::job::TrainedOutput;
use orchestrate::model::train::normalisation;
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
    let (dir, file) = tiny("pretrain");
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
    // The model carries its corpus's training-split statistics, which the policy's crops are
    // normalised with (Gqcnn::input, the one place inputs are normalised).
    let dataset = orchestrate::dataset::dexnet::read_dataset(&data, None).unwrap();
    assert_eq!(model.norm, normalisation(&dataset, &dataset.train));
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

/// The tiny experiment and its cube in a fresh scratch folder.
fn tiny(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = common::scratch(name);
    let file = dir.join("tiny.yaml");
    std::fs::write(&file, TINY).unwrap();
    // A 30 mm cube: the corpus gripper opens to 50 mm.
    std::fs::write(dir.join("cube.obj"), CUBE_MM.replace("40", "30")).unwrap();
    (dir, file)
}

fn objects(cache: &Path) -> usize {
    std::fs::read_dir(cache.join("objects"))
        .map(|d| {
            d.flatten()
                .map(|fan| std::fs::read_dir(fan.path()).map_or(0, |e| e.count()))
                .sum()
        })
        .unwrap_or(0)
}

fn staging(cache: &Path) -> usize {
    std::fs::read_dir(cache.join("staging")).map_or(0, |d| d.count())
}

/// The final model's weights and the curves' losses of a pretraining in `cache`.
fn result(cache: &Path, dag: &orchestrate::engine::Dag) -> (Vec<u8>, Vec<f64>) {
    let out = TrainedOutput::at(&out_dir(cache, dag, "tiny/pretrain")).model();
    let weights = std::fs::read(out.join("weights.safetensors")).unwrap();
    let curves = TrainedOutput::at(&out_dir(cache, dag, "tiny/pretrain"))
        .curves()
        .unwrap();
    (
        weights,
        curves.epochs.iter().map(|e| e.train_loss).collect(),
    )
}

#[test]
fn a_killed_or_lengthened_pretraining_resumes_and_ends_as_an_unbroken_one() {
    let (dir, file) = tiny("resume");
    let three = ["pretrain.train.epochs=3"];
    let (dag, report) = run_file(
        &file,
        &["pretrain.train.epochs=3", "pretrain.chunk_epochs=3"],
        &dir.join("whole"),
    );
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(
        report.built(),
        2,
        "the corpus and one stage of three epochs"
    );
    let unbroken = result(&dir.join("whole"), &dag);
    assert_eq!(unbroken.1.len(), 3);

    // Killed after the first chunk, in the middle of the second.
    let cache = dir.join("killed");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"))
        .args([
            "run",
            file.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
        ])
        .args(three.iter().flat_map(|s| ["--set", s]))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !(objects(&cache) == 2 && staging(&cache) > 0) {
        assert!(
            start.elapsed().as_secs() < 120,
            "the second chunk never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert_eq!(
        objects(&cache),
        2,
        "the corpus and the first chunk, nothing torn"
    );
    let (dag, report) = run_file(&file, &three, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(
        report.built(),
        2,
        "the second and third chunks; the first is kept"
    );
    assert!(
        result(&cache, &dag) == unbroken,
        "the resumed chain differs"
    );

    // Two epochs, then a third: the two are reused.
    let cache = dir.join("longer");
    let (_, report) = run_file(&file, &["pretrain.train.epochs=2"], &cache);
    assert_eq!(report.built(), 3);
    let (dag, report) = run_file(&file, &three, &cache);
    assert_eq!(report.built(), 1, "only the third epoch runs");
    assert!(
        result(&cache, &dag) == unbroken,
        "the lengthened chain differs"
    );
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

#[test]
fn the_gpu_pretraining_script_runs_dry_on_the_cpu() {
    let dir = common::scratch("pretrain-gpu");
    let bin = Path::new(env!("CARGO_BIN_EXE_orchestrate"))
        .parent()
        .unwrap();
    let out = std::process::Command::new("scripts/pretrain-gpu")
        .arg(&dir)
        .arg("--dry-run")
        .env("BIN_DIR", bin)
        .env("BUDGET_S", "20")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // Both rates measured first, then the run sized from them.
    assert!(err.contains("datapoints/s on all cores"), "{err}");
    assert!(err.contains("samples/s"), "{err}");
    assert!(err.contains("pretrain-gpu: corpus of"), "{err}");
    let model = dir.join("gqcnn-2.0-base");
    let (_, meta) = Gqcnn::load(&model).unwrap();
    assert_eq!(meta.provenance["device"], "cpu");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(model.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["experiment"], "experiments/pretrain-gpu.yaml");
    assert_eq!(manifest["training"]["device"], "cpu");
    assert!(
        manifest["validation_on_held_out_objects"]["count"]
            .as_u64()
            .unwrap()
            > 0
    );
    let _ = std::fs::remove_dir_all(&dir);
}
