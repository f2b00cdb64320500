//! The paper's peg task end to end: sample both scenes, label the pick grasps.

use std::path::Path;

use orchestrate::dataset::dexnet::read_dataset;
use orchestrate::engine;
use orchestrate::engine::Output;
use orchestrate::grasp::sampler::Sampler;
use orchestrate::model::job::TrainedOutput;
use orchestrate::policy::sampler::{DepthView, max_width_px};
use orchestrate::policy::{Approach, ImageGrasp, Table};
use orchestrate::scene::Scene;
use orchestrate::stages::{BuildOutput, Experiment, LabelOutput, RenderOutput, SampleOutput};
use parry3d_f64::math::Pose3;

mod common;
use common::{CUBE_MM, out_dir};

/// The peg experiment up to the dataset: fine-tuning GQCNN-2.0 for 60 epochs is the
/// benchmark's and the finetune test's (with a narrow network) to run.
fn run(cache: &Path) -> (engine::Dag, engine::Outcomes) {
    common::run_file(
        Path::new("experiments/peg.yaml"),
        &["finetune=null", "evaluate=null"],
        cache,
    )
}

fn run_file(file: &Path, cache: &Path) -> (engine::Dag, engine::Outcomes) {
    common::run_file(file, &[], cache)
}

#[test]
fn only_grasps_on_the_thick_part_are_valid_for_the_insertion() {
    let cache = common::scratch("peg");
    let (dag, report) = run(&cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(report.built(), 5);

    let grasps = |label| {
        SampleOutput::at(&out_dir(&cache, &dag, label))
            .grasps()
            .unwrap()
    };
    let (pick, place) = (grasps("peg/sample.pick"), grasps("peg/sample.place"));
    assert_eq!((pick.grasps.len(), place.grasps.len()), (30, 200));
    assert!(
        pick.grasps
            .windows(2)
            .all(|w| w[0].robust_quality >= w[1].robust_quality)
    );
    assert_eq!(pick.grasps[0].rank, 1);

    // The thick part spans x = 0.02 to 0.05 in the object frame.
    let on_thick_part = |x: f64| (0.02 - 1e-6..=0.05 + 1e-6).contains(&x);
    assert!(
        place
            .in_object_frame()
            .iter()
            .all(|g| on_thick_part(g.pose.position[0]))
    );
    let labels = LabelOutput::at(&out_dir(&cache, &dag, "peg/label"))
        .labels()
        .unwrap();
    assert!(
        !labels.valid.is_empty() && !labels.invalid.is_empty(),
        "{:?}",
        labels.counts
    );
    for g in &labels.valid {
        assert!(
            on_thick_part(g.pose.position[0]),
            "valid grasp off the thick part: {g:?}"
        );
    }
    // Some pick grasps are on the thin part, and those are never valid.
    assert!(labels.invalid.iter().any(|g| g.pose.position[0] < 0.02));
    // What `show` prints of it: the counts as a sentence.
    let found = orchestrate::engine::Pipeline::findings(
        &orchestrate::stages::AssemblyPipeline,
        "label",
        &out_dir(&cache, &dag, "peg/label"),
    )
    .unwrap();
    assert_eq!(
        found,
        [format!(
            "30 pick grasps ({} near-duplicates dropped), 200 place grasps; {} of the {} kept \
             pick grasps valid ({:.0}%)",
            labels.counts.pick_duplicates_dropped,
            labels.counts.valid,
            30 - labels.counts.pick_duplicates_dropped,
            100.0 * labels.counts.valid as f64
                / (30 - labels.counts.pick_duplicates_dropped) as f64
        )]
    );
    assert_eq!(
        labels.counts.valid + labels.counts.invalid + labels.counts.pick_duplicates_dropped,
        30
    );

    // 20 frames, each with every labelled grasp that lands on the part in view.
    let frames = RenderOutput::at(&out_dir(&cache, &dag, "peg/render"))
        .record()
        .unwrap();
    assert_eq!(frames.frames.len() + frames.invisible_frames.len(), 20);
    let kept = labels.valid.len() + labels.invalid.len();
    assert_eq!(
        frames.grasps.projected + frames.grasps.out_of_view + frames.grasps.hidden,
        kept * frames.frames.len()
    );
    assert!(frames.grasps.projected > 0);
    for f in &frames.frames {
        assert!(
            f.grasps.iter().all(|g| (0.0..640.0).contains(&g.u)
                && (0.0..480.0).contains(&g.v)
                && g.depth > 0.6)
        );
    }

    // The dataset: one crop per projected grasp and 12 turned negatives, in gqcnn's layout.
    let build_dir = out_dir(&cache, &dag, "peg/build");
    let build = BuildOutput::at(&build_dir).record().unwrap();
    assert_eq!(build.grasps, frames.grasps.projected);
    assert_eq!(build.dataset.datapoints, 13 * build.grasps);
    let valid_in_frames: usize = frames
        .frames
        .iter()
        .map(|f| f.grasps.iter().filter(|g| g.valid).count())
        .sum();
    assert_eq!(build.dataset.positives, valid_in_frames);
    assert_eq!(
        build.dataset.train + build.dataset.val,
        build.dataset.datapoints
    );
    common::numpy_check("dexnet_dataset.py", &BuildOutput::at(&build_dir).dataset());

    // Nothing changed: nothing runs.
    let (_, again) = run(&cache);
    assert_eq!(again.built(), 0);

    // Depth datapoints: each grasp once more at each offset, labelled by the hold check there
    // (without an evaluation, along the optical axis), the hand's clearance in the place scene
    // and its task label; only the build reruns.
    let offsets = [0.0, 0.004, 0.012];
    let (dag, deeper) = common::run_file(
        Path::new("experiments/peg.yaml"),
        &[
            "finetune=null",
            "evaluate=null",
            "build.depths={offsets_m: [0.0, 0.004, 0.012]}",
        ],
        &cache,
    );
    assert!(deeper.ok(), "{:?}", deeper.outcomes);
    assert_eq!(deeper.built(), 1, "{:?}", deeper.outcomes);
    let build_dir = out_dir(&cache, &dag, "peg/build");
    let with_depths = BuildOutput::at(&build_dir).record().unwrap();
    let counts = with_depths.depths.clone().unwrap();
    assert_eq!(counts.datapoints, 3 * build.grasps);
    assert_eq!(with_depths.dataset.datapoints, 16 * build.grasps);
    assert!(counts.positives <= counts.held_and_placeable);
    // Some grasps hold on the table only 12 mm deep, where the hand meets the platform when placed.
    assert!(counts.held_and_placeable < counts.held, "{counts:?}");
    assert!(counts.positives <= 3 * valid_in_frames);
    assert!(
        counts.held > 0 && counts.held < counts.datapoints,
        "{counts:?}"
    );
    let dataset = read_dataset(&BuildOutput::at(&build_dir).dataset(), None).unwrap();
    // The first frame's first grasp: its three depth rows come first, then its own crop.
    let frame = &frames.frames[0];
    let g = &frame.grasps[0];
    let peg = &orchestrate::spec::load::<Experiment>(Path::new("experiments/peg.yaml"), &[])
        .unwrap()[0]
        .experiment;
    let solid = peg.part.as_ref().unwrap().solid().unwrap();
    let t_world_object = Pose3::from(&frame.object_pose);
    let t_world_camera = Pose3::from(&frame.camera_pose);
    let scene = Scene::new("pick", t_world_object, &[]).unwrap();
    let com = solid.mass_properties().com;
    let hand = Sampler::new(&solid, com, &scene, &peg.gripper, &peg.sampler);
    let place_scene = peg
        .assembly()
        .unwrap()
        .unwrap()
        .place_scene()
        .build(&solid)
        .unwrap();
    let placed = Sampler::new(&solid, com, &place_scene, &peg.gripper, &peg.sampler);
    let render_dir = out_dir(&cache, &dag, "peg/render");
    let renders = RenderOutput::at(&render_dir);
    let (depth, [height, width]) = renders.depth(frame.index).unwrap();
    let mask = renders.part_mask(frame.index).unwrap();
    let view = DepthView {
        width,
        height,
        depth: &depth,
        mask: Some(&mask),
    };
    let planar = ImageGrasp::new(g.u, g.v, g.angle, g.depth);
    let table = Table::under(
        &t_world_camera,
        &view,
        &planar,
        max_width_px(&view, &frames.intrinsics, 0.05),
    );
    for (row, offset) in offsets.iter().enumerate() {
        let at = ImageGrasp::new(g.u, g.v, g.angle, table.nearest_depth + offset);
        assert!((f64::from(dataset.depths[row]) - at.depth).abs() < 1e-6);
        let t_world_tcp =
            t_world_camera * at.t_camera_grasp(&frames.intrinsics, Approach::OpticalAxis, &table);
        let t_object_tcp = t_world_object.inverse() * t_world_tcp;
        let held = hand.close(&t_object_tcp).is_ok();
        let clear_at_place = placed.close(&t_object_tcp).is_ok();
        assert_eq!(
            dataset.labels[row],
            held && clear_at_place && g.valid,
            "offset {offset}"
        );
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// A cube with few grasps: only a loose tolerance finds a place grasp near a pick grasp.
const MESH_EXPERIMENT: &str = "seed: 1
part: {mesh: {file: cube.obj, unit: mm}}
sampler: {robust_samples: 3}
label: {tolerance: {position_m: 0.03, angle_deg: 90}}
pick: {sampling: {runs: 1, grasps_per_run: 4, max_approach_angle_deg: 30}}
place:
  part_pose: {position: [0.5, 0.3, 0.1]}
  obstacles: [{name: platform, size: [0.2, 0.2, 0.1], pose: {position: [0.5, 0.3, 0.05]}}]
  sampling: {runs: 1, grasps_per_run: 4}
";

/// A fixture read from a mesh file stands in the place scene as the box it models did, and
/// enters the keys of the stages that build that scene by content, never by path.
#[test]
fn a_mesh_fixture_acts_as_its_box_and_enters_by_content() {
    let dir = common::scratch("mesh-fixture");
    std::fs::write(dir.join("cube.obj"), CUBE_MM).unwrap();
    let platform = std::fs::read_to_string("tests/fixtures/platform.obj").unwrap();
    std::fs::write(dir.join("platform.obj"), &platform).unwrap();
    let boxed = dir.join("box.yaml");
    std::fs::write(&boxed, MESH_EXPERIMENT).unwrap();
    let meshed = dir.join("mesh.yaml");
    std::fs::write(
        &meshed,
        MESH_EXPERIMENT.replace(
            "size: [0.2, 0.2, 0.1]",
            "mesh: {file: platform.obj, unit: mm}",
        ),
    )
    .unwrap();
    let (box_dag, by_box) = run_file(&boxed, &dir.join("box-cache"));
    let cache = dir.join("cache");
    let (dag, by_mesh) = run_file(&meshed, &cache);
    assert!(
        by_box.ok() && by_mesh.ok(),
        "{:?} {:?}",
        by_box.outcomes,
        by_mesh.outcomes
    );
    let grasps = |dag: &engine::Dag, cache: &Path, variant: &str| {
        let out = SampleOutput::at(&out_dir(cache, dag, &format!("{variant}/sample.place")));
        serde_json::to_vec(&out.grasps().unwrap()).unwrap()
    };
    assert!(
        grasps(&box_dag, &dir.join("box-cache"), "box") == grasps(&dag, &cache, "mesh"),
        "the mesh platform's place grasps differ from the box's"
    );

    // Moved with its experiment, the mesh reruns nothing; edited, the place scene's stages.
    let moved = dir.join("moved");
    std::fs::create_dir(&moved).unwrap();
    for f in ["cube.obj", "platform.obj", "mesh.yaml"] {
        std::fs::rename(dir.join(f), moved.join(f)).unwrap();
    }
    assert_eq!(run_file(&moved.join("mesh.yaml"), &cache).1.built(), 0);
    std::fs::write(
        moved.join("platform.obj"),
        platform.replace("v -100 -100 -50", "v -100 -100 -51"),
    )
    .unwrap();
    let edited = run_file(&moved.join("mesh.yaml"), &cache).1;
    assert_eq!(
        edited.built(),
        2,
        "sample.place and label: {:?}",
        edited.outcomes
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_mesh_part_enters_by_content_and_a_broken_one_is_reported() {
    let dir = common::scratch("mesh-part");
    std::fs::write(dir.join("cube.obj"), CUBE_MM).unwrap();
    let file = dir.join("exp.yaml");
    std::fs::write(&file, MESH_EXPERIMENT).unwrap();
    let cache = dir.join("cache");
    let (_, first) = run_file(&file, &cache);
    assert!(first.ok(), "{:?}", first.outcomes);
    assert_eq!(first.built(), 3);
    // Any change to the file's bytes reruns the stages that read it.
    std::fs::write(
        dir.join("cube.obj"),
        CUBE_MM.replace("v 0 0 0\n", "v 0 0 0 \n"),
    )
    .unwrap();
    assert_eq!(
        run_file(&file, &cache).1.built(),
        3,
        "an edited mesh reruns its stages"
    );

    // A broken mesh is refused before anything runs, at the key that names it.
    std::fs::write(dir.join("cube.obj"), CUBE_MM.replace("f 5 6 7 8\n", "")).unwrap();
    let error = load_error(&file, &cache);
    assert!(
        error.contains("exp.yaml:2:21: part.mesh.file: mesh ")
            && error.contains("cube.obj: not closed"),
        "{error}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_binary_checks_the_peg_experiment_and_reports_bad_values_where_they_are() {
    let check = |sets: &[&str]| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"));
        cmd.args(["check", "experiments/peg.yaml"]);
        for s in sets {
            cmd.args(["--set", s]);
        }
        cmd.output().unwrap()
    };
    let ok = check(&[]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("17 stage instances"));

    let camera = check(&["render.camera=trian"]);
    let err = String::from_utf8_lossy(&camera.stderr);
    assert!(
        err.contains("`trian` is not a camera setup") && err.contains("did you mean `train`?"),
        "{err}"
    );

    let opening = check(&["gripper.opening=0.1"]);
    assert_eq!(opening.status.code(), Some(2));
    let err = String::from_utf8_lossy(&opening.stderr);
    assert!(
        err.contains("--set #1:1:17: gripper.opening: impossible gripper opening 0.1 m"),
        "{err}"
    );

    let degenerate = check(&["part.parts.0.shape.box.size=[0.1, 0, 0.01]"]);
    let err = String::from_utf8_lossy(&degenerate.stderr);
    assert!(
        err.contains("part.parts[0].shape: degenerate box: size y is 0"),
        "{err}"
    );

    let typo = check(&["pick.resting=most_probabel"]);
    let err = String::from_utf8_lossy(&typo.stderr);
    assert!(err.contains("did you mean `most_probable`?"), "{err}");
}

#[test]
fn a_placement_region_out_of_the_cameras_view_is_refused_by_check() {
    let dir = common::scratch("invisible");
    std::fs::write(dir.join("cube.obj"), CUBE_MM).unwrap();
    let text = format!(
        "{MESH_EXPERIMENT}cameras:\n  top: {{intrinsics: primesense, extrinsics: {{look_at: {{position: [0.5, 0, 0.7], target: [0.5, 0, 0]}}}}}}\n\
         render: {{camera: top, frames: 3, placement: {{x_range: [2.0, 2.1], y_range: [0, 0.1]}}}}\n"
    );
    let file = dir.join("exp.yaml");
    std::fs::write(&file, text).unwrap();
    // Refused before anything runs, where the region is written.
    let error = load_error(&file, &dir.join("cache"));
    assert!(
        error.contains("render.placement: the part at (2, 0), a corner of the placement region, is outside camera `top`'s 640 x 480 image"),
        "{error}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_finetune_stage_trains_in_the_worker_and_reruns_when_the_base_model_changes() {
    use orchestrate::model::{Architecture, Gqcnn};
    let dir = common::scratch("finetune");
    std::fs::write(dir.join("cube.obj"), CUBE_MM).unwrap();
    let arch = Architecture {
        filters: 8,
        fc: 32,
        ..Architecture::default()
    };
    let save_base = |seed| {
        Gqcnn::new(arch.clone(), seed)
            .unwrap()
            .save(&dir.join("base"), serde_json::json!({"seed": seed}))
            .unwrap()
    };
    save_base(1);
    let text = format!(
        "{MESH_EXPERIMENT}cameras:\n  top: {{intrinsics: primesense, extrinsics: {{look_at: {{position: [0.5, 0, 0.7], target: [0.5, 0, 0]}}}}}}\n\
         render: {{camera: top, frames: 4, placement: {{x_range: [0.45, 0.55], y_range: [-0.05, 0.05]}}}}\n\
         finetune: {{base_model: base, base_layer: conv2_2, train: {{epochs: 2, augment: {{symmetrize: false}}}}}}\n"
    );
    let file = dir.join("exp.yaml");
    std::fs::write(&file, text).unwrap();
    let cache = dir.join("cache");
    let (dag, report) = run_file(&file, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(report.built(), 6);

    let out = out_dir(&cache, &dag, "exp/finetune");
    let trained = TrainedOutput::at(&out);
    // The worker was granted the run's whole budget (two threads) and told libtorch so.
    let task = dag
        .graph
        .node_weights()
        .find(|t| t.label() == "exp/finetune")
        .unwrap();
    let store = orchestrate::engine::Store::open(&cache).unwrap();
    let log = std::fs::read_to_string(
        store
            .artifact_dir(&task.key)
            .join(orchestrate::engine::store::LOG),
    )
    .unwrap();
    assert!(
        log.contains("libtorch threads: 2 intra-op, 1 inter-op"),
        "{log}"
    );
    assert_eq!(store.manifest(&task.key).unwrap().threads, Some(2));
    let (tuned, meta) = Gqcnn::load(&trained.model()).unwrap();
    assert_eq!(meta.architecture, arch);
    assert_eq!(meta.provenance["base_provenance"]["seed"], 1);
    assert_eq!(
        meta.provenance["job"]["dataset_key"]
            .as_str()
            .unwrap()
            .len(),
        64
    );
    assert!(tuned.norm.im_mean > 0.5, "{:?}", tuned.norm);
    let curves = trained.curves().unwrap();
    assert_eq!(curves.epochs.len(), 2);
    let (base, _) = Gqcnn::load(&dir.join("base")).unwrap();
    assert!(
        tuned
            .param("conv1_2.weight")
            .equal(base.param("conv1_2.weight"))
    );

    let (_, again) = run_file(&file, &cache);
    assert_eq!(again.built(), 0);
    // New base weights: only the fine-tuning reruns.
    save_base(2);
    let (_, changed) = run_file(&file, &cache);
    assert_eq!(changed.built(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_misspelt_base_layer_is_reported_where_it_is_written() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"))
        .args(["check", "experiments/peg.yaml", "--set"])
        .arg("finetune={base_model: models/none, base_layer: conv2_3, train: {epochs: 1}}")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("finetune.base_layer: `conv2_3` is not a GQCNN layer")
            && err.contains("did you mean `conv2_"),
        "{err}"
    );
}

/// What loading (`check`) says about an experiment it refuses.
fn load_error(file: &Path, cache: &Path) -> String {
    let files = orchestrate::engine::FileHasher::open(cache.join("files.json"));
    match orchestrate::load::load(&orchestrate::stages::AssemblyPipeline, file, &[], &files) {
        Ok(_) => panic!("{} was accepted", file.display()),
        Err(e) => format!("{e:#}"),
    }
}

/// The error of the one failed stage instance of a run.
fn failure(report: &engine::Outcomes) -> String {
    let errors: Vec<&String> = report
        .outcomes
        .iter()
        .filter_map(|o| match o {
            engine::Outcome::Failed { error, .. } => Some(error),
            _ => None,
        })
        .collect();
    assert_eq!(errors.len(), 1, "{:?}", report.outcomes);
    errors[0].clone()
}

#[test]
fn a_scene_that_keeps_no_grasp_fails_its_sample_stage_with_the_counts() {
    let cache = common::scratch("no-grasp");
    // Approaches within a thousandth of a degree of vertical: none of the eight directions
    // tried about a jaw axis comes that near.
    let (dag, report) = common::run_file(
        Path::new("experiments/peg.yaml"),
        &[
            "pick.sampling.max_approach_angle_deg=0.001",
            "finetune=null",
            "evaluate=null",
        ],
        &cache,
    );
    let error = failure(&report);
    for part in [
        "scene `pick` kept no grasp: of ",
        "0 of those an approach clear of the table and the obstacles",
        "(`pick.sampling.max_approach_angle_deg`: 0.001 deg)",
    ] {
        assert!(error.contains(part), "{part:?} in {error}");
    }
    // Nothing of it is in the cache: a rerun tries again.
    let pick = dag.by_label("peg/sample.pick").unwrap();
    let store = engine::Store::open(&cache).unwrap();
    assert!(!store.contains(&dag.task(pick).key));
    // `show` says what failed, and the end of its log.
    let show = || {
        let out = common::server::orchestrate(&cache, &[])
            .args(["show", "peg/sample.pick"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8(out.stdout).unwrap()
    };
    let shown = show();
    for part in [
        "peg/sample.pick FAILED (key ",
        "scene `pick` kept no grasp",
        "log.txt (its last ",
    ] {
        assert!(shown.contains(part), "{part:?} in {shown}");
    }
    assert!(
        shown
            .lines()
            .any(|l| l.starts_with("  | ") && l.contains("failed after ")),
        "{shown}"
    );
    // Built since, it is the build that `show` shows.
    let (_, report) = common::run_targets(
        Path::new("experiments/peg.yaml"),
        &["finetune=null", "evaluate=null"],
        &cache,
        2,
        &["peg/sample.pick"],
    );
    assert!(report.ok(), "{:?}", report.outcomes);
    let shown = show();
    assert!(
        !shown.contains("FAILED") && shown.contains("\npeg/sample.pick (sample v"),
        "{shown}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn a_task_without_a_valid_grasp_fails_label_saying_how_near_it_came() {
    let cache = common::scratch("no-valid");
    // A tolerance no two sampled grasps meet.
    let (_, report) = common::run_file(
        Path::new("experiments/peg.yaml"),
        &[
            "label.tolerance={position_m: 0.00001, angle_deg: 0.01}",
            "finetune=null",
            "evaluate=null",
        ],
        &cache,
    );
    let error = failure(&report);
    for part in [
        "no pick grasp is valid: none of the ",
        "place grasp among 200 within 0.01 mm and 0.01 deg",
        "the nearest pairs: pick grasp ",
        "`label.method: feasibility`",
        "`place.part_pose`",
    ] {
        assert!(error.contains(part), "{part:?} in {error}");
    }
    // By the robot check, with links so fat that the arm hits whatever it comes near.
    let (_, report) = common::run_file(
        Path::new("experiments/peg.yaml"),
        &[
            "label.method=feasibility",
            "robot.margin=0.3",
            "finetune=null",
            "evaluate=null",
        ],
        &cache,
    );
    let error = failure(&report);
    assert!(
        error.contains("the robot task failed for all ") && error.contains("by step: grasp: "),
        "{error}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
