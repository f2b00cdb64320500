//! The engine end to end, in process: caching, recomputation, sharing, errors.

mod testbed;

use std::path::Path;

use orchestrate::engine::{self, Dag, Decision, FileHasher, Options, Outcome, Reason, Store};
use orchestrate::spec;
use testbed::{Fixture, Testbed, fixture, runs, scratch, write};

fn dag(file: &Path, cache: &Path, sets: &[&str]) -> anyhow::Result<Dag> {
    let sets = spec::parse_sets(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())?;
    let files = FileHasher::open(cache.join("files.json"));
    let dag = orchestrate::load::load(&Testbed, file, &sets, &files)?.dag;
    files.save()?;
    Ok(dag)
}

fn run(file: &Path, cache: &Path, sets: &[&str]) -> engine::Outcomes {
    let dag = dag(file, cache, sets).unwrap();
    let store = Store::open(cache).unwrap();
    engine::scheduler::run(
        &dag,
        &store,
        &Options {
            jobs: 2,
            keep_going: false,
            order: Default::default(),
        },
        &engine::Quiet,
    )
}

const CHAIN: &str = "runlog: runs.log
stages:
  sample: {params: {runs: 3}}
  label: {after: [sample], params: {threshold_mm: 5}}
  render: {after: [sample], params: {frames: 2}}
  build: {after: [label, render], params: {crop: 128}}
";

#[test]
fn an_unchanged_second_run_executes_zero_stages() {
    let Fixture { dir, file, cache } = fixture("noop", CHAIN);
    let first = run(&file, &cache, &[]);
    assert_eq!((first.built(), first.cached()), (4, 0));
    let second = run(&file, &cache, &[]);
    assert_eq!((second.built(), second.cached()), (0, 4));
    assert_eq!(runs(&dir.join("runs.log")).len(), 4);
}

#[test]
fn changing_one_parameter_reruns_exactly_what_is_downstream() {
    let Fixture { dir, file, cache } = fixture("downstream", CHAIN);
    run(&file, &cache, &[]);
    let before = runs(&dir.join("runs.log")).len();
    let report = run(&file, &cache, &["stages.label.params.threshold_mm=4"]);
    assert_eq!((report.built(), report.cached()), (2, 2));
    let rerun: Vec<String> = runs(&dir.join("runs.log"))[before..]
        .iter()
        .map(|l| l.split(' ').next().unwrap().to_string())
        .collect();
    assert_eq!(rerun, ["label", "build"]);
}

#[test]
fn plan_says_which_parameter_changed() {
    let Fixture { file, cache, .. } = fixture("reasons", CHAIN);
    run(&file, &cache, &[]);
    let dag = dag(&file, &cache, &["stages.render.params.frames=20"]).unwrap();
    let store = Store::open(&cache).unwrap();
    let plan = engine::plan(&dag, &store);
    let why = |label: &str| {
        plan.iter()
            .find(|(i, _)| dag.task(*i).label() == label)
            .map(|(_, d)| d.clone())
            .unwrap()
    };
    assert_eq!(why("exp/sample"), Decision::Cached);
    assert_eq!(
        why("exp/render"),
        Decision::Run(vec![Reason::Param {
            path: "params.frames".into(),
            old: 2.into(),
            new: 20.into()
        }])
    );
    assert_eq!(
        why("exp/build"),
        Decision::Run(vec![Reason::Input {
            role: "render".into()
        }])
    );
}

/// A label's trace follows the artifact it stands for now, built or found built: after the
/// file is changed and changed back, `show` and `plan` speak of the cached build again.
#[test]
fn a_label_found_built_again_points_at_that_build() {
    let Fixture { dir, file, cache } = fixture("cached-trace", CHAIN);
    run(&file, &cache, &[]);
    write(&dir, "exp.yaml", &CHAIN.replace("frames: 2", "frames: 20"));
    assert_eq!(run(&file, &cache, &[]).built(), 2);
    write(&dir, "exp.yaml", CHAIN);
    let back = run(&file, &cache, &[]);
    assert_eq!((back.built(), back.cached()), (0, 4));
    let dag = dag(&file, &cache, &[]).unwrap();
    let store = Store::open(&cache).unwrap();
    let render = (0..dag.len())
        .map(|i| dag.task(petgraph::graph::NodeIndex::new(i)))
        .find(|t| t.label() == "exp/render")
        .unwrap();
    assert_eq!(store.last_key("exp/render"), Some(render.key));
    assert!(store.last_seconds("exp/render").is_some());
    assert_eq!(
        engine::plan(&dag, &store)
            .iter()
            .filter(|(_, d)| *d != Decision::Cached)
            .count(),
        0
    );
}

