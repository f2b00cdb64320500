//! `check` rejects what a stage would reject later, at the file, line and column of the value:
//! every file in `tests/bad/` includes a good experiment, spoils one setting, and says on its
//! first line (`# expect: LINE:COL: key.path: message`) the error it must give.

use std::path::{Path, PathBuf};

use orchestrate::engine::FileHasher;
use orchestrate::stages::AssemblyPipeline;

mod common;

const EXPECT: &str = "# expect: ";

/// The experiment files in `dir`, in order.
fn yaml_files(dir: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    files
}

/// What `check FILE` prints after `error: `.
fn check_error(file: &Path, files: &FileHasher) -> Option<String> {
    orchestrate::load::load(&AssemblyPipeline, file, &[], files)
        .err()
        .map(|e| format!("{e:#}"))
}

#[test]
fn every_bad_file_is_refused_at_its_value_with_its_message() {
    let files = yaml_files("tests/bad");
    assert!(files.len() >= 40, "{} bad files", files.len());
    let cache = common::scratch("check");
    let hasher = FileHasher::open(cache.join("files.json"));
    let mut wrong = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix(EXPECT))
            .unwrap_or_else(|| panic!("{}: the first line must be `{EXPECT}...`", file.display()));
        let want = format!("{}:{expect}", file.display());
        match check_error(file, &hasher) {
            Some(got) if got.contains(&want) => {}
            got => wrong.push(format!(
                "{}\n  want: {want}\n  got:  {}",
                file.display(),
                got.as_deref().unwrap_or("ok")
            )),
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
    assert!(wrong.is_empty(), "\n{}", wrong.join("\n"));
}

#[test]
fn the_shipped_experiments_pass() {
    let cache = common::scratch("check-ok");
    let hasher = FileHasher::open(cache.join("files.json"));
    // Every file, so that an experiment the README points to cannot rot unseen.
    let files = yaml_files("experiments");
    assert!(files.len() >= 10, "{files:?}");
    for file in &files {
        assert_eq!(check_error(file, &hasher), None, "{}", file.display());
    }
    let _ = std::fs::remove_dir_all(&cache);
}

const SCHEMA_PAGE: &str = "docs/schema.md";

#[test]
fn the_schema_page_is_what_orchestrate_schema_prints() {
    let generated = orchestrate::engine::Pipeline::reference(&AssemblyPipeline);
    assert!(generated.lines().count() > 150, "{generated}");
    let page = std::fs::read_to_string(SCHEMA_PAGE).unwrap();
    let (begin, end) = ("<!-- schema:begin -->\n", "<!-- schema:end -->");
    let (head, rest) = page
        .split_once(begin)
        .expect("the page has its begin marker");
    let (_, tail) = rest.split_once(end).expect("the page has its end marker");
    let written = format!("{head}{begin}{generated}{end}{tail}");
    if std::env::var_os("ORCHESTRATE_RECORD_SCHEMA").is_some() {
        std::fs::write(SCHEMA_PAGE, written).unwrap();
        return;
    }
    assert!(
        page == written,
        "{SCHEMA_PAGE} differs from `orchestrate schema`; write it again with \
         ORCHESTRATE_RECORD_SCHEMA=1 cargo test --test check"
    );
}
