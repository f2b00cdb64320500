//! What the types cannot say. Each stage kind's output folder is known to one module: the file
//! names that its output type keeps private are spelled nowhere else, in the sources, the tests
//! or the benchmarks. And no stage names another's instance: consumers take their producers as
//! typed `Upstream`s from the wiring, but `Input::task` (which the aggregates use, with roles
//! they compute) would still take a name.

use std::path::{Path, PathBuf};

/// Each producer's file and folder names, as they appear in source, and the one file allowed
/// to spell them.
const OWNERS: &[(&str, &str)] = &[
    ("\"grasps.json\"", "src/stages/sample.rs"),
    ("\"labels.json\"", "src/stages/label.rs"),
    ("\"feasibility.json\"", "src/stages/label.rs"),
    ("\"frames.json\"", "src/stages/render.rs"),
    ("\"depth_{", "src/stages/render.rs"),
    ("\"mask_{", "src/stages/render.rs"),
    ("\"preview_{", "src/stages/render.rs"),
    ("\"grasps_{", "src/stages/render.rs"),
    ("\"build.json\"", "src/stages/build.rs"),
    ("\"corpus.json\"", "src/stages/corpus.rs"),
    ("\"dataset\";", "src/artifact.rs"),
    ("\"curves.json\"", "src/model/job.rs"),
    ("\"plans.json\"", "src/model/job.rs"),
    ("\"model\";", "src/model/job.rs"),
    ("\"evaluation.json\"", "src/stages/evaluate.rs"),
    ("\"episodes.json\"", "src/stages/episodes.rs"),
    ("\"episodes.md\"", "src/stages/episodes.rs"),
    ("\"isolation.json\"", "src/stages/isolation.rs"),
    ("\"sheet.png\"", "src/stages/evaluate.rs"),
    ("\"trials.mcap\"", "src/stages/evaluate.rs"),
    ("\"tables.md\"", "src/stages/report.rs"),
    ("\"tables.csv\"", "src/stages/report.rs"),
    ("\"summary.json\"", "src/stages/report.rs"),
    ("\"sweep.md\"", "src/report/sweep/mod.rs"),
    ("\"sweep.csv\"", "src/report/sweep/mod.rs"),
];

/// Folder names that output types join on: spelled out, they would bypass them.
const NOWHERE: &[&str] = &["join(\"dataset\")", "join(\"model\")"];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn sources() -> Vec<(String, String)> {
    let mut files = Vec::new();
    for dir in ["src", "tests", "benches"] {
        rust_files(Path::new(dir), &mut files);
    }
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p.to_string_lossy().replace('\\', "/"), text)
        })
        .collect()
}

/// `(file, line number, line)` for every line of `text` that holds `needle`, this test's own
/// table aside.
fn hits<'a>(file: &'a str, text: &'a str, needle: &'a str) -> impl Iterator<Item = String> + 'a {
    text.lines()
        .enumerate()
        .filter(move |(_, line)| line.contains(needle))
        .map(move |(i, line)| format!("{file}:{}: {}", i + 1, line.trim()))
}

#[test]
fn no_module_spells_another_stage_kinds_file_names() {
    let sources = sources();
    let mut found = Vec::new();
    for (needle, owner) in OWNERS {
        assert!(
            sources
                .iter()
                .any(|(f, text)| f == owner && text.contains(needle)),
            "{owner} no longer spells {needle}: update this table"
        );
        for (file, text) in &sources {
            if file != owner && file != "tests/artifacts.rs" {
                found.extend(hits(file, text, needle));
            }
        }
    }
    for needle in NOWHERE {
        for (file, text) in &sources {
            if file != "tests/artifacts.rs" {
                found.extend(hits(file, text, needle));
            }
        }
    }
    assert!(
        found.is_empty(),
        "file names spelled outside the module that owns them (use its output type):\n{}",
        found.join("\n")
    );
}

#[test]
fn no_stage_names_another_stage_instance() {
    let mut found = Vec::new();
    for (file, text) in sources() {
        if !file.starts_with("src/stages/") || file.starts_with("src/stages/wiring/") {
            continue;
        }
        // An input's instance is the stage's field, handed to it by the wiring.
        found.extend(hits(&file, &text, "Input::task(\"").filter(|l| {
            let after = &l[l.find("Input::task(\"").unwrap()..];
            after.matches('"').count() >= 4
        }));
        for needle in [
            "names::",
            "\"sample.pick\"",
            "\"sample.place\"",
            "\"render.{",
            "\"policy.{",
            "\"evaluate.{",
        ] {
            found.extend(hits(&file, &text, needle));
        }
    }
    assert!(
        found.is_empty(),
        "stage instance names outside the wiring (src/stages/wiring/):\n{}",
        found.join("\n")
    );
}