#[test]
fn a_sweep_shares_its_upstream_stages() {
    let Fixture { dir, file, cache } = fixture(
        "sweep",
        &format!("{CHAIN}sweep:\n  grid:\n    stages.build.params.crop: [32, 64, 128]\n"),
    );
    let dag = dag(&file, &cache, &[]).unwrap();
    // 3 variants x 4 stages, but sample, label and render are the same in all three.
    assert_eq!(dag.len(), 3 + 3);
    let shared = dag
        .graph
        .node_weights()
        .filter(|t| t.labels.len() == 3)
        .count();
    assert_eq!(shared, 3);
    let report = run(&file, &cache, &[]);
    assert_eq!(report.built(), 6);
    assert_eq!(runs(&dir.join("runs.log")).len(), 6);
}

fn selected(dag: &Dag, targets: &[&str]) -> Vec<String> {
    let targets: Vec<String> = targets.iter().map(|t| t.to_string()).collect();
    let mut labels: Vec<String> = dag
        .select(&targets)
        .unwrap()
        .graph
        .node_weights()
        .flat_map(|t| t.labels.clone())
        .collect();
    labels.sort();
    labels
}

#[test]
fn a_target_builds_only_what_it_needs() {
    let Fixture { dir, file, cache } = fixture("targets", CHAIN);
    let dag = dag(&file, &cache, &[]).unwrap();
    let label = dag.select(&["exp/label".to_string()]).unwrap();
    assert_eq!(selected(&dag, &["exp/label"]), ["exp/label", "exp/sample"]);
    let store = Store::open(&cache).unwrap();
    let opts = Options {
        jobs: 2,
        keep_going: false,
        order: Default::default(),
    };
    let report = engine::scheduler::run(&label, &store, &opts, &engine::Quiet);
    assert_eq!((report.built(), report.cached()), (2, 0));
    let ran: Vec<String> = runs(&dir.join("runs.log"))
        .iter()
        .map(|l| l.split(' ').next().unwrap().to_string())
        .collect();
    assert_eq!(ran, ["sample", "label"]);
    // The rest of the experiment finds them cached.
    let report = run(&file, &cache, &[]);
    assert_eq!((report.built(), report.cached()), (2, 2));
}

#[test]
fn targets_name_instances_kinds_variants_and_patterns() {
    let Fixture { file, cache, .. } = fixture(
        "target-kinds",
        &format!("{CHAIN}sweep:\n  grid:\n    stages.build.params.crop: [32, 64]\n"),
    );
    let dag = dag(&file, &cache, &[]).unwrap();
    let variant = "exp[crop=32]";
    // An instance name selects it in every variant; the shared upstream stages come once.
    assert_eq!(
        selected(&dag, &["render"]),
        [
            "exp[crop=32]/render",
            "exp[crop=32]/sample",
            "exp[crop=64]/render",
            "exp[crop=64]/sample"
        ]
    );
    assert_eq!(selected(&dag, &[variant]).len(), 4 + 3);
    assert_eq!(selected(&dag, &["*crop=64]/build"]).len(), 4 + 3);
    assert_eq!(
        selected(&dag, &["step"]).len(),
        selected(&dag, &["*"]).len()
    );
    let err = dag
        .select(&["exp[crop=32]/biuld".to_string()])
        .err()
        .unwrap();
    assert!(
        err.to_string()
            .contains("did you mean `exp[crop=32]/build`?"),
        "{err}"
    );
}

#[test]
fn nothing_to_run_expects_zero_work_not_minus_zero() {
    let Fixture { file, cache, .. } = fixture("zero-work", CHAIN);
    let dag = dag(&file, &cache, &[]).unwrap();
    let none = vec![false; dag.len()];
    let expected = engine::critical::expected(&dag, &vec![1.0; dag.len()], &none, 2);
    assert!(
        expected.work_seconds == 0.0 && expected.work_seconds.is_sign_positive(),
        "{}",
        expected.work_seconds
    );
}

