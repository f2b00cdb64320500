//! Docs that cannot rot: every relative link and `#anchor` in README.md, ARCHITECTURE.md and
//! docs/ resolves; the README stays a newcomer's page; the results it copies are the results
//! pages' own rows, which `scripts/reproduce` writes.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The README's length for a first five minutes.
const README_MAX_LINES: usize = 300;

fn pages() -> Vec<PathBuf> {
    fn walk(dir: &Path, found: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, found);
            } else if path.extension().is_some_and(|e| e == "md") {
                found.push(path);
            }
        }
    }
    let mut found = vec![PathBuf::from("README.md"), PathBuf::from("ARCHITECTURE.md")];
    walk(Path::new("docs"), &mut found);
    found.sort();
    found
}

/// The lines outside fenced code blocks.
fn prose(text: &str) -> Vec<&str> {
    let mut fenced = false;
    text.lines()
        .filter(|l| {
            if l.starts_with("```") {
                fenced = !fenced;
                return false;
            }
            !fenced
        })
        .collect()
}

/// The anchors GitHub gives a page's headings: lower case, punctuation dropped, spaces as
/// hyphens, a repeated heading numbered.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    for line in prose(text) {
        let Some(title) = line.strip_prefix('#').map(|t| t.trim_start_matches('#')) else {
            continue;
        };
        let slug: String = title
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let mut candidate = slug.clone();
        let mut n = 0;
        while seen.contains(&candidate) {
            n += 1;
            candidate = format!("{slug}-{n}");
        }
        seen.insert(candidate);
    }
    seen
}

/// The targets of a page's Markdown links (`[text](target)`), outside code.
fn links(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    for line in prose(text) {
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let tail = &rest[at + 2..];
            let Some(end) = tail.find(')') else { break };
            found.push(tail[..end].to_string());
            rest = &tail[end..];
        }
    }
    found
}

#[test]
fn every_relative_link_and_anchor_resolves() {
    let mut broken = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for target in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let path = if file.is_empty() {
                page.clone()
            } else {
                page.parent().unwrap().join(file)
            };
            if !path.exists() {
                broken.push(format!("{}: {target}: no such file", page.display()));
                continue;
            }
            if !anchor.is_empty() {
                let there = std::fs::read_to_string(&path).unwrap_or_default();
                if !anchors(&there).contains(anchor) {
                    broken.push(format!("{}: {target}: no such heading", page.display()));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_readme_is_a_newcomers_page_and_its_results_are_the_results_pages() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let lines = readme.lines().count();
    assert!(
        lines <= README_MAX_LINES,
        "README.md has {lines} lines; results, guides and benchmarks go under docs/"
    );
    let results: String = pages()
        .iter()
        .filter(|p| p.starts_with("docs/results"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    let rows: Vec<&str> = readme
        .lines()
        .filter(|l| l.starts_with("| Pre-trained") || l.starts_with("| Fine-tuned"))
        .collect();
    assert!(rows.len() >= 4, "the README shows the paper's tables");
    for row in rows {
        assert!(
            results.lines().any(|l| l == row),
            "a README row that no results page has (copy it from the page scripts/reproduce \
             wrote): {row}"
        );
    }
}

#[test]
fn anchors_follow_githubs_rule() {
    let a = anchors(
        "# Numerics: the same key, the same bytes\n## Table 1\n## Table 1\n```\n# not\n```",
    );
    assert!(a.contains("numerics-the-same-key-the-same-bytes"), "{a:?}");
    assert!(a.contains("table-1") && a.contains("table-1-1") && !a.contains("not"));
}

/// The lines of `text`'s fenced code blocks, each up to its comment and trimmed.
fn fenced_lines(text: &str) -> Vec<&str> {
    let mut fenced = false;
    let mut found = Vec::new();
    for line in text.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
        } else if fenced {
            found.push(line.split(" #").next().unwrap_or_default().trim());
        }
    }
    found
}

#[test]
fn ci_runs_the_readmes_test_command() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let ci = std::fs::read_to_string(".ci/run").unwrap();
    // The first command after the shell's own setup is the test command.
    let first = ci
        .lines()
        .map(str::trim)
        .find(|l| {
            !l.is_empty() && !l.starts_with('#') && !l.starts_with("set ") && !l.starts_with("cd ")
        })
        .expect(".ci/run runs a command");
    assert!(
        fenced_lines(&readme).contains(&first),
        ".ci/run's first command `{first}` is not a command line of README.md's code blocks"
    );
}

/// The `orchestrate` command lines the pages show: in fenced code, a line that starts with the
/// command; in prose, an inline code span that does. Each as its words, up to a comment.
fn command_lines(text: &str) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    let mut take = |line: &str| {
        let line = line.trim_start().trim_start_matches("$ ");
        let Some(rest) = line
            .strip_prefix("./orchestrate ")
            .or_else(|| line.strip_prefix("orchestrate "))
        else {
            return;
        };
        let rest = rest.split(" #").next().unwrap_or_default();
        found.push(rest.split_whitespace().map(str::to_string).collect());
    };
    let mut fenced = false;
    for line in text.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
        } else if fenced {
            take(line);
        } else {
            for span in line.split('`').skip(1).step_by(2) {
                take(span);
            }
        }
    }
    found
}

