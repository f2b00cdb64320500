//! The layering that ARCHITECTURE.md promises and the module system alone does not keep: the
//! engine core (stage, DAG, key, store, rebuilder, trace, scheduler) knows no executor but its
//! own, no stage kind and no domain module. (That tests and benches import nothing from the
//! command line the compiler keeps: `cli` is private.)

use std::path::Path;

use orchestrate::engine::FileHasher;
use orchestrate::stages::AssemblyPipeline;

#[path = "common/elf.rs"]
mod elf;
use elf::{names_libtorch, needed_libraries};

/// The code of every file of the engine core, without comments and unit tests.
fn engine_code() -> Vec<(String, String)> {
    let mut files: Vec<_> = std::fs::read_dir("src/engine")
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap();
            let code: String = code
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .map(|l| format!("{l}\n"))
                .collect();
            (path.display().to_string(), code)
        })
        .collect()
}

#[test]
fn the_engine_core_imports_only_itself() {
    // did_you_mean is a string utility the target and input errors share with the spec's.
    let allowed = ["crate::engine", "crate::spec::did_you_mean"];
    for (path, code) in engine_code() {
        assert!(
            !code.contains("super::super"),
            "{path} reaches out of the engine through `super::super`"
        );
        for (at, _) in code.match_indices("crate::") {
            let rest = &code[at..];
            assert!(
                allowed.iter().any(|a| rest.starts_with(a)),
                "{path} names `{}`: the engine core may use only {allowed:?}",
                rest.split(|c: char| !(c.is_alphanumeric() || c == ':' || c == '_'))
                    .next()
                    .unwrap()
            );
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
