//! The layering that ARCHITECTURE.md promises and the module system alone does not keep: the
//! engine (crates/orchestrate-engine: stage, DAG, key, store, rebuilder, trace, scheduler),
//! which the compiler keeps from the domain modules, names no stage kind and depends on no
//! crate of the application; the domain modules do not import each other. (That tests and benches import nothing from the
//! command line the compiler keeps: `cli` is private.)

use std::path::Path;

use orchestrate::engine::FileHasher;
use orchestrate::stages::AssemblyPipeline;

#[path = "common/elf.rs"]
mod elf;
use elf::{names_libtorch, needed_libraries};

/// A file's code without its comments and unit tests.
fn code_of(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let code = text.split("#[cfg(test)]").next().unwrap();
    code.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// The code of every file of the engine core.
fn engine_code() -> Vec<(String, String)> {
    let mut files: Vec<_> = std::fs::read_dir("crates/orchestrate-engine/src")
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|path| (path.display().to_string(), code_of(&path)))
        .collect()
}

/// Every `.rs` file under `path` (itself, if a file).
fn rust_files(path: &Path, out: &mut Vec<std::path::PathBuf>) {
    if path.is_dir() {
        for entry in std::fs::read_dir(path).unwrap() {
            rust_files(&entry.unwrap().path(), out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

/// Layers, not a web: of the crate's top-level modules, no two use each other (a type both
/// need lives below both: `stats::Rate`, `numerics::Mode`, `render::frames::Jaw`), so that
/// each can become a crate of its own.
#[test]
fn no_two_modules_import_each_other() {
    use std::collections::{BTreeMap, BTreeSet};
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for entry in std::fs::read_dir("src").unwrap() {
        let path = entry.unwrap().path();
        let module = path.file_stem().unwrap().to_string_lossy().into_owned();
        let mut files = Vec::new();
        rust_files(&path, &mut files);
        for file in files {
            let code = code_of(&file);
            for (at, _) in code.match_indices("crate::") {
                let name: String = code[at + 7..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if name != module {
                    uses.entry(module.clone()).or_default().insert(name);
                }
            }
        }
    }
    let mut both = Vec::new();
    for (a, used) in &uses {
        for b in used {
            if a < b && uses.get(b).is_some_and(|u| u.contains(a)) {
                both.push(format!("{a} <-> {b}"));
            }
        }
    }
    assert!(uses.len() > 15, "{uses:?}");
    assert!(both.is_empty(), "modules that use each other: {both:?}");
}

/// The same one level down: of the files of a module's folder, no two use each other through
/// `super::` (a shared item lives in the folder's `mod.rs`, or in one of the two).
#[test]
fn no_two_sibling_modules_import_each_other() {
    use std::collections::BTreeSet;
    let mut dirs = Vec::new();
    let mut files = Vec::new();
    rust_files(Path::new("src"), &mut files);
    for f in &files {
        let dir = f.parent().unwrap().to_path_buf();
        if !dirs.contains(&dir) {
            dirs.push(dir);
        }
    }
    let mut both = Vec::new();
    for dir in dirs {
        let siblings: Vec<(String, String)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "rs") && !p.ends_with("mod.rs"))
            .map(|p| {
                (
                    p.file_stem().unwrap().to_string_lossy().into_owned(),
                    code_of(&p),
                )
            })
            .collect();
        // `super::name` or a name in a group, `super::{a, name, ...}`.
        let uses = |code: &str, name: &str| {
            let word = |rest: &str| !rest.starts_with(|c: char| c.is_alphanumeric() || c == '_');
            let direct = code
                .match_indices(&format!("super::{name}"))
                .any(|(at, m)| word(&code[at + m.len()..]));
            let grouped = code.match_indices("super::{").any(|(at, m)| {
                let group = &code[at + m.len()..];
                let group = &group[..group.find('}').unwrap_or(group.len())];
                group.split(',').any(|item| item.trim() == name)
            });
            direct || grouped
        };
        let mut seen = BTreeSet::new();
        for (a, code_a) in &siblings {
            for (b, code_b) in &siblings {
                if a < b && uses(code_a, b) && uses(code_b, a) && seen.insert((a, b)) {
                    both.push(format!("{}: {a} <-> {b}", dir.display()));
                }
            }
        }
    }
    assert!(
        both.is_empty(),
        "sibling modules that use each other: {both:?}"
    );
}

/// The engine is a crate of its own, so the compiler keeps it from the domain: what is left to
/// check is that it never gains the application as a dependency.
#[test]
fn the_engine_crate_depends_on_nothing_of_the_application() {
    let manifest = std::fs::read_to_string("crates/orchestrate-engine/Cargo.toml").unwrap();
    let deps = &manifest[manifest.find("[dependencies]").unwrap()..];
    let ours: Vec<&str> = deps
        .lines()
        .filter_map(|l| l.split_once('=').map(|(name, _)| name.trim()))
        .filter(|name| name.starts_with("orchestrate"))
        .collect();
    assert_eq!(
        ours,
        ["orchestrate-derive"],
        "the engine's own crates: {ours:?}"
    );
}

/// ARCHITECTURE's invariant "the domain modules know nothing of the engine": only the stage
/// adapters, the loading and the command line see both.
#[test]
fn the_domain_modules_name_no_part_of_the_engine() {
    let domain = [
        "scene",
        "grasp",
        "render",
        "dataset",
        "model",
        "robot",
        "policy",
        "evaluate",
        "dynamics",
        "recording",
        "report",
        "stats",
        "numerics",
        "random",
    ];
    for module in domain {
        let dir = Path::new("src").join(module);
        let path = if dir.is_dir() {
            dir
        } else {
            dir.with_extension("rs")
        };
        let mut files = Vec::new();
        rust_files(&path, &mut files);
        assert!(!files.is_empty(), "no module {module}");
        for file in files {
            let code = code_of(&file);
            for engine in ["crate::engine", "orchestrate_engine"] {
                assert!(
                    !code.contains(engine),
                    "{} names `{engine}`: a domain module knows nothing of the engine",
                    file.display()
                );
            }
        }
    }
}

#[test]
fn the_engine_core_names_no_stage_kind() {
    let files = FileHasher::open(std::env::temp_dir().join("orchestrate-boundaries-files.json"));
    let mut kinds: Vec<&str> = Vec::new();
    for file in [
        "experiments/peg.yaml",
        "experiments/pretrain.yaml",
        "experiments/peg-crop-sweep.yaml",
    ] {
        let dag = orchestrate::load::load(&AssemblyPipeline, Path::new(file), &[], &files)
            .unwrap()
            .dag;
        kinds.extend(dag.graph.node_weights().map(|t| t.stage.kind()));
    }
    kinds.sort();
    kinds.dedup();
    assert!(
        kinds.len() >= 9,
        "the experiments show most kinds: {kinds:?}"
    );
    for (path, code) in engine_code() {
        for kind in &kinds {
            assert!(
                !code.contains(&format!("\"{kind}\"")),
                "{path} names the stage kind `{kind}`: what a kind needs, its stage declares"
            );
        }
    }
}

#[test]
fn only_the_worker_binary_links_libtorch() {
    // ARCHITECTURE's invariant: loading libtorch costs a process about 0.3 s, and the
    // orchestrator starts for every command. The worker is the control: it must name them.
    let orchestrator = needed_libraries(env!("CARGO_BIN_EXE_orchestrate").as_ref());
    assert!(
        !orchestrator.is_empty() && !names_libtorch(&orchestrator),
        "the orchestrate binary needs {orchestrator:?}"
    );
    let worker = needed_libraries(env!("CARGO_BIN_EXE_orchestrate-torch").as_ref());
    assert!(names_libtorch(&worker), "the worker needs only {worker:?}");
}
