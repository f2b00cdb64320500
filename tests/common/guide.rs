//! A guide's walk-through run as written: every `$ orchestrate ...` line between its markers
//! runs with this build's binary on an empty cache, and every line shown under it must be in
//! what the command prints (times aside, and in any order: stages that run at once finish in
//! either order). The last command, the whole experiment, runs with `last_sets` (tiny
//! settings) and its output is not compared.

use std::path::Path;
use std::process::Command;

const BEGIN: &str = ":begin -->";
const END: &str = ":end -->";

struct Step {
    args: Vec<String>,
    shown: Vec<String>,
}

/// The commands between `<!-- {name}:begin -->` and `<!-- {name}:end -->` and what each shows.
fn steps(guide: &str, name: &str) -> Vec<Step> {
    let begin = format!("<!-- {name}{BEGIN}");
    let end = format!("<!-- {name}{END}");
    let start = guide.find(&begin).expect("the guide has the begin marker");
    let end = guide.find(&end).expect("the guide has the end marker");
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
                "keep the guide's commands free of quotes: {command}"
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
pub fn without_times(text: &str) -> String {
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

/// Runs the walk-through `name` of `guide` in the scratch folder `dir` (its `cache` and
/// `reports`), at least `min_steps` commands; the folder its last run published to is returned
/// (the variant that its `--set`s make).
pub fn run(
    guide: &str,
    name: &str,
    min_steps: usize,
    last_sets: &[&str],
    dir: &Path,
) -> std::path::PathBuf {
    let text = std::fs::read_to_string(guide).unwrap();
    let steps = steps(&text, name);
    assert!(
        steps.len() >= min_steps,
        "{} commands in {guide}",
        steps.len()
    );
    let (cache, reports) = (dir.join("cache"), dir.join("reports"));
    let last = steps.len() - 1;
    let mut published = reports.clone();
    for (n, step) in steps.iter().enumerate() {
        let mut args = step.args.clone();
        if n == last {
            assert!(
                step.shown.is_empty(),
                "the whole run's output is not compared"
            );
            for set in last_sets {
                args.extend(["--set".to_string(), set.to_string()]);
            }
            published = reports.join(variant_of(&args));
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
    published
}

/// The reports folder a `run FILE --set ...` command line publishes to: its variant's.
fn variant_of(args: &[String]) -> String {
    let file = args
        .iter()
        .find(|a| a.ends_with(".yaml"))
        .expect("the last step runs an experiment file");
    let sets: Vec<String> = args
        .windows(2)
        .filter(|w| w[0] == "--set")
        .map(|w| w[1].clone())
        .collect();
    let variation = orchestrate::load::variation_name(None, &sets).unwrap();
    orchestrate::load::labels_stem(std::path::Path::new(file), variation.as_deref())
}
