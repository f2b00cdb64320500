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

/// A user's round pin that includes `experiments/peg.yaml` for everything else inherits the
/// policy's depth range written for the peg's boxes; `check` refuses it where it was written,
/// with the depths that do close on the pin.
#[test]
fn a_depth_range_inherited_for_another_part_is_refused_where_it_was_written() {
    let dir = common::scratch("check-inherited");
    let bad = std::fs::read_to_string("tests/bad/policy-depth-range-other-part.yaml").unwrap();
    let peg = std::fs::canonicalize("experiments/peg.yaml").unwrap();
    // The bad file without its own range: the peg's is the one left.
    let pin: String = bad
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("evaluate:"))
        .map(|l| l.replace("../../experiments/peg.yaml", peg.to_str().unwrap()) + "\n")
        .collect();
    let file = dir.join("pin.yaml");
    std::fs::write(&file, pin).unwrap();
    let hasher = FileHasher::open(dir.join("files.json"));
    let got = check_error(&file, &hasher).expect("refused");
    let written = format!("{}:98:", peg.display());
    assert!(got.contains(&written), "{got}");
    assert!(got.contains("3.2 to 11.1 mm under its top"), "{got}");
    let _ = std::fs::remove_dir_all(&dir);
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

/// Every number an experiment file writes, with its line and column: the file's own tree, its
/// includes apart.
fn numbers(node: &orchestrate::spec::Node, path: &str, out: &mut Vec<(String, u32, u32)>) {
    use orchestrate::spec::Value;
    match &node.value {
        Value::Int(_) | Value::Float(_) => {
            out.push((path.to_string(), node.origin.line, node.origin.column))
        }
        Value::Seq(items) => {
            for (i, item) in items.iter().enumerate() {
                numbers(item, &format!("{path}[{i}]"), out);
            }
        }
        Value::Map(entries) => {
            for e in entries {
                let key = if path.is_empty() {
                    e.key.clone()
                } else {
                    format!("{path}.{}", e.key)
                };
                numbers(&e.value, &key, out);
            }
        }
        _ => {}
    }
}

/// `text` with the YAML scalar at `line`:`column` (1-based) replaced by `with`.
fn replace_scalar(text: &str, line: u32, column: u32, with: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let l = &mut lines[line as usize - 1];
    let start = l
        .char_indices()
        .nth(column as usize - 1)
        .map_or(l.len(), |(i, _)| i);
    let end = l[start..]
        .find(|c: char| c.is_whitespace() || ",]}#".contains(c))
        .map_or(l.len(), |n| start + n);
    l.replace_range(start..end, with);
    lines.join("\n") + "\n"
}

/// A copy of the checkout in `dir` made of symbolic links, but for `file` (relative to the
/// checkout), which is written with `text`: includes and paths resolve as in the checkout.
fn mirror_with(dir: &Path, file: &Path, text: &str) {
    let _ = std::fs::remove_dir_all(dir);
    let root = std::env::current_dir().unwrap();
    let mut from = root.clone();
    let mut to = dir.to_path_buf();
    for part in file.parent().unwrap().components() {
        std::fs::create_dir_all(&to).unwrap();
        for entry in std::fs::read_dir(&from).unwrap() {
            let name = entry.unwrap().file_name();
            if name != part.as_os_str() {
                std::os::unix::fs::symlink(from.join(&name), to.join(&name)).unwrap();
            }
        }
        from.push(part);
        to.push(part);
    }
    std::fs::create_dir_all(&to).unwrap();
    for entry in std::fs::read_dir(&from).unwrap() {
        let name = entry.unwrap().file_name();
        if name != file.file_name().unwrap() {
            std::os::unix::fs::symlink(from.join(&name), to.join(&name)).unwrap();
        }
    }
    std::fs::write(dir.join(file), text).unwrap();
}

/// The fuzz finding of issue 48 (an obstacle 1e308 m tall panicked inside parry) by its kind:
/// every number of the paper's experiment, its part and the pretraining set to each of the
/// values no setting takes is refused at its own line and column, and nothing panics.
#[test]
fn an_absurd_number_in_any_numeric_field_is_refused_at_its_value() {
    let cases = [
        ("experiments/peg.yaml", "experiments/peg.yaml"),
        ("experiments/peg.yaml", "experiments/parts/peg.yaml"),
        ("experiments/pretrain.yaml", "experiments/pretrain.yaml"),
        ("experiments/assembly.yaml", "experiments/assembly.yaml"),
    ];
    let absurd = ["1e308", "-1e308", ".nan", ".inf", "-.inf"];
    let cache = common::scratch("check-absurd");
    let hasher = FileHasher::open(cache.join("files.json"));
    let mirror = cache.join("checkout");
    let (mut tried, mut wrong) = (0, Vec::new());
    for (entry, file) in cases {
        let text = std::fs::read_to_string(file).unwrap();
        let tree = orchestrate::spec::parse_text(&text, file).unwrap();
        let mut found = Vec::new();
        numbers(&tree, "", &mut found);
        assert!(found.len() >= 5, "{file}: {found:?}");
        for (path, line, column) in found {
            for value in absurd {
                mirror_with(
                    &mirror,
                    Path::new(file),
                    &replace_scalar(&text, line, column, value),
                );
                let at = format!("{}:{line}:{column}: ", mirror.join(file).display());
                let got = std::panic::catch_unwind(|| check_error(&mirror.join(entry), &hasher));
                tried += 1;
                match got {
                    Ok(Some(error)) if error.contains(&at) => {}
                    Ok(got) => wrong.push(format!(
                        "{file}: {path} = {value}: want an error at {at}, got: {}",
                        got.as_deref().unwrap_or("ok")
                    )),
                    Err(_) => wrong.push(format!("{file}: {path} = {value}: panicked")),
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
    assert!(tried >= 400, "{tried} mutations");
    assert!(
        wrong.is_empty(),
        "{} of {tried}:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

/// `check FILE --set ...`: what a newcomer met with the tutorial's part, each at the value
/// they gave.
#[test]
fn a_newcomers_settings_are_located_and_explained() {
    let cache = common::scratch("check-newcomer");
    let hasher = FileHasher::open(cache.join("files.json"));
    let file = Path::new("docs/tutorial/my-bracket.yaml");
    let with = |set: &str| {
        let sets = orchestrate::spec::parse_sets(&[set.to_string()]).unwrap();
        orchestrate::load::load(&AssemblyPipeline, file, &sets, &hasher)
    };
    let error = |set: &str| format!("{:#}", with(set).err().expect(set));
    // A mesh in millimetres declared in centimetres overlaps the fixture: the message names
    // the size it was read at and the unit.
    let e = error("part.mesh.unit=cm");
    assert!(
        e.contains("read in `cm`, is 800.0 x 300.0 x 560.0 mm")
            && e.contains("`part.mesh.unit` is the likely cause"),
        "{e}"
    );
    // A value given with --set inside a mapping of the included file: the error is at --set.
    let e = error("place.part_pose.position=[0.5, 0.3, 0.0]");
    assert!(e.starts_with("--set #1:1:26: place.part_pose: "), "{e}");
    // The schema's own spelling of a list item, and a title that follows the frames.
    let loaded = with("evaluate.sets[0].frames=2").unwrap();
    let report = loaded
        .dag
        .graph
        .node_weights()
        .find(|t| t.stage.kind() == "report")
        .unwrap();
    let titles = report.params.to_string();
    assert!(
        titles.contains("extrinsics (2 frames)") && titles.contains("camera (100 frames)"),
        "{titles}"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