/// What `orchestrate [SUBCOMMAND] --help` lists: its subcommands (the top level's) and its
/// long flags.
/// None where there is no such subcommand (hidden ones, such as `build-key`, have help too).
fn help(args: &[&str]) -> Option<(BTreeSet<String>, BTreeSet<String>)> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_orchestrate"))
        .args(args)
        .arg("--help")
        .output()
        .unwrap();
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut commands = BTreeSet::new();
    let mut in_commands = false;
    for line in text.lines() {
        if line.ends_with(':') && !line.starts_with(' ') {
            in_commands = line == "Commands:";
        } else if in_commands && let Some(word) = line.split_whitespace().next() {
            commands.insert(word.to_string());
        }
    }
    let flags = text
        .split(|c: char| c.is_whitespace() || c == ',' || c == '=' || c == '[' || c == '<')
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(str::to_string)
        .collect();
    Some((commands, flags))
}

#[test]
fn every_command_and_flag_the_docs_show_exists() {
    let (commands, global) = help(&[]).unwrap();
    assert!(
        commands.contains("run") && global.contains("--set"),
        "{commands:?} {global:?}"
    );
    let mut wrong = Vec::new();
    let mut shown = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for words in command_lines(&text) {
            let Some(command) = words.first() else {
                continue;
            };
            shown += 1;
            let Some((_, flags)) = help(&[command]) else {
                wrong.push(format!(
                    "{}: `orchestrate {command}`: no such command",
                    page.display()
                ));
                continue;
            };
            for flag in words.iter().filter(|w| w.starts_with("--")) {
                let flag = flag
                    .split('=')
                    .next()
                    .unwrap()
                    .trim_end_matches([']', '`', ',']);
                if !flags.contains(flag) && !global.contains(flag) {
                    wrong.push(format!(
                        "{}: `orchestrate {command} {flag}`: no such flag",
                        page.display()
                    ));
                }
            }
        }
    }
    assert!(shown >= 30, "only {shown} command lines found");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The experiment files a page names, as paths from the repository's root.
fn named_experiments(text: &str) -> BTreeSet<PathBuf> {
    let mut found = BTreeSet::new();
    for prefix in ["experiments/", "docs/tutorial/"] {
        for (at, _) in text.match_indices(prefix) {
            let name: String = text[at..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || "/_.-".contains(*c))
                .collect();
            if let Some(file) = name.strip_suffix('.').map_or(Some(name.as_str()), Some)
                && file.ends_with(".yaml")
            {
                found.insert(PathBuf::from(file));
            }
        }
    }
    found
}

#[test]
fn every_experiment_a_page_names_exists_and_passes_check() {
    let files = orchestrate::engine::FileHasher::open(
        std::env::temp_dir().join(format!("orchestrate-docs-{}.json", std::process::id())),
    );
    let mut named = BTreeSet::new();
    for page in pages() {
        named.extend(named_experiments(&std::fs::read_to_string(&page).unwrap()));
    }
    assert!(named.len() >= 10, "{named:?}");
    let mut wrong = Vec::new();
    for file in &named {
        let stem = file.file_stem().unwrap().to_string_lossy();
        if stem.chars().all(|c| c.is_ascii_uppercase() || c == '_') {
            continue; // a placeholder: `experiments/SWEEP.yaml`
        }
        if file.starts_with("experiments/parts") {
            // A part's file, which experiments include.
            if !file.exists() {
                wrong.push(format!("{}: no such file", file.display()));
            }
            continue;
        }
        if let Err(e) =
            orchestrate::load::load(&orchestrate::stages::AssemblyPipeline, file, &[], &files)
        {
            wrong.push(format!("{}: {e:#}", file.display()));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// ARCHITECTURE.md's worked example of a stage kind: each run of lines under a `// src/...`
/// comment of a `rust` block is in that file as written.
#[test]
fn the_architectures_worked_example_is_the_code() {
    let text = std::fs::read_to_string("ARCHITECTURE.md").unwrap();
    let mut checked = 0;
    for block in text.split("```rust\n").skip(1) {
        let block = &block[..block.find("```").unwrap()];
        let mut file: Option<String> = None;
        let mut chunk: Vec<&str> = Vec::new();
        let mut check = |file: &Option<String>, chunk: &mut Vec<&str>| {
            if let Some(file) = file {
                let code = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{file}: {e}"));
                let lines = chunk.join("\n");
                assert!(
                    code.contains(&lines),
                    "ARCHITECTURE.md's example is not in {file}:\n{lines}"
                );
                checked += 1;
            }
            chunk.clear();
        };
        for line in block.lines() {
            match line.strip_prefix("// ") {
                Some(rest) if rest.starts_with("src/") => {
                    check(&file, &mut chunk);
                    file = Some(rest.split(':').next().unwrap().to_string());
                }
                Some(_) if chunk.is_empty() => {}
                _ => chunk.push(line),
            }
        }
        check(&file, &mut chunk);
    }
    assert!(checked >= 4, "the worked example's blocks: {checked}");
}
