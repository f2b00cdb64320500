//! A tiny evaluation of the peg end to end through the command line: frames the networks never
//! saw, the shipped base GQCNN-2.0 planning on them in the worker, the robot check, and the
//! tables published to the reports folder; then what a change reruns, and the errors.

use std::path::Path;
use std::process::ExitCode;

use orchestrate::engine::Outcome;
use orchestrate::engine::Output;
use orchestrate::evaluate::Criterion;
use orchestrate::evaluate::{Step, summarise};
use orchestrate::stages::{EvaluationOutput, RenderOutput, ReportOutput, training_depth_offsets};
use parry3d_f64::math::{Pose3, Vector};

mod common;

use common::TINY_EVALUATION as TINY;

fn cli(cache: &Path, reports: &Path, sets: &[&str], command: &str) -> ExitCode {
    common::peg_cli(cache, reports, sets, command)
}

#[test]
fn a_tiny_evaluation_runs_end_to_end_and_a_robot_change_reruns_only_the_check() {
    let (cache, reports) = (
        common::scratch("eval-cache"),
        common::scratch("eval-reports"),
    );
    assert_eq!(cli(&cache, &reports, &TINY, "run"), ExitCode::SUCCESS);

    let (dag, report) = common::run_file(Path::new("experiments/peg.yaml"), &TINY, &cache);
    assert!(report.ok() && report.built() == 0, "{:?}", report.outcomes);
    let evaluation_dir = common::out_dir(&cache, &dag, "peg/evaluate.base.tiny");
    let record = EvaluationOutput::at(&evaluation_dir).record().unwrap();
    assert_eq!(record.trials.len(), 2);
    // Through the same JSON text as the record: serde_json's default float parsing is not
    // always correctly rounded (a Wilson bound of 1 in 2 comes back one ulp off).
    let summarised: orchestrate::evaluate::Summary =
        serde_json::from_str(&serde_json::to_string(&summarise(&record.trials)).unwrap()).unwrap();
    assert_eq!(record.summary, summarised);
    for t in &record.trials {
        assert!((1000..1002).contains(&t.frame));
        // The physical criterion asks more: it never passes where the geometric one fails.
        for (physical, geometric) in [
            (
                t.verdict(Criterion::PHYSICAL).pick,
                t.verdict(Criterion::GEOMETRIC).pick,
            ),
            (
                t.verdict(Criterion::PHYSICAL).place,
                t.verdict(Criterion::GEOMETRIC).place,
            ),
        ] {
            assert!(!physical || geometric, "{t:?}");
        }
        // The dynamic criterion is judged on every trial; where the robot cannot move it
        // fails where the geometric check stopped.
        let (dynamic, geometric) = (
            t.verdict(Criterion::DYNAMIC),
            t.verdict(Criterion::GEOMETRIC),
        );
        assert!(t.verdicts.contains_key(&Criterion::DYNAMIC), "{t:?}");
        if !geometric.place {
            assert_eq!(dynamic, geometric);
        }
        match t.verdict(Criterion::GEOMETRIC).failed {
            Some(Step::PLAN) => assert!(t.grasp.is_none()),
            failed => {
                let tcp = t.t_world_tcp.as_ref().expect("a planned grasp has a pose");
                // The peg lies within x 0.42-0.58, y -0.08-0.08 (its 10 cm long): the grasp
                // is on it, just above the table.
                let p = Vector::from(tcp.position);
                assert!(p.x > 0.35 && p.x < 0.65 && p.y.abs() < 0.15, "{p:?}");
                assert!(p.z > 0.0 && p.z < 0.05, "{p:?}");
                assert_eq!(
                    t.verdict(Criterion::GEOMETRIC).pick,
                    failed.is_none_or(|s| !s.is_pick())
                );
                assert_eq!(t.verdict(Criterion::GEOMETRIC).place, failed.is_none());
                let picture = EvaluationOutput::at(&evaluation_dir).trial_picture(t.frame);
                assert!(picture.is_file(), "{}", picture.display());
                assert!(t.quality.is_some_and(|q| (0.0..=1.0).contains(&q)));
            }
        }
    }
    // Published as the variant the `--set`s make, beside where the file's own would go.
    let published = reports.join(common::peg_variant(&TINY));
    assert!(!reports.join("peg").exists());
    let tables = std::fs::read_to_string(ReportOutput::at(&published).tables_file()).unwrap();
    assert!(tables.contains("### Two frames"), "{tables}");
    let (g, p) = (
        &record.summary.rates(Criterion::GEOMETRIC),
        &record.summary.rates(Criterion::PHYSICAL),
    );
    assert!(
        tables.contains(&format!(
            "| Shipped base | {:.2} ({}/2)",
            g.task.rate, g.task.successes
        )) && tables.contains(&format!("| {:.2} ({}/2)", p.task.rate, p.task.successes)),
        "{tables}"
    );
    // The contact sheet is published beside the tables, which show it.
    assert!(
        tables.contains("![Shipped base](sheets/base.tiny.png)"),
        "{tables}"
    );
    assert!(
        ReportOutput::at(&published)
            .sheet_file("base", "tiny")
            .is_file()
    );
    // The same as a page for a browser: the tables as HTML, the sheet shown.
    let page = std::fs::read_to_string(ReportOutput::at(&published).page_file()).unwrap();
    assert!(
        page.starts_with("<!DOCTYPE html>")
            && page.contains("<h3>Two frames</h3>")
            && page.contains("<td>Shipped base</td>")
            && page.contains("<img src=\"sheets/base.tiny.png\" alt=\"Shipped base\""),
        "{page}"
    );
    let csv = std::fs::read_to_string(ReportOutput::at(&published).csv_file()).unwrap();
    // A record per criterion and measure.
    assert_eq!(csv.lines().count(), 1 + 3 * 3);
    assert!(tables.contains("Task, dynamic"), "{tables}");

    // A safety margin on the arm changes the check, not the plans.
    let mut margin = TINY.to_vec();
    margin.push("robot.margin=0.005");
    let (dag, report) = common::run_file(Path::new("experiments/peg.yaml"), &margin, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let rebuilt: Vec<&str> = dag
        .graph
        .node_indices()
        .filter(|i| matches!(report.outcomes[i.index()], Outcome::Built { .. }))
        .map(|i| dag.task(i).label())
        .collect();
    assert_eq!(rebuilt.len(), 2, "{rebuilt:?}");
    assert!(rebuilt.contains(&"peg/evaluate.base.tiny") && rebuilt.contains(&"peg/report"));

    // So does the dynamic criterion's physics; the task's friction, its default, is the same
    // physics said twice, which moves nothing.
    for (set, rebuilds) in [
        ("evaluate.dynamics.grip_force_n=20", 2),
        ("evaluate.dynamics.friction=0.5", 0),
    ] {
        let mut physics = TINY.to_vec();
        physics.push(set);
        let (_, report) = common::run_file(Path::new("experiments/peg.yaml"), &physics, &cache);
        assert!(report.ok(), "{:?}", report.outcomes);
        assert_eq!(report.built(), rebuilds, "{set}: {:?}", report.outcomes);
    }

    // The table-normal approach: every hand straight down, whatever the camera,
    // with its jaw in the table plane, the plans and the check run again.
    let mut down = TINY.to_vec();
    down.push("evaluate.policy.approach=table_normal");
    let (dag, report) = common::run_file(Path::new("experiments/peg.yaml"), &down, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let record = EvaluationOutput::at(&common::out_dir(&cache, &dag, "peg/evaluate.base.tiny"))
        .record()
        .unwrap();
    let poses: Vec<Pose3> = record
        .trials
        .iter()
        .filter_map(|t| t.t_world_tcp.as_ref().map(Pose3::from))
        .collect();
    assert!(!poses.is_empty(), "{:?}", record.trials);
    for t in poses {
        let (y, z) = (t.rotation * Vector::Y, t.rotation * Vector::Z);
        assert!((z - Vector::new(0.0, 0.0, -1.0)).length() < 1e-9, "{z}");
        assert!(y.z.abs() < 1e-9, "{y}");
    }

    // depth_range: training: the search's depths are the training frames' valid grasps'.
    let mut from_data = TINY.to_vec();
    from_data.push("evaluate.policy.depth_range=training");
    let (dag, report) = common::run_file(Path::new("experiments/peg.yaml"), &from_data, &cache);
    assert!(report.ok(), "{:?}", report.outcomes);
    let training = common::out_dir(&cache, &dag, "peg/render");
    let [lo, hi] = training_depth_offsets(&RenderOutput::at(&training), 0.05).unwrap();
    assert!(
        hi > 0.002,
        "deeper than the 0-2 mm the peg sets by hand: {lo} {hi}"
    );
    let job: serde_json::Value = serde_json::from_slice(
        // Beside the output folder: the job names the cache's folders, no part of the artifact.
        &std::fs::read(
            common::out_dir(&cache, &dag, "peg/policy.base.tiny").with_file_name("plan-job.json"),
        )
        .unwrap(),
    )
    .unwrap();
    // To the last bits but one: serde_json's default float parsing is not always correctly
    // rounded.
    let range = &job["policy"]["sampler"]["depth_offsets_m"];
    for (i, want) in [lo, hi].into_iter().enumerate() {
        let got = range[i].as_f64().unwrap();
        assert!((got - want).abs() < 1e-15, "{range} against {lo} {hi}");
    }
    std::fs::remove_dir_all(&cache).unwrap();
    std::fs::remove_dir_all(&reports).unwrap();
}

/// The error `check` reports for the peg with these overrides.
fn check_error(sets: &[&str]) -> String {
    let cache = common::scratch("eval-check");
    let files = orchestrate::engine::FileHasher::open(cache.join("files.json"));
    let err = common::load(Path::new("experiments/peg.yaml"), sets, &files)
        .err()
        .expect("an error");
    format!("{err:#}")
}

#[test]
fn bad_evaluations_are_named() {
    let err =
        check_error(&["evaluate.sets=[{name: s, camera: train, frames: 5, first_frame: 18}]"]);
    assert!(
        err.contains(
            "evaluate.sets[0].first_frame: frames 18..23 overlap the training frames 0..20"
        ),
        "{err}"
    );
    let err = check_error(&["evaluate.models=[{name: m, model: {folder: models/gqcnn-2.0-base}}]"]);
    assert!(
        err.contains("evaluate.models[0]: model `m` is a model folder and needs `crop_size`"),
        "{err}"
    );
    let err = check_error(&["finetune=null"]);
    assert!(
        err.contains(
            "evaluate.models[1].model: model `finetuned` is the fine-tuned network, but the \
             experiment has no `finetune`"
        ),
        "{err}"
    );
    let err =
        check_error(&["evaluate.sets=[{name: s, camera: tarin, frames: 5, first_frame: 100}]"]);
    assert!(err.contains("did you mean `train`?"), "{err}");
    let err =
        check_error(&["evaluate.sets=[{name: a.b, camera: train, frames: 5, first_frame: 100}]"]);
    assert!(
        err.contains("evaluate.sets[0].name: `a.b`: use letters"),
        "{err}"
    );
    // The wiring's own errors are located too: at the second `s`, in the --set that wrote it.
    let err = check_error(&[
        "evaluate.sets=[{name: s, camera: train, frames: 5, first_frame: 100}, \
         {name: s, camera: other, frames: 5, first_frame: 200}]",
    ]);
    assert!(
        err.contains("--set #1:")
            && err.contains("evaluate.sets[1].name: `s` appears twice in `sets`"),
        "{err}"
    );
    let err = check_error(&["evaluate.policy.elite_fraction=0"]);
    assert!(
        err.contains("evaluate.policy.elite_fraction: must be in (0, 1]"),
        "{err}"
    );
}

#[test]
fn report_beside_a_failed_evaluation_writes_what_built_and_names_the_failure() {
    let (cache, reports) = (
        common::scratch("half-failed-cache"),
        common::scratch("half-failed-reports"),
    );
    // A second model whose weights are cut short: its plans fail in the worker.
    let broken = cache.join("broken-model");
    std::fs::create_dir_all(&broken).unwrap();
    for f in ["manifest.json", "model.json"] {
        std::fs::copy(Path::new("models/gqcnn-2.0-base").join(f), broken.join(f)).unwrap();
    }
    std::fs::write(
        broken.join("weights.safetensors"),
        b"not a safetensors file",
    )
    .unwrap();
    let models = format!(
        "evaluate.models=[{{name: base, title: Shipped base, model: {{folder: \
         models/gqcnn-2.0-base}}, crop_size: 96}}, {{name: broken, title: Broken, model: \
         {{folder: {}}}, crop_size: 96}}]",
        broken.display()
    );
    let mut sets: Vec<&str> = TINY.to_vec();
    sets[1] = &models;
    let orchestrate = |command: &str, extra: &[&str]| {
        common::server::orchestrate(&cache, &sets)
            .arg("--reports")
            .arg(&reports)
            .args([command, "experiments/peg.yaml"])
            .args(extra)
            .output()
            .unwrap()
    };
    let run = orchestrate("run", &["--keep-going"]);
    assert_eq!(run.status.code(), Some(1), "{run:?}");
    let report = orchestrate("report", &[]);
    let err = String::from_utf8_lossy(&report.stderr);
    assert_eq!(report.status.code(), Some(1), "{err}");
    let stem = common::peg_variant(&sets);
    assert!(
        err.contains(&format!(
            "{stem}/report is partial, without: {stem}/evaluate.broken.tiny"
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!("{stem}/policy.broken.tiny FAILED: ")) && err.contains("log: "),
        "{err}"
    );
    assert!(!err.contains("builds them"), "{err}");
    // What built is tabled, and the page names what did not.
    let tables =
        std::fs::read_to_string(ReportOutput::at(&reports.join(&stem)).tables_file()).unwrap();
    assert!(
        tables.contains("| Shipped base |")
            && !tables.contains("| Broken |")
            && tables.contains("**Not built yet**: Broken on Two frames."),
        "{tables}"
    );
    assert!(
        ReportOutput::at(&reports.join(&stem))
            .sheet_file("base", "tiny")
            .is_file()
    );
    let _ = std::fs::remove_dir_all(&cache);
    let _ = std::fs::remove_dir_all(&reports);
}
