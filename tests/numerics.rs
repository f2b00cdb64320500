//! A key names one artifact, byte for byte. The digests fixture runs cold into two cache
//! folders with `-j 2` and `-j 1`: every file of every artifact must be equal, nothing dropped
//! or masked (no timing, host or path may enter an output), and again after the cache is moved.
//! The libtorch stages (finetune, the pretraining chunk, the policies) run in exact numerics,
//! whose bytes depend on their key alone: equal with every library capped below this machine's
//! ISA in the environment the worker inherits, and on an emulated CPU of the other vendor
//! (QEMU's user mode; without the pins, each of those settings moves them: docs/numerics.md's
//! "Numerics" table). As a control, a fast fine-tune, which on a 2-core AVX2 machine differs
//! from exact only in the library of its fully connected layers (MKL's native branch instead of
//! oneDNN), writes other bytes. Fast keys differ from exact ones and name the thread count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use orchestrate::engine::{Dag, Store};
use orchestrate::model::numerics::{Mode, Numerics};

mod common;
use common::digest::{FIXTURE, Keys, digest_dir};

const FILE: &str = "tests/fixtures/digests.yaml";
const LIBTORCH: [&str; 3] = ["finetune", "train", "policy"];

/// Below AVX2 for every library in the wheel, and one thread.
const CAPS: [(&str, &str); 6] = [
    ("ONEDNN_MAX_CPU_ISA", "SSE41"),
    ("DNNL_MAX_CPU_ISA", "SSE41"),
    ("ATEN_CPU_CAPABILITY", "default"),
    ("MKL_CBWR", "SSE4_2"),
    ("OMP_NUM_THREADS", "1"),
    ("MKL_NUM_THREADS", "1"),
];

/// A cold run of the fixture into a fresh cache `numerics-<name>`: its DAG and that cache.
fn cold_run(name: &str, sets: &[&str], jobs: usize) -> (Dag, PathBuf) {
    let cache = common::scratch(&format!("numerics-{name}"));
    let (dag, report) = common::run_file_jobs(Path::new(FILE), sets, &cache, jobs);
    assert!(report.ok(), "{name}: {:?}", report.outcomes);
    (dag, cache)
}

/// The digest of every file of every artifact of the given kinds (all with `None`), by label:
/// the bytes as written, nothing dropped or masked.
fn digests_of(dag: &Dag, cache: &Path, kinds: Option<&[&str]>) -> BTreeMap<String, String> {
    let store = Store::open(cache).unwrap();
    dag.graph
        .node_weights()
        .filter(|t| kinds.is_none_or(|k| k.contains(&t.stage.kind())))
        .map(|t| {
            let d = digest_dir(&store.out_dir(&t.key), Keys::AsWritten);
            (t.label().to_string(), d.to_hex().to_string())
        })
        .collect()
}

/// A cold run's digests, its cache removed.
fn cold_digests(name: &str, sets: &[&str], jobs: usize) -> BTreeMap<String, String> {
    let (dag, cache) = cold_run(name, sets, jobs);
    let digests = digests_of(&dag, &cache, None);
    std::fs::remove_dir_all(&cache).unwrap();
    digests
}

/// The tests of this binary that read or change the environment take turns.
static ENVIRONMENT: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn set_caps(on: bool) {
    for (k, v) in CAPS {
        // SAFETY: under ENVIRONMENT, between runs, while no other thread of this binary reads
        // the environment (the workers get a copy when spawned).
        unsafe {
            if on {
                std::env::set_var(k, v);
            } else {
                std::env::remove_var(k);
            }
        }
    }
}