#[test]
fn an_input_file_enters_by_content() {
    let dir = scratch("files");
    write(&dir, "part.stl", "solid peg");
    let file = write(
        &dir,
        "exp.yaml",
        "stages:\n  scene: {files: {mesh: part.stl}}\n  sample: {after: [scene]}\n",
    );
    let cache = dir.join("cache");
    assert_eq!(run(&file, &cache, &[]).built(), 2);
    // Touching the file (new modification time, same bytes) reruns nothing.
    std::fs::File::options()
        .write(true)
        .open(dir.join("part.stl"))
        .unwrap()
        .set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(5))
        .unwrap();
    assert_eq!(run(&file, &cache, &[]).built(), 0);
    write(&dir, "part.stl", "solid peg, edited");
    assert_eq!(run(&file, &cache, &[]).built(), 2);
}

#[test]
fn fail_fast_stops_and_keep_going_finishes_what_is_independent() {
    let dir = scratch("failure");
    let text = "stages:\n  bad: {fail: true}\n  after_bad: {after: [bad]}\n  other: {work_ms: 50}\n  after_other: {after: [other]}\n";
    let file = write(&dir, "exp.yaml", text);
    let cache = dir.join("cache");
    let graph = dag(&file, &cache, &[]).unwrap();
    let store = Store::open(&cache).unwrap();
    let opts = Options {
        jobs: 1,
        keep_going: true,
        order: Default::default(),
    };
    let report = engine::scheduler::run(&graph, &store, &opts, &engine::Quiet);
    let outcome = |label: &str| {
        let i = graph
            .graph
            .node_indices()
            .find(|i| graph.task(*i).label() == label)
            .unwrap();
        report.outcomes[i.index()].clone()
    };
    assert!(matches!(
        outcome("exp/bad"),
        Outcome::Failed { log: Some(_), .. }
    ));
    assert!(matches!(outcome("exp/after_bad"), Outcome::Skipped { .. }));
    assert!(matches!(outcome("exp/after_other"), Outcome::Built { .. }));
    assert!(!report.ok());
    // The failed stage left no artifact.
    let bad = graph
        .graph
        .node_indices()
        .find(|i| graph.task(*i).label() == "exp/bad")
        .unwrap();
    assert!(!store.contains(&graph.task(bad).key));

    let Fixture { dir, file, cache } = fixture("failfast", &format!("runlog: runs.log\n{text}"));
    let graph = dag(&file, &cache, &[]).unwrap();
    let store = Store::open(&cache).unwrap();
    let report = engine::scheduler::run(
        &graph,
        &store,
        &Options {
            jobs: 1,
            keep_going: false,
            order: Default::default(),
        },
        &engine::Quiet,
    );
    assert_eq!(report.failed(), 1);
    // With one worker, nothing starts after the failure: `bad` is the last execution.
    let log = runs(&dir.join("runs.log"));
    assert!(log.last().unwrap().starts_with("bad "), "{log:?}");
    assert!(report.skipped() >= 2, "{:?}", report.outcomes);
}

#[test]
fn a_stage_that_does_not_write_its_outputs_fails() {
    let Fixture { file, cache, .. } = fixture("outputs", "stages:\n  a: {}\n");
    assert_eq!(run(&file, &cache, &[]).built(), 1);
    let store = Store::open(&cache).unwrap();
    let key = store.keys().unwrap()[0];
    let manifest = store.manifest(&key).unwrap();
    assert_eq!(manifest.stage, "step");
    assert_eq!(manifest.labels, ["exp/a"]);
    assert_eq!(manifest.outputs, ["value.txt"]);
    assert!(store.artifact_dir(&key).join(&manifest.log).is_file());
}

#[test]
fn a_corrupt_manifest_gets_an_error_naming_the_file() {
    let Fixture { file, cache, .. } = fixture("corrupt", "stages:\n  a: {}\n");
    run(&file, &cache, &[]);
    let store = Store::open(&cache).unwrap();
    let key = store.keys().unwrap()[0];
    std::fs::write(store.artifact_dir(&key).join("manifest.json"), b"{ torn").unwrap();
    let err = format!("{:#}", store.manifest(&key).unwrap_err());
    assert!(
        err.contains("corrupt cache entry") && err.contains("manifest.json"),
        "{err}"
    );
    // `plan` for a changed stage reports the unreadable trace instead of trusting it.
    let dag = dag(&file, &cache, &["stages.a.params=2"]).unwrap();
    let plan = engine::plan(&dag, &store);
    assert!(
        matches!(&plan[0].1, Decision::Run(r) if matches!(r[0], Reason::Unknown { .. })),
        "{:?}",
        plan[0].1
    );
}

