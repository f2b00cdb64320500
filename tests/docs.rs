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