/// Every artifact of two cold builds in two cache folders, with `-j 2` and `-j 1`, is the same
/// bytes, file for file; so after the cache is moved (and nothing is rebuilt).
#[test]
fn exact_bytes_depend_on_the_key_alone() {
    let _env = ENVIRONMENT.lock().unwrap();
    let (dag, cache) = cold_run("j2", &FIXTURE, 2);
    let reference = digests_of(&dag, &cache, None);
    let libtorch = digests_of(&dag, &cache, Some(&LIBTORCH));
    assert_eq!(
        libtorch.len(),
        4,
        "finetune, pretrain and two policies: {libtorch:?}"
    );
    assert!(reference.len() >= 12, "{reference:?}");
    assert_eq!(cold_digests("j1", &FIXTURE, 1), reference, "-j 1");

    let moved = cache.with_file_name(format!("orchestrate-numerics-moved-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&moved);
    std::fs::rename(&cache, &moved).unwrap();
    let (dag, report) = common::run_file(Path::new(FILE), &FIXTURE, &moved);
    assert!(
        report.ok() && report.built() == 0,
        "a moved cache rebuilt: {:?}",
        report.outcomes
    );
    assert_eq!(digests_of(&dag, &moved, None), reference, "the moved cache");
    std::fs::remove_dir_all(&moved).unwrap();

    set_caps(true);
    let capped = cold_digests("capped", &FIXTURE, 2);
    set_caps(false);
    assert_eq!(capped, reference, "libraries capped below AVX2, one thread");

    let mut fast = FIXTURE.to_vec();
    fast.push("finetune.train.numerics=fast");
    let fast = cold_digests("fast", &fast, 2);
    let label = "digests/finetune";
    assert_ne!(
        fast[label], reference[label],
        "a fast fine-tune runs under its own class"
    );
}

/// The CPU models QEMU emulates for this machine: the other vendor's (the pins must hold
/// whatever a library reads of `cpuid`), and the same without a level-3 cache (the libraries
/// size their blocks by the caches). Both have AVX2, which exact numerics need.
fn emulated_models() -> [&'static str; 2] {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    if cpuinfo.contains("GenuineIntel") {
        ["EPYC-Rome", "EPYC-Rome,l3-cache=off"]
    } else {
        ["Skylake-Client", "Skylake-Client,l3-cache=off"]
    }
}

/// A worker that runs under `qemu-x86_64 -cpu MODEL`, in the exact class's environment from
/// the start: pinning by re-executing itself would leave the emulator.
fn emulated_worker(dir: &Path, model: &str) -> PathBuf {
    let qemu = "qemu-x86_64";
    let found = std::process::Command::new(qemu).arg("-version").output();
    assert!(
        found.is_ok_and(|o| o.status.success()),
        "{qemu} is missing: install Debian's qemu-user (scripts/setup --deps does)"
    );
    let worker = orchestrate::stages::worker_path().unwrap();
    let env: Vec<String> = Numerics::EXACT
        .environment()
        .into_iter()
        .map(|(k, v)| match v {
            Some(v) => format!("{k}={v}"),
            None => format!("-u {k}"),
        })
        .collect();
    let path = dir.join(format!("worker-{}", model.replace([',', '='], "-")));
    std::fs::write(
        &path,
        format!(
            "#!/bin/sh\nexec env {} {qemu} -cpu {model} {} \"$@\"\n",
            env.join(" "),
            worker.canonicalize().unwrap().display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    path
}

/// The libtorch stages on a CPU of the other vendor, and on one with other caches, under QEMU's
/// user-mode emulation, write the bytes they write natively: a copy of a native cache with those
/// stages' artifacts deleted is built again with the emulated worker. The fixture's libtorch
/// kinds on less work, since emulation runs them some 30 times slower: the fine-tune without
/// its four symmetries (its frozen prefix was 82 of its 92 s emulated), one policy.
#[test]
fn exact_bytes_hold_on_an_emulated_cpu_of_the_other_vendor() {
    let _env = ENVIRONMENT.lock().unwrap();
    let mut sets = FIXTURE.to_vec();
    sets.extend([
        "finetune.train.augment.symmetrize=false",
        "evaluate.models=[{name: tuned, model: finetuned}]",
    ]);
    let (dag, native) = cold_run("native", &sets, 2);
    let reference = digests_of(&dag, &native, None);
    let scripts = common::scratch("numerics-workers");
    for model in emulated_models() {
        let cache = native.with_file_name(format!(
            "orchestrate-numerics-{}-{}",
            model.replace([',', '='], "-"),
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&cache);
        let copied = std::process::Command::new("cp")
            .arg("-a")
            .arg(&native)
            .arg(&cache)
            .status()
            .unwrap();
        assert!(copied.success());
        let store = Store::open(&cache).unwrap();
        for t in dag.graph.node_weights() {
            if LIBTORCH.contains(&t.stage.kind()) {
                assert!(store.remove(&t.key).unwrap());
            }
        }
        // SAFETY: under ENVIRONMENT, while no other thread of this binary reads the
        // environment (the workers get a copy when spawned).
        unsafe {
            std::env::set_var(
                orchestrate::stages::WORKER_ENV,
                emulated_worker(&scripts, model),
            )
        };
        let (dag, report) = common::run_file(Path::new(FILE), &sets, &cache);
        unsafe { std::env::remove_var(orchestrate::stages::WORKER_ENV) };
        assert!(report.ok(), "{model}: {:?}", report.outcomes);
        assert_eq!(
            report.built(),
            3,
            "{model}: the libtorch stages alone: {:?}",
            report.outcomes
        );
        let vendor = if model.starts_with("EPYC") {
            "AuthenticAMD"
        } else {
            "GenuineIntel"
        };
        for t in dag
            .graph
            .node_weights()
            .filter(|t| LIBTORCH.contains(&t.stage.kind()))
        {
            let log = std::fs::read_to_string(store.artifact_dir(&t.key).join("log.txt")).unwrap();
            assert!(
                log.contains(&format!(" on {vendor}")),
                "{model}: {} ran on another CPU:\n{log}",
                t.label()
            );
        }
        assert_eq!(digests_of(&dag, &cache, None), reference, "{model}");
        std::fs::remove_dir_all(&cache).unwrap();
    }
    std::fs::remove_dir_all(&native).unwrap();
    std::fs::remove_dir_all(&scripts).unwrap();
}

#[test]
fn a_fast_key_differs_from_the_exact_one_and_names_the_threads() {
    let _env = ENVIRONMENT.lock().unwrap();
    let files =
        orchestrate::engine::FileHasher::open(common::scratch("numerics-keys").join("files.json"));
    let key_of = |sets: &[&str]| {
        let dag = common::load(Path::new(FILE), sets, &files).unwrap().dag;
        let task = dag
            .graph
            .node_weights()
            .find(|t| t.label() == "digests/finetune")
            .unwrap();
        (task.key, task.stage.params()["numerics"].clone())
    };
    let (exact, exact_class) = key_of(&[]);
    let (fast, fast_class) = key_of(&["finetune.train.numerics=fast"]);
    assert_ne!(exact, fast);
    assert_eq!(
        exact_class,
        serde_json::to_value(Numerics::EXACT).unwrap(),
        "the key covers the exact class"
    );
    let here = Numerics::resolve(Mode::Fast, Default::default()).unwrap();
    assert_eq!(fast_class, serde_json::to_value(here).unwrap());
    assert_eq!(
        fast_class["threads"],
        std::thread::available_parallelism().unwrap().get()
    );
}
