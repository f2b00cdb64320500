//! The tutorial (`docs/tutorial.md`, your own part), run as written: every `$ orchestrate ...` line
//! between its markers runs with this build's binary on an empty cache, and every line shown
//! under it must be in what the command prints (times aside, and in any order: stages that run
//! at once finish in either order). The last command, the whole experiment, runs on tiny
//! settings (4 training frames, one epoch, 2 frames per set) and must write the tables.

use std::path::Path;
use std::process::Command;

mod common;

/// The guide that holds the tutorial.
const GUIDE: &str = "docs/tutorial.md";
const BEGIN: &str = "<!-- tutorial:begin -->";
const END: &str = "<!-- tutorial:end -->";

struct Step {
    args: Vec<String>,
    shown: Vec<String>,
}

fn steps(guide: &str) -> Vec<Step> {
    let start = guide
        .find(BEGIN)
        .expect("the guide has the tutorial's begin marker");
    let end = guide
        .find(END)
        .expect("the guide has the tutorial's end marker");
    let mut steps: Vec<Step> = Vec::new();
    let mut in_console = false;
    for line in guide[start..end].lines() {
        if line.starts_with("```") {
            in_console = line == "```console";
            continue;
        }
        if !in_console {
            continue;
        }
        if let Some(command) = line.strip_prefix("$ orchestrate ") {
            assert!(
                !command.contains(['"', '\'']),
                "keep the tutorial's commands free of quotes: {command}"
            );
            steps.push(Step {
                args: command.split_whitespace().map(String::from).collect(),
                shown: Vec::new(),
            });
        } else if !line.is_empty() {
            steps
                .last_mut()
                .expect("output follows a command")
                .shown
                .push(line.to_string());
        }
    }
    steps
}

/// Times vary from run to run: `0.72 s` reads `_ s`.
fn without_times(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find(" s") {
        let (head, tail) = rest.split_at(i);
        let number_start = head
            .rfind(|c: char| !(c.is_ascii_digit() || c == '.'))
            .map_or(0, |j| j + 1);
        let number = &head[number_start..];
        if number.contains('.') && number.chars().next().is_some_and(|c| c.is_ascii_digit()) {
            out.push_str(&head[..number_start]);
            out.push('_');
        } else {
            out.push_str(head);
        }
        out.push_str(" s");
        rest = &tail[2..];
    }
    out.push_str(rest);
    out
}

#[test]
fn the_tutorial_runs_as_its_guide_shows_it() {
    let guide = std::fs::read_to_string(GUIDE).unwrap();
    let steps = steps(&guide);
    assert!(steps.len() >= 6, "{} tutorial commands", steps.len());
    let dir = common::scratch("tutorial");
    let (cache, reports) = (dir.join("cache"), dir.join("reports"));
    let last = steps.len() - 1;
    for (n, step) in steps.iter().enumerate() {
        let mut args = step.args.clone();
        if n == last {
            assert!(
                step.shown.is_empty(),
                "the whole run's output is not compared"
            );
            for set in [
                "render.frames=4",
                "finetune.train.epochs=1",
                "evaluate.sets=[{name: same-camera, camera: train, frames: 2, first_frame: 1000}, {name: other-camera, camera: side, frames: 2, first_frame: 2000}]",
            ] {
                args.extend(["--set".to_string(), set.to_string()]);
            }
        }
        let out = Command::new(env!("CARGO_BIN_EXE_orchestrate"))
            .arg("--cache")
            .arg(&cache)
            .arg("--reports")
            .arg(&reports)
            .args(&args)
            .output()
            .unwrap();
        let printed = without_times(&format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ));
        let refused = step.shown.iter().any(|l| l.starts_with("error: "));
        assert_eq!(
            out.status.success(),
            !refused,
            "orchestrate {}:\n{printed}",
            step.args.join(" ")
        );
        for line in &step.shown {
            assert!(
                printed.contains(&without_times(line)),
                "orchestrate {} does not print\n  {line}\nbut:\n{printed}",
                step.args.join(" ")
            );
        }
    }
    assert!(Path::new(&reports.join("my-bracket/tables.md")).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn times_are_masked_and_other_numbers_kept() {
    assert_eq!(
        without_times("built   x in 0.72 s; 5 built; about 2 s expected"),
        "built   x in _ s; 5 built; about 2 s expected"
    );
}
