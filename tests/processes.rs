//! The command line in real processes: SIGKILL in the middle of a stage, two concurrent runs
//! on one cache, and the JSON a script reads.
//!
//! This test binary is also the program under test: run with ORCHESTRATE_TESTBED_CLI set, it
//! is the `orchestrate` command line over the test stages of `testbed`. Hence `harness = false`
//! and the small runner in `main`.

mod testbed;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Output, Stdio};
use std::time::{Duration, Instant};

use orchestrate::engine::Store;
use serde_json::Value as Json;
use testbed::{Fixture, Testbed, VALUE, fixture, runs, write};

const CHILD_ENV: &str = "ORCHESTRATE_TESTBED_CLI";

fn orchestrate(args: &[&str]) -> Command {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.env(CHILD_ENV, "1").args(args);
    cmd
}

fn output(args: &[&str]) -> Output {
    orchestrate(args).output().unwrap()
}

fn spawn(args: &[&str]) -> Child {
    orchestrate(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn staging_entries(cache: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(cache.join("staging"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default()
}

fn sigkill_in_the_middle_of_a_stage_leaves_no_artifact() {
    let Fixture { file, cache, .. } = fixture(
        "sigkill",
        "stages:\n  slow: {work_ms: 4000}\n  next: {after: [slow]}\n",
    );
    let mut child = spawn(&["run", path(&file), "--cache", path(&cache)]);
    // The stage writes half its output, then works: kill it then.
    wait_for(
        "the stage to start writing",
        Duration::from_secs(20),
        || {
            staging_entries(&cache)
                .iter()
                .any(|s| s.join("out").join(VALUE).is_file())
        },
    );
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    let store = Store::open(&cache).unwrap();
    assert_eq!(
        store.keys().unwrap(),
        [],
        "a killed stage must not leave an artifact"
    );
    assert_eq!(
        staging_entries(&cache).len(),
        1,
        "the torn output stays in staging only"
    );

    // The dead run's lock is gone with it: the next run takes the key and completes.
    let out = output(&["run", path(&file), "--cache", path(&cache), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Json = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["built"], 2);
    assert_eq!(staging_entries(&cache), Vec::<PathBuf>::new());
    for key in store.keys().unwrap() {
        let value = std::fs::read_to_string(store.out_dir(&key).join(VALUE)).unwrap();
        assert_eq!(value.len(), 64, "complete output");
    }
}

fn two_concurrent_runs_compute_every_key_once() {
    let Fixture { dir, file, cache } = fixture(
        "concurrent",
        "runlog: runs.log\nstages:\n  a: {work_ms: 300}\n  b: {after: [a], work_ms: 200}\n  c: {after: [a], work_ms: 200}\n  d: {work_ms: 300}\n  e: {after: [b, c, d], work_ms: 100}\n",
    );
    let args = [
        "run",
        path(&file),
        "--cache",
        path(&cache),
        "--json",
        "-j",
        "2",
    ];
    let children = [spawn(&args), spawn(&args)];
    let reports: Vec<Json> = children
        .into_iter()
        .map(|c| {
            let out = c.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            serde_json::from_slice(&out.stdout).unwrap()
        })
        .collect();
    let log = runs(&dir.join("runs.log"));
    let mut keys: Vec<&str> = log.iter().map(|l| l.split(' ').nth(1).unwrap()).collect();
    keys.sort();
    keys.dedup();
    assert_eq!(
        log.len(),
        5,
        "each of the 5 keys computed exactly once: {log:?}"
    );
    assert_eq!(keys.len(), 5);
    let built: u64 = reports.iter().map(|r| r["built"].as_u64().unwrap()).sum();
    assert_eq!(built, 5);
    assert!(reports.iter().all(|r| r["ok"] == true));
}

fn plan_show_gc_and_status_speak_json_and_text() {
    let Fixture { dir, file, cache } =
        fixture("cli", "stages:\n  a: {params: {n: 1}}\n  b: {after: [a]}\n");
    let c = path(&cache);

    let plan: Json =
        serde_json::from_slice(&output(&["plan", path(&file), "--cache", c, "--json"]).stdout)
            .unwrap();
    assert_eq!(plan["to_run"], 2);
    assert_eq!(plan["tasks"][0]["reasons"][0]["why"], "new");

    assert!(output(&["run", path(&file), "--cache", c]).status.success());
    let plan: Json =
        serde_json::from_slice(&output(&["plan", path(&file), "--cache", c, "--json"]).stdout)
            .unwrap();
    assert_eq!(plan["to_run"], 0);

    let changed = output(&[
        "plan",
        path(&file),
        "--cache",
        c,
        "--set",
        "stages.a.params.n=2",
    ]);
    let text = String::from_utf8(changed.stdout).unwrap();
    // A `--set` variant's first build is explained against the file's own.
    assert!(
        text.contains("run     exp+stages.a.params.n=2/a")
            && text.contains("because param params.n: 1 -> 2"),
        "{text}"
    );
    assert!(text.contains("because input a changed"), "{text}");

    let key = plan["tasks"][0]["key"].as_str().unwrap().to_string();
    let show = output(&["show", &key[..8], "--cache", c]);
    let text = String::from_utf8(show.stdout).unwrap();
    assert!(
        text.contains("\"stage\": \"step\"") && text.contains("log:"),
        "{text}"
    );
    // The label `plan` prints names the artifact last built for it.
    let label = plan["tasks"][0]["label"].as_str().unwrap().to_string();
    let by_label = String::from_utf8(output(&["show", &label, "--cache", c]).stdout).unwrap();
    // ... under the file's own settings, which its first line says.
    let (first, rest) = by_label.split_once('\n').unwrap();
    assert_eq!(rest, text, "show {label}");
    assert!(
        first.contains("the experiment file's own settings"),
        "{first}"
    );
    let unknown = Command::new(std::env::current_exe().unwrap())
        .env(CHILD_ENV, "1")
        .args(["show", "exp/nothing", "--cache", c])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&unknown.stderr);
    assert!(
        !unknown.status.success() && err.contains("no artifact was built for `exp/nothing`"),
        "{err}"
    );

    let graph =
        String::from_utf8(output(&["graph", path(&file), "--format", "mermaid"]).stdout).unwrap();
    assert!(
        graph.starts_with("flowchart LR") && graph.contains("-->"),
        "{graph}"
    );

    // gc against the changed experiment, forgetting the recorded run, keeps nothing of the
    // old one.
    let dry = output(&[
        "gc",
        path(&file),
        "--cache",
        c,
        "--dry-run",
        "--forget-runs",
        "--set",
        "stages.a.params.n=2",
    ]);
    assert!(
        String::from_utf8(dry.stdout)
            .unwrap()
            .contains("would delete")
    );
    assert_eq!(Store::open(&cache).unwrap().keys().unwrap().len(), 2);
    assert!(
        output(&[
            "gc",
            path(&file),
            "--cache",
            c,
            "--forget-runs",
            "--set",
            "stages.a.params.n=2"
        ])
        .status
        .success()
    );
    assert_eq!(Store::open(&cache).unwrap().keys().unwrap().len(), 0);

    let status = String::from_utf8(output(&["status", path(&file), "--cache", c]).stdout).unwrap();
    assert!(
        status.contains("0 artifacts") && status.contains("0/2 cached"),
        "{status}"
    );

    let bad = output(&[
        "check",
        path(&write(&dir, "bad.yaml", "stages: {a: {work_ms: x}}\n")),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        String::from_utf8(bad.stderr)
            .unwrap()
            .contains("bad.yaml:1:23: stages.a.work_ms")
    );
}

fn text(args: &[&str]) -> String {
    let out = output(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The line of `show`'s output that names the artifact's key.
fn shown_key(show: &str) -> String {
    show.lines()
        .find(|l| l.contains("\"key\""))
        .unwrap_or_else(|| panic!("no key in {show}"))
        .to_string()
}

fn a_set_run_is_a_variant_beside_the_files_own() {
    let Fixture { dir, file, cache } = fixture(
        "variants",
        "stages:\n  a: {params: {n: 1}}\n  b: {after: [a], publish: true}\n",
    );
    let (f, c) = (path(&file), path(&cache));
    let reports = dir.join("reports");
    let r = path(&reports);
    let set = ["--set", "stages.a.params.n=2"];
    text(&["run", f, "--cache", c, "--reports", r]);
    let own = std::fs::read(reports.join("exp").join(VALUE)).unwrap();
    let shown = text(&["show", "exp/b", "--cache", c]);
    assert!(
        shown.contains("the experiment file's own settings"),
        "{shown}"
    );

    // The `--set` run publishes to a folder of its own and leaves the file's report and
    // `show`'s answer as they were.
    text(&[&["run", f, "--cache", c, "--reports", r][..], &set].concat());
    let varied = std::fs::read(reports.join("exp+stages.a.params.n=2").join(VALUE)).unwrap();
    assert_ne!(varied, own);
    assert_eq!(std::fs::read(reports.join("exp").join(VALUE)).unwrap(), own);
    let again = text(&["show", "exp/b", "--cache", c]);
    assert_eq!(shown_key(&again), shown_key(&shown));
    let variant = text(&[&["show", "exp/b", "--cache", c][..], &set].concat());
    assert!(
        variant.contains("`exp+stages.a.params.n=2/b`: the variant `stages.a.params.n=2`"),
        "{variant}"
    );
    assert_ne!(shown_key(&variant), shown_key(&shown));
    let named = text(&["show", "exp+stages.a.params.n=2/b", "--cache", c]);
    assert_eq!(shown_key(&named), shown_key(&variant));

    // `runs` tables both, a column each; `status` lists them.
    let runs = text(&["runs", f, "--cache", c]);
    let header = runs.lines().next().unwrap();
    assert_eq!(header, "| | exp | exp+stages.a.params.n=2 |", "{runs}");
    assert!(
        runs.contains("| settings | (the file's own) | stages.a.params.n=2 |")
            && runs.contains("| /b: value |"),
        "{runs}"
    );
    let status = text(&["status", f, "--cache", c]);
    assert!(
        status.contains("exp+stages.a.params.n=2 (") && status.contains("2/2 in the cache"),
        "{status}"
    );

    // gc keeps what the recorded runs built, and says why.
    let dry = text(&["gc", f, "--cache", c, "--dry-run"]);
    assert!(!dry.contains("would delete"), "{dry}");
    assert!(
        dry.contains("would keep 4 artifacts:")
            && dry.contains(&format!("2  {f} reaches"))
            && dry.contains("2  the recorded run exp+stages.a.params.n=2 ("),
        "{dry}"
    );
    text(&["gc", f, "--cache", c]);
    assert_eq!(Store::open(&cache).unwrap().keys().unwrap().len(), 4);
    // Told to forget the other runs, it keeps only what the file reaches.
    let forgot = text(&["gc", f, "--cache", c, "--forget-runs"]);
    assert!(
        forgot.contains("forgot the run exp+stages.a.params.n=2"),
        "{forgot}"
    );
    assert_eq!(Store::open(&cache).unwrap().keys().unwrap().len(), 2);
    let runs = text(&["runs", f, "--cache", c]);
    assert!(!runs.contains("exp+stages"), "{runs}");
}

fn gc_beside_a_run_never_takes_its_staging_folder() {
    let Fixture { file, cache, .. } = fixture("gc-race", "stages:\n  slow: {work_ms: 300}\n");
    let c = path(&cache);
    let plan: Json =
        serde_json::from_slice(&output(&["plan", path(&file), "--cache", c, "--json"]).stdout)
            .unwrap();
    let key = plan["tasks"][0]["key"].as_str().unwrap().to_string();
    let store = Store::open(&cache).unwrap();
    for round in 0..6 {
        // What a killed run of the same key left: gc may take it, unless the new run has it.
        let leftover = cache.join("staging").join(&key).join("out");
        std::fs::create_dir_all(&leftover).unwrap();
        std::fs::write(leftover.join(VALUE), "torn").unwrap();
        let run = spawn(&["run", path(&file), "--cache", c, "--json"]);
        // Two gc processes beside it, one started at once and one while the stage works.
        let early = spawn(&["gc", path(&file), "--cache", c]);
        std::thread::sleep(Duration::from_millis(100 + 40 * round));
        let late = output(&["gc", path(&file), "--cache", c]);
        for gc in [early.wait_with_output().unwrap(), late] {
            assert!(
                gc.status.success(),
                "{}",
                String::from_utf8_lossy(&gc.stderr)
            );
        }
        let out = run.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "round {round}: the run lost its staging folder to gc: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let keys = store.keys().unwrap();
        assert_eq!(keys.len(), 1);
        let value = std::fs::read_to_string(store.out_dir(&keys[0]).join(VALUE)).unwrap();
        assert_eq!(value.len(), 64, "complete output");
        assert_eq!(staging_entries(&cache), Vec::<PathBuf>::new());
        // Next round builds it again.
        assert!(store.remove(&keys[0]).unwrap());
    }
}

/// This binary stands in for `orchestrate` (here and in `cargo bench --bench engine`), so it
/// must start as lightly: build.rs links tests and benches as it links the binary.
fn the_testbed_command_line_loads_no_libtorch() {
    let me = std::env::current_exe().unwrap();
    let libraries = testbed::elf::needed_libraries(&me);
    assert!(
        !libraries.is_empty() && !testbed::elf::names_libtorch(&libraries),
        "{} needs {libraries:?}",
        me.display()
    );
}

fn main() -> ExitCode {
    if std::env::var_os(CHILD_ENV).is_some() {
        let args = std::iter::once("orchestrate".into()).chain(std::env::args_os().skip(1));
        return orchestrate::main_with(&Testbed, args);
    }
    let tests: [(&str, fn()); 6] = [
        (
            "the_testbed_command_line_loads_no_libtorch",
            the_testbed_command_line_loads_no_libtorch,
        ),
        (
            "sigkill_in_the_middle_of_a_stage_leaves_no_artifact",
            sigkill_in_the_middle_of_a_stage_leaves_no_artifact,
        ),
        (
            "two_concurrent_runs_compute_every_key_once",
            two_concurrent_runs_compute_every_key_once,
        ),
        (
            "plan_show_gc_and_status_speak_json_and_text",
            plan_show_gc_and_status_speak_json_and_text,
        ),
        (
            "a_set_run_is_a_variant_beside_the_files_own",
            a_set_run_is_a_variant_beside_the_files_own,
        ),
        (
            "gc_beside_a_run_never_takes_its_staging_folder",
            gc_beside_a_run_never_takes_its_staging_folder,
        ),
    ];
    // cargo passes filters and libtest flags; honour the filters, ignore the flags.
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let (mut passed, mut failed) = (0, 0);
    for (name, test) in tests {
        if !filters.is_empty() && !filters.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let result = std::panic::catch_unwind(test);
        println!(
            "test {name} ... {}",
            if result.is_ok() { "ok" } else { "FAILED" }
        );
        if result.is_ok() {
            passed += 1
        } else {
            failed += 1
        }
    }
    println!(
        "\ntest result: {}. {passed} passed; {failed} failed",
        if failed == 0 { "ok" } else { "FAILED" }
    );
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
