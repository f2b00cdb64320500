//! `plan FILE [TARGET...]`: every stage instance as cached or to run, why, and how long the
//! run is expected to take.

use std::io::Write;
use std::path::Path;

use anyhow::Result;
use serde_json::json;

use super::{Global, cores, print_json};
use crate::engine::{self, Dag, Decision, Pipeline, Store};

pub(super) fn plan<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    file: &Path,
    targets: &[String],
    json: bool,
) -> Result<()> {
    let (store, loaded) = global.open(pipeline, file, targets)?;
    print_plan(&loaded.dag, &store, json)
}

fn print_plan(dag: &Dag, store: &Store, json: bool) -> Result<()> {
    let plan = engine::plan(dag, store);
    if json {
        let tasks: Vec<_> = plan
            .iter()
            .map(|(i, d)| {
                let t = dag.task(*i);
                let mut entry = json!({
                    "label": t.label(),
                    "labels": t.labels,
                    "stage": t.stage.kind(),
                    "key": t.key,
                    "status": if matches!(d, Decision::Cached) { "cached" } else { "run" },
                });
                if let Decision::Run(reasons) = d {
                    entry["reasons"] = serde_json::to_value(reasons)?;
                }
                Ok(entry)
            })
            .collect::<Result<_>>()?;
        let to_run = plan
            .iter()
            .filter(|(_, d)| matches!(d, Decision::Run(_)))
            .count();
        let (expected, path) = expected_run(dag, store, &plan);
        return print_json(&json!({
            "tasks": tasks,
            "to_run": to_run,
            "cached": plan.len() - to_run,
            "expected": {
                "threads": cores(),
                "wall_seconds": expected.wall_seconds,
                "critical_path": path,
                "critical_path_seconds": expected.critical_seconds,
                "work_thread_seconds": expected.work_seconds,
            },
        }));
    }
    let mut out = std::io::stdout().lock();
    let mut to_run = 0;
    for (i, decision) in &plan {
        let t = dag.task(*i);
        let shared = if t.labels.len() > 1 {
            format!(" (+{} shared)", t.labels.len() - 1)
        } else {
            String::new()
        };
        match decision {
            Decision::Cached => writeln!(out, "cached  {}{shared}  {}", t.label(), t.key.short())?,
            Decision::Run(reasons) => {
                to_run += 1;
                let why: Vec<String> = reasons.iter().map(ToString::to_string).collect();
                writeln!(
                    out,
                    "run     {}{shared}  {}  because {}",
                    t.label(),
                    t.key.short(),
                    why.join("; ")
                )?
            }
        }
    }
    writeln!(out, "{to_run} to run, {} cached", plan.len() - to_run)?;
    if to_run > 0 {
        let (expected, path) = expected_run(dag, store, &plan);
        writeln!(
            out,
            "expected: {:.0} s on {} threads (critical path {:.0} s: {}; work {:.0} \
             thread-seconds); from the last builds' times, else the stages' estimates",
            expected.wall_seconds,
            cores(),
            expected.critical_seconds,
            path.join(" -> "),
            expected.work_seconds
        )?;
    }
    Ok(())
}

/// What running the tasks that `plan` would run is expected to take on this machine's cores,
/// and the labels along its critical path.
fn expected_run<'d>(
    dag: &'d Dag,
    store: &Store,
    plan: &[(petgraph::graph::NodeIndex, Decision)],
) -> (engine::critical::Expected, Vec<&'d str>) {
    let mut runs = vec![false; dag.len()];
    for (i, d) in plan {
        runs[i.index()] = matches!(d, Decision::Run(_));
    }
    let durations = engine::critical::durations(dag, store, &runs);
    let expected = engine::critical::expected(dag, &durations, &runs, cores());
    let path = expected
        .critical_path
        .iter()
        .map(|&i| dag.task(i).label())
        .collect();
    (expected, path)
}