mod bad_input {
    use super::*;

    fn error(text: &str, sets: &[&str]) -> String {
        let dir = scratch(&format!(
            "bad-{:x}",
            blake3::hash(text.as_bytes()).as_bytes()[0]
        ));
        let file = write(&dir, "exp.yaml", text);
        write(&dir, "loop_a.yaml", "include: loop_b.yaml\n");
        write(&dir, "loop_b.yaml", "include: loop_a.yaml\n");
        let err = dag(&file, &dir.join("cache"), sets)
            .err()
            .expect("an error");
        format!("{err:#}")
    }

    #[test]
    fn wrong_type() {
        let e = error("stages:\n  a: {work_ms: soon}\n", &[]);
        assert!(
            e.contains(
                "exp.yaml:2:16: stages.a.work_ms: invalid type: string \"soon\", expected u64"
            ),
            "{e}"
        );
    }

    #[test]
    fn unknown_key() {
        let e = error("stages: {}\ncolour: red\n", &[]);
        assert!(
            e.contains(
                "exp.yaml:2:1: colour: unknown key `colour`, expected one of `runlog`, `stages`"
            ),
            "{e}"
        );
    }

    #[test]
    fn misspelled_key_gets_a_suggestion() {
        let e = error("stages:\n  a: {aftr: [b]}\n  b: {}\n", &[]);
        assert!(
            e.contains("exp.yaml:2:7: stages.a.aftr: unknown key `aftr`"),
            "{e}"
        );
        assert!(e.contains("did you mean `after`?"), "{e}");
    }

    #[test]
    fn missing_include() {
        let e = error("include: shared/cameras.yaml\nstages: {}\n", &[]);
        assert!(
            e.contains("exp.yaml:1:10: include: cannot read") && e.contains("shared/cameras.yaml"),
            "{e}"
        );
    }

    #[test]
    fn include_cycle() {
        let e = error("include: loop_a.yaml\nstages: {}\n", &[]);
        assert!(
            e.contains("include cycle:")
                && e.contains("loop_a.yaml -> ")
                && e.contains("loop_b.yaml"),
            "{e}"
        );
        assert!(e.contains("loop_b.yaml:1:10"), "{e}");
    }

    #[test]
    fn dag_cycle_names_the_stages() {
        let e = error(
            "stages:\n  a: {after: [c]}\n  b: {after: [a]}\n  c: {after: [b]}\n",
            &[],
        );
        assert!(e.contains("the stages form a cycle: exp/"), "{e}");
        for s in ["exp/a", "exp/b", "exp/c"] {
            assert!(e.contains(s), "{e}");
        }
    }

    #[test]
    fn missing_input_stage_names_both_stages() {
        let e = error("stages:\n  a: {after: [sampel]}\n  sample: {}\n", &[]);
        assert!(e.contains("stage `exp/a` takes its input `sampel` from stage `sampel`, which is not defined (did you mean `sample`?)"), "{e}");
    }

    #[test]
    fn malformed_set() {
        let e = error("stages: {}\n", &["stages.a"]);
        assert!(
            e.contains("--set #1:1:1: `stages.a` is not of the form path.to.key=value"),
            "{e}"
        );
        let e = error("stages: {}\n", &["stages..a=1"]);
        assert!(e.contains("--set #1:1:8:"), "{e}");
    }

    #[test]
    fn set_value_of_the_wrong_type_points_at_the_argument() {
        let e = error("stages:\n  a: {}\n", &["stages.a.work_ms=[1]"]);
        assert!(
            e.contains("--set #1:1:18: stages.a.work_ms: invalid type: sequence"),
            "{e}"
        );
    }

    #[test]
    fn missing_input_file() {
        let e = error("stages:\n  a: {files: {mesh: nothere.stl}}\n", &[]);
        assert!(
            e.contains("stage `exp/a`, input `mesh`: cannot read") && e.contains("nothere.stl"),
            "{e}"
        );
    }
}

