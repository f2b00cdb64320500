//! An assembly of several parts in assembly order (`experiments/assembly.yaml`): one step per
//! part, labelled `assembly@<part>/...`, each place scene holding the fixture and exactly the
//! parts placed before it.

use std::path::Path;

use orchestrate::engine::{FileHasher, Output};
use orchestrate::evaluate::Criterion;

mod common;

const FILE: &str = "experiments/assembly.yaml";

/// The names of the obstacles in a step's place scene, as its `label` key covers them (the
/// example labels by the robot check, which stands in the place scene itself).
fn place_obstacles(dag: &orchestrate::engine::Dag, step: &str) -> Vec<String> {
    let label = format!("assembly@{step}/label");
    let task = dag.task(dag.by_label(&label).unwrap_or_else(|| panic!("no {label}")));
    let params = task.stage.params();
    params["feasibility"]["place"]["place"]["obstacles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn each_step_samples_and_labels_its_part_among_the_fixture_and_the_earlier_parts() {
    let cache = common::scratch("assembly");
    let (dag, report) = common::run_file(
        Path::new(FILE),
        &["render=null", "finetune=null", "evaluate=null"],
        &cache,
    );
    assert!(report.ok(), "{:?}", report.outcomes);
    assert_eq!(
        report.built(),
        12,
        "sample.pick, label, label.alone and the isolation comparison, of three steps (the \
         robot check samples no place grasps)"
    );
    assert_eq!(place_obstacles(&dag, "block"), ["platform"]);
    assert_eq!(place_obstacles(&dag, "peg"), ["platform", "block"]);
    assert_eq!(
        place_obstacles(&dag, "collar"),
        ["platform", "block", "peg"]
    );
    // The block is a mesh: its file enters the later steps' place scenes by content.
    let peg_place = dag.task(dag.by_label("assembly@peg/label").unwrap());
    assert!(
        peg_place.inputs.iter().any(|i| i.role == "obstacle.block"),
        "{:?}",
        peg_place.inputs.iter().map(|i| &i.role).collect::<Vec<_>>()
    );
    for step in ["block", "peg", "collar"] {
        let labels = orchestrate::stages::LabelOutput::at(&common::out_dir(
            &cache,
            &dag,
            &format!("assembly@{step}/label"),
        ))
        .labels()
        .unwrap();
        assert!(!labels.valid.is_empty(), "{step}: no valid pick grasp");
    }
    // The same pick grasps with each part alone: the peg standing in the collar's hole takes
    // away a grasp of the collar with a finger inside it.
    let cost = |step: &str| {
        orchestrate::stages::IsolationOutput::at(&common::out_dir(
            &cache,
            &dag,
            &format!("assembly@{step}/isolation"),
        ))
        .cost()
        .unwrap()
    };
    let collar = cost("collar");
    assert!(collar.taken_away.successes > 0, "{}", collar.sentence());
    // Judged by the robot check, the scene only adds bodies: what is valid in it is valid alone.
    for step in ["block", "peg", "collar"] {
        let c = cost(step);
        assert_eq!(c.valid_only_in_scene, 0, "{step}: {}", c.sentence());
    }
    // The comparison counts the two labellings it read: the step's own, and the one alone.
    for step in ["block", "peg", "collar"] {
        let c = cost(step);
        let valid = |name: &str| {
            orchestrate::stages::LabelOutput::at(&common::out_dir(
                &cache,
                &dag,
                &format!("assembly@{step}/{name}"),
            ))
            .labels()
            .unwrap()
            .valid
            .len()
        };
        assert_eq!(
            (c.valid_in_scene, c.valid_alone),
            (valid("label"), valid("label.alone")),
            "{step}"
        );
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// A product of ten parts, each a box stacked on the one before, passes `check` with ten steps.
#[test]
fn a_ten_part_assembly_loads_as_ten_steps() {
    let dir = common::scratch("assembly-ten");
    let mut parts = String::new();
    for i in 0..10 {
        let relative = if i == 0 {
            "pose: {position: [0, 0, 0.11]}".to_string()
        } else {
            format!(
                "relative_to: p{}\n      pose: {{position: [0, 0, 0.02]}}",
                i - 1
            )
        };
        parts.push_str(&format!(
            "    - name: p{i}\n      part: {{parts: [{{shape: {{box: {{size: [0.04, 0.04, 0.02]}}}}}}]}}\n      {relative}\n      pick: {{sampling: {{runs: 1, grasps_per_run: 2}}}}\n      place_sampling: {{runs: 1, grasps_per_run: 2}}\n"
        ));
    }
    let file = dir.join("ten.yaml");
    std::fs::write(
        &file,
        format!(
            "seed: 1\nassembly:\n  pose: {{position: [0.5, 0.3, 0]}}\n  fixture: [{{name: platform, size: [0.2, 0.2, 0.1], pose: {{position: [0, 0, 0.05]}}}}]\n  parts:\n{parts}"
        ),
    )
    .unwrap();
    let files = FileHasher::open(dir.join("files.json"));
    let loaded = common::load(&file, &[], &files).unwrap();
    let steps: std::collections::BTreeSet<String> = loaded
        .dag
        .graph
        .node_weights()
        .map(|t| t.label().split('/').next().unwrap().to_string())
        .collect();
    assert_eq!(steps.len(), 10, "{steps:?}");
    assert!(steps.contains("ten@p9"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The three steps on little work (the digests fixture's sizes), then the episodes: each model
/// and set has the assembly's row, under both criteria, consistent with the steps' own trials.
#[test]
fn the_episodes_chain_every_steps_trials_in_assembly_order() {
    let cache = common::scratch("assembly-episodes");
    let sets = [
        "render.frames=4",
        "finetune.train.epochs=1",
        "finetune.base_model=tests/fixtures/tiny-gqcnn",
        "evaluate.models=[{name: base, model: {folder: tests/fixtures/tiny-gqcnn}, crop_size: 64}, {name: tuned, model: finetuned}, {name: one, model: assembly}]",
        "evaluate.sets=[{name: tiny, camera: train, frames: 3, first_frame: 1000}]",
        "evaluate.policy.seed_samples=40",
        "evaluate.policy.samples_per_iteration=10",
        "evaluate.policy.iterations=1",
    ];
    let (dag, report) = common::run_file(Path::new(FILE), &sets, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let out = orchestrate::stages::EpisodesOutput::at(&common::out_dir(
        &cache,
        &dag,
        "assembly/episodes",
    ));
    let entries = out.entries().unwrap();
    assert_eq!(entries.len(), 9, "three models, one set, three criteria");
    // One network over every step: trained on the steps' datasets together, each step's
    // split kept, and planning at each step on that step's frames.
    let build = |label: &str| {
        orchestrate::stages::BuildOutput::at(&common::out_dir(&cache, &dag, label))
            .record()
            .unwrap()
            .dataset
    };
    let merged = build("assembly/build.steps");
    let steps = ["block", "peg", "collar"].map(|s| build(&format!("assembly@{s}/build")));
    assert_eq!(
        merged.datapoints,
        steps.iter().map(|d| d.datapoints).sum::<usize>()
    );
    assert_eq!(merged.val, steps.iter().map(|d| d.val).sum::<usize>());
    assert_eq!(
        merged.positives,
        steps.iter().map(|d| d.positives).sum::<usize>()
    );
    for step in ["block", "peg", "collar"] {
        let label = format!("assembly/evaluate.one.tiny@{step}");
        let task = dag
            .graph
            .node_weights()
            .find(|t| t.labels.contains(&label))
            .unwrap_or_else(|| panic!("no {label}"));
        let inputs: Vec<String> = task
            .inputs
            .iter()
            .filter_map(|i| match i.from {
                orchestrate::engine::dag::InputFrom::Task(g) => Some(dag.graph[g].labels.clone()),
                _ => None,
            })
            .flatten()
            .collect();
        assert!(
            inputs.contains(&format!("assembly@{step}/render.tiny")),
            "{inputs:?}"
        );
    }
    for e in &entries {
        let steps: Vec<&str> = e.episodes.steps.iter().map(|(s, _)| s.as_str()).collect();
        assert_eq!(steps, ["block", "peg", "collar"]);
        assert_eq!(e.episodes.episodes.len(), 3);
        let built = e.episodes.assembly.successes;
        assert!(e.alone.iter().all(|(_, r)| r.successes >= built), "{e:?}");
        for ep in &e.episodes.episodes {
            assert_eq!(ep.frames, [1000 + ep.frames[0] - 1000; 3]);
            assert_eq!(ep.failed_at.is_none(), ep.placed == 3, "{ep:?}");
        }
    }
    let table = out.table().unwrap();
    assert!(
        table.contains("| **the assembly** (every step, in order) |"),
        "{table}"
    );
    for c in Criterion::all() {
        assert!(table.contains(&format!("({}) |", c.name())), "{table}");
    }
    assert!(
        table.contains("### What the assembly order takes away"),
        "{table}"
    );
    // The robot's episodes on one time line: per episode the steps it attempted, each trial
    // starting with its depth image, the time never going back, and each step's log line
    // naming its model and set.
    for e in entries
        .iter()
        .filter(|e| e.criterion == Criterion::EXECUTED)
    {
        let bytes = std::fs::read(out.recording(&e.model, &e.set)).unwrap();
        let (mut images, mut logs, mut last) = (0, 0, 0);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert!(m.log_time >= last, "time goes back at {}", m.log_time);
            last = m.log_time;
            match m.channel.topic.as_str() {
                "/camera/depth" => images += 1,
                "/log" => logs += 1,
                _ => {}
            }
        }
        let attempted: usize = e
            .episodes
            .episodes
            .iter()
            .map(|ep| ep.placed + usize::from(ep.failed_at.is_some()))
            .sum();
        assert_eq!((images, logs), (attempted, attempted), "{}", e.model);
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// The world-frame bounding box of a part at `t_world_object`.
fn world_box(
    solid: &orchestrate::scene::Solid,
    t_world_object: &parry3d_f64::math::Pose3,
) -> [[f64; 3]; 2] {
    let mut b = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    for t in solid.surface_triangles(t_world_object) {
        for v in t {
            for k in 0..3 {
                b[0][k] = b[0][k].min(v[k]);
                b[1][k] = b[1][k].max(v[k]);
            }
        }
    }
    b
}

/// `experiments/assembly-cad.yaml` reads the three parts from one mesh each in the assembled
/// frame; `experiments/assembly.yaml` writes them by hand (a mesh centred on its frame, and
/// primitives posed relative to earlier parts). The steps agree: the same parts in the same
/// order, each where the other puts it, on the table and in the assembly, among the same
/// obstacles.
#[test]
fn a_cad_export_gives_the_poses_of_the_assembly_written_by_hand() {
    use orchestrate::scene::rest_on_table;
    let steps = |file: &str| {
        orchestrate::spec::load::<orchestrate::stages::Experiment>(Path::new(file), &[]).unwrap()[0]
            .experiment
            .steps()
            .unwrap()
    };
    let by_hand = steps(FILE);
    let exported = steps("experiments/assembly-cad.yaml");
    let names = |s: &[(String, orchestrate::stages::Experiment)]| -> Vec<String> {
        s.iter().map(|(n, _)| n.clone()).collect()
    };
    assert_eq!(names(&exported), names(&by_hand));
    let near = |a: [[f64; 3]; 2], b: [[f64; 3]; 2], what: &str| {
        for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
            assert!((x - y).abs() < 1e-9, "{what}: {a:?} against {b:?}");
        }
    };
    for ((name, hand), (_, cad)) in by_hand.iter().zip(&exported) {
        let solid = |e: &orchestrate::stages::Experiment| e.part.as_ref().unwrap().solid().unwrap();
        let (hand_solid, cad_solid) = (solid(hand), solid(cad));
        fn place(e: &orchestrate::stages::Experiment) -> &orchestrate::stages::PlaceSpec {
            e.place.as_ref().unwrap()
        }
        near(
            world_box(&hand_solid, &place(hand).part_pose.to_pose()),
            world_box(&cad_solid, &place(cad).part_pose.to_pose()),
            &format!("{name} assembled"),
        );
        // On the table the yaw is a convention of the object frame; the face it rests on is
        // not: the same bottom and top, and the centre of mass where the pick puts it, each
        // part in the pose its file asks for (the block standing in both; an exported part's
        // `first_valid` as first tried).
        let on_table = |s: &orchestrate::scene::Solid, e: &orchestrate::stages::Experiment| {
            let resting = e.pick.as_ref().unwrap().resting().first_tried();
            let t = rest_on_table(s, &resting, [0.5, 0.0]).unwrap();
            let com = t * s.mass_properties().com;
            let b = world_box(s, &t);
            [[b[0][2], b[1][2], com.z], [com.x, com.y, 0.0]]
        };
        near(
            on_table(&hand_solid, hand),
            on_table(&cad_solid, cad),
            &format!("{name} on the table (bottom, top, centre of mass)"),
        );
        let obstacles = |e: &orchestrate::stages::Experiment| -> Vec<String> {
            place(e).obstacles.iter().map(|o| o.name.clone()).collect()
        };
        assert_eq!(obstacles(cad), obstacles(hand), "{name}");
    }
    // The mesh that is centred on its frame already assembles at exactly its hand-written pose.
    assert_eq!(
        exported[0].1.place.as_ref().unwrap().part_pose,
        by_hand[0].1.place.as_ref().unwrap().part_pose
    );
}

/// An export's mistakes are refused where they are written: a name that is no mesh of the
/// folder, and a mesh of the folder that is in no step.
#[test]
fn a_cad_exports_order_is_checked_against_its_folder() {
    let dir = common::scratch("assembly-cad-order");
    let write = |name: &str, order: &str| {
        let file = dir.join(name);
        std::fs::write(
            &file,
            std::fs::read_to_string("experiments/assembly-cad.yaml")
                .unwrap()
                .replace(
                    "include: assembly.yaml",
                    &format!(
                        "include: {}",
                        std::fs::canonicalize(FILE).unwrap().display()
                    ),
                )
                .replace(
                    "folder: parts/assembly-export",
                    &format!(
                        "folder: {}",
                        std::fs::canonicalize("experiments/parts/assembly-export")
                            .unwrap()
                            .display()
                    ),
                )
                .replace("order: [block, peg, collar]", order),
        )
        .unwrap();
        let err = orchestrate::spec::load::<orchestrate::stages::Experiment>(&file, &[])
            .map_err(|e| e.to_string())
            .and_then(|v| v[0].experiment.steps().map_err(|e| format!("{e:#}")))
            .unwrap_err();
        err
    };
    let misspelt = write("misspelt.yaml", "order: [block, pge, collar]");
    assert!(
        misspelt.contains("assembly.export.order[1]") && misspelt.contains("did you mean `peg`?"),
        "{misspelt}"
    );
    let short = write("short.yaml", "order: [block, peg]");
    assert!(
        short.contains("assembly.export.order") && short.contains("the mesh `collar`"),
        "{short}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sweep over an assembly: its report has a row per step of every variant, each that step's
/// own report, and the whole assembly's row, its episodes.
#[test]
fn a_sweep_of_an_assembly_reports_every_step_and_the_whole_assembly() {
    let cache = common::scratch("assembly-sweep");
    let sets = common::ASSEMBLY_SWEEP;
    let (dag, report) = common::run_file(Path::new(FILE), &sets, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let page = common::out_dir(&cache, &dag, "assembly/sweep-report");
    let csv = std::fs::read_to_string(page.join(orchestrate::report::sweep::CSV)).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(
        header[..7],
        [
            "variant",
            "evaluate.policy.iterations",
            "step",
            "set",
            "model",
            "criterion",
            "measure"
        ]
    );
    // (variant, step, criterion, measure) -> (successes, trials)
    let rows: Vec<(String, String, String, String, (usize, usize))> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse().unwrap();
            (
                f[0].into(),
                f[2].into(),
                f[5].into(),
                f[6].into(),
                (n(7), n(8)),
            )
        })
        .collect();
    for iterations in [1, 2] {
        let variant = format!("assembly[iterations={iterations}]");
        let row = |step: &str, criterion: &str, measure: &str| {
            let label = if step == "the assembly" {
                variant.clone()
            } else {
                format!("{variant}@{step}")
            };
            let found: Vec<_> = rows
                .iter()
                .filter(|r| r.0 == label && r.1 == step && r.2 == criterion && r.3 == measure)
                .collect();
            assert_eq!(
                found.len(),
                1,
                "{label} {step} {criterion} {measure}: {csv}"
            );
            found[0].4
        };
        for step in ["block", "peg", "collar"] {
            let own = orchestrate::stages::ReportOutput::at(&common::out_dir(
                &cache,
                &dag,
                &format!("{variant}@{step}/report"),
            ))
            .summaries()
            .unwrap();
            let g = &own[0].summary.rates(Criterion::GEOMETRIC);
            for (measure, rate) in [("task", &g.task), ("pick", &g.pick), ("place", &g.place)] {
                assert_eq!(
                    row(step, "geometric", measure),
                    (rate.successes, rate.trials)
                );
            }
        }
        let episodes = orchestrate::stages::EpisodesOutput::at(&common::out_dir(
            &cache,
            &dag,
            &format!("{variant}/episodes"),
        ))
        .entries()
        .unwrap();
        for e in &episodes {
            let built = e.episodes.assembly;
            assert_eq!(
                row("the assembly", e.criterion.name(), "task"),
                (built.successes, built.trials)
            );
        }
        // A whole assembly has no pick or place rate of its own.
        assert!(
            !rows.iter().any(|r| r.1 == "the assembly" && r.3 != "task"),
            "{csv}"
        );
    }
    let md = std::fs::read_to_string(page.join(orchestrate::report::sweep::MARKDOWN)).unwrap();
    assert!(
        md.contains("| 1 | the assembly | tiny | Tiny base |") && md.contains("| - | - |"),
        "{md}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
