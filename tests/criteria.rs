//! A criterion is data: a judge registered from outside the crate, with no code of its own in
//! any output, is judged on every trial and shown by every table, sheet, plot, sweep,
//! episode and recording; registering it reruns the evaluations and what reads them, nothing
//! before them.

use std::collections::BTreeSet;
use std::path::Path;

use orchestrate::engine::Output;
use orchestrate::engine::scheduler::Outcome;
use orchestrate::evaluate::{Criterion, Grasp, Judge, Judgement, Step, Verdict, Verdicts};
use orchestrate::report::sweep;
use orchestrate::stages::{EpisodesOutput, EvaluationOutput, ReportOutput};

mod common;

/// Placed where the paper's criterion places and the pads stop less than 2 cm apart.
struct Narrow;

const NARROW: Criterion = Criterion::named("narrow");

impl Judge for Narrow {
    fn criterion(&self) -> Criterion {
        NARROW
    }

    fn judge(&self, grasp: &Grasp, before: &Verdicts) -> anyhow::Result<Judgement> {
        let geometric = &before[&Criterion::GEOMETRIC];
        if !geometric.place || grasp.width < 0.02 {
            return Ok(geometric.clone().into());
        }
        Ok(Verdict {
            pick: false,
            place: false,
            failed: Some(Step::CLOSE),
            cause: Some("wider than 2 cm".to_string()),
            reason: Some(format!("the pads stop {:.1} mm apart", grasp.width * 1e3)),
        }
        .into())
    }
}

fn read(file: &Path) -> String {
    std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

/// The messages on `/log` in a recording.
fn logs(recording: &Path) -> Vec<String> {
    let bytes = std::fs::read(recording).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/log")
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .collect()
}

#[test]
fn a_registered_judge_is_judged_on_every_trial_and_shown_by_every_output() {
    let file = Path::new("experiments/assembly.yaml");
    let cache = common::scratch("criteria");
    let (dag, before) = common::run_file(file, &common::ASSEMBLY_SWEEP, &cache);
    assert!(before.ok(), "{:?}", before.outcomes);
    let out = |dag: &orchestrate::engine::Dag, label: &str| common::out_dir(&cache, dag, label);
    let evaluations: Vec<String> = dag
        .graph
        .node_weights()
        .filter(|t| t.stage.kind() == "evaluate")
        .map(|t| t.label().to_string())
        .collect();
    assert_eq!(evaluations.len(), 6, "{evaluations:?}");
    let tiles_before: Vec<Vec<u8>> = evaluations
        .iter()
        .map(|l| std::fs::read(EvaluationOutput::at(&out(&dag, l)).trial_picture(1000)).unwrap())
        .collect();

    let variant = "assembly[iterations=1]";
    let report_label = format!("{variant}@block/report");
    let sweep_label = "assembly/sweep-report";
    let tables = ReportOutput::at(&out(&dag, &report_label)).tables_file();
    let sweep_md = out(&dag, sweep_label).join(sweep::MARKDOWN);
    for file in [tables, sweep_md] {
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(!text.contains("narrow"), "{}", file.display());
    }

    orchestrate::evaluate::register(&Narrow);
    assert_eq!(Criterion::all().last(), Some(&NARROW));
    let (dag, after) = common::run_file(file, &common::ASSEMBLY_SWEEP, &cache);
    assert!(after.ok(), "{:?}", after.outcomes);
    let rebuilt: BTreeSet<&str> = dag
        .graph
        .node_indices()
        .filter(|i| matches!(after.outcomes[i.index()], Outcome::Built { .. }))
        .map(|i| dag.task(i).stage.kind())
        .collect();
    assert_eq!(
        rebuilt,
        BTreeSet::from(["episodes", "evaluate", "report", "sweep-report"]),
        "only what judges and what reads the judgements"
    );

    for (label, tile_before) in evaluations.iter().zip(&tiles_before) {
        let evaluation = EvaluationOutput::at(&out(&dag, label));
        let record = evaluation.record().unwrap();
        for t in &record.trials {
            assert!(t.verdicts.contains_key(&NARROW), "{label}: {t:?}");
            assert_eq!(
                t.verdict(NARROW).place,
                t.verdict(Criterion::GEOMETRIC).place && t.width.is_some_and(|w| w < 0.02),
                "{label}: {t:?}"
            );
        }
        assert!(record.summary.rates.contains_key(&NARROW), "{label}");
        // The tile spells one line per criterion: a line more.
        let tile = std::fs::read(evaluation.trial_picture(1000)).unwrap();
        assert_ne!(&tile, tile_before, "{label}'s tile");
        let logs = logs(&evaluation.recording());
        assert_eq!(logs.len(), record.trials.len(), "{label}: {logs:?}");
        assert!(
            logs.iter().all(|m| m.contains("narrow")),
            "{label}'s recording: {logs:?}"
        );
    }
    let report = ReportOutput::at(&out(&dag, &report_label));
    assert!(read(&report.tables_file()).contains("Task, narrow"));
    assert!(read(&report.tables_file()).contains("| Tiny base | narrow |"));
    assert!(read(&report.csv_file()).contains(",narrow,task,"));
    assert!(read(&report.page_file()).contains("Task, narrow"));

    let episodes = EpisodesOutput::at(&out(&dag, &format!("{variant}/episodes")));
    assert!(
        episodes
            .entries()
            .unwrap()
            .iter()
            .any(|e| e.criterion == NARROW),
        "an episodes entry under the new criterion"
    );
    assert!(episodes.table().unwrap().contains("(narrow) |"));

    let sweep = out(&dag, sweep_label);
    for page in [sweep::MARKDOWN, sweep::HTML] {
        assert!(read(&sweep.join(page)).contains("Task, narrow"), "{page}");
    }
    assert!(read(&sweep.join(sweep::CSV)).contains(",narrow,task,"));
    let plots: Vec<String> = std::fs::read_dir(sweep.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    assert!(!plots.is_empty());
    assert!(plots.iter().all(|svg| svg.contains("narrow")));
    let _ = std::fs::remove_dir_all(&cache);
}