/// Each built stage instance's (start, finish) in seconds since the first start, by name.
fn intervals(dag: &Dag, cache: &Path) -> std::collections::BTreeMap<String, (f64, f64)> {
    let store = Store::open(cache).unwrap();
    let time = |s: &str| {
        humantime::parse_rfc3339(s)
            .unwrap()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
    };
    let spans: Vec<(String, f64, f64)> = dag
        .graph
        .node_weights()
        .map(|t| {
            let m = store.manifest(&t.key).unwrap();
            let name = t.label().rsplit('/').next().unwrap().to_string();
            (name, time(&m.started), time(&m.finished))
        })
        .collect();
    let first = spans.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    spans
        .into_iter()
        .map(|(n, a, b)| (n, (a - first, b - first)))
        .collect()
}

fn run_ordered(file: &Path, cache: &Path, order: engine::scheduler::Order) -> Dag {
    let dag = dag(file, cache, &[]).unwrap();
    let store = Store::open(cache).unwrap();
    let opts = Options {
        jobs: 2,
        keep_going: false,
        order,
    };
    assert!(engine::scheduler::run(&dag, &store, &opts, &engine::Quiet).ok());
    dag
}

/// Four short stages, and a chain of two long ones behind an instant one: first come, first
/// served queues the chain behind the short stages that were ready before it and ends after
/// 900 ms on 2 threads; the critical path first starts the chain as soon as it is ready and
/// fills the other thread with the short ones (600 ms).
const SHORTS_AND_A_CHAIN: &str = "stages:
  a1: {work_ms: 150}
  a2: {work_ms: 150}
  a3: {work_ms: 150}
  a4: {work_ms: 150}
  y0: {work_ms: 0}
  z1: {after: [y0], work_ms: 300}
  z2: {after: [z1], work_ms: 300}
";

#[test]
fn the_critical_path_starts_first_and_the_run_ends_sooner() {
    let Fixture { dir, file, .. } = fixture("critical", SHORTS_AND_A_CHAIN);
    use engine::scheduler::Order;
    let spans = |order, name: &str| {
        let cache = dir.join(name);
        intervals(&run_ordered(&file, &cache, order), &cache)
    };
    let (fifo, cp) = (spans(Order::Fifo, "fifo"), spans(Order::CriticalPath, "cp"));
    // Without a trace the durations are the stages' estimates (work_ms): the chain leads.
    assert!(cp["z1"].0 < 0.1, "critical path: {cp:?}");
    assert!(fifo["z1"].0 > 0.25, "fifo: {fifo:?}");
    // The orders differ by 300 ms of sleeping: the chain waits for two rounds of shorts.
    let end = |spans: &std::collections::BTreeMap<String, (f64, f64)>| {
        spans.values().map(|s| s.1).fold(0.0, f64::max)
    };
    assert!(
        end(&cp) + 0.2 < end(&fifo),
        "critical path {cp:?}, fifo {fifo:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stage_granted_the_whole_budget_runs_alone() {
    let Fixture { dir, file, cache } = fixture(
        "budget",
        "stages:
  a: {work_ms: 60}
  b: {work_ms: 60}
  both: {work_ms: 150, threads: 2}
  c: {work_ms: 60}
  d: {work_ms: 60}
  wide: {work_ms: 100, threads: 8}
",
    );
    let dag = run_ordered(&file, &cache, engine::scheduler::Order::CriticalPath);
    let spans = intervals(&dag, &cache);
    for wide in ["both", "wide"] {
        let (a, b) = spans[wide];
        for (name, &(c, d)) in &spans {
            // Manifest times are to the millisecond.
            let overlap = c.max(a) < d.min(b) - 0.002;
            assert!(
                name == wide || !overlap,
                "{wide} {:?} beside {name} {:?}",
                (a, b),
                (c, d)
            );
        }
    }
    // The grant is recorded: at most the budget.
    let store = Store::open(&cache).unwrap();
    let threads = |name: &str| {
        let t = dag
            .graph
            .node_weights()
            .find(|t| t.label().ends_with(name))
            .unwrap();
        store.manifest(&t.key).unwrap().threads
    };
    assert_eq!(
        (threads("both"), threads("wide"), threads("a")),
        (Some(2), Some(2), Some(1))
    );
    let _ = std::fs::remove_dir_all(&dir);
}
