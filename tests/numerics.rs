//! Exact numerics: a libtorch stage's bytes depend on its key alone. The digests fixture's
//! libtorch stages (finetune, the pretraining chunk, both policies) run into fresh caches with
//! `-j 2`, with `-j 1`, and with every library capped below this machine's ISA in the
//! environment the worker inherits; their outputs must be equal to the bit (without the pins,
//! each of those settings moves them: the README's "Numerics" table). As a control, a fast
//! fine-tune, which on a 2-core AVX2 machine differs from exact only in the library of its fully
//! connected layers (MKL's native branch instead of oneDNN), writes other bytes. Fast keys
//! differ from exact ones and name the thread count.

use std::collections::BTreeMap;
use std::path::Path;

use orchestrate::engine::{Dag, Store};
use orchestrate::model::numerics::{Mode, Numerics};

mod common;
use common::digest::{Canon, FIXTURE};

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

/// The digests of every libtorch stage instance of a run, by label.
fn libtorch_digests(name: &str, sets: &[&str], jobs: usize) -> BTreeMap<String, String> {
    let cache = common::scratch(&format!("numerics-{name}"));
    let (dag, report) = common::run_file_jobs(Path::new(FILE), sets, &cache, jobs);
    assert!(report.ok(), "{name}: {:?}", report.outcomes);
    let digests = digests_of(&dag, &cache, &LIBTORCH);
    std::fs::remove_dir_all(&cache).unwrap();
    digests
}

fn digests_of(dag: &Dag, cache: &Path, kinds: &[&str]) -> BTreeMap<String, String> {
    let store = Store::open(cache).unwrap();
    let canon = Canon::new(cache);
    dag.graph
        .node_weights()
        .filter(|t| kinds.contains(&t.stage.kind()))
        .map(|t| {
            let d = canon.digest_dir(&store.out_dir(&t.key));
            (t.label().to_string(), d.to_hex().to_string())
        })
        .collect()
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

#[test]
fn exact_bytes_depend_on_the_key_alone() {
    let _env = ENVIRONMENT.lock().unwrap();
    let reference = libtorch_digests("j2", &FIXTURE, 2);
    assert_eq!(
        reference.len(),
        4,
        "finetune, pretrain and two policies: {reference:?}"
    );
    assert_eq!(libtorch_digests("j1", &FIXTURE, 1), reference, "-j 1");
    set_caps(true);
    let capped = libtorch_digests("capped", &FIXTURE, 2);
    set_caps(false);
    assert_eq!(capped, reference, "libraries capped below AVX2, one thread");

    let mut fast = FIXTURE.to_vec();
    fast.push("finetune.train.numerics=fast");
    let fast = libtorch_digests("fast", &fast, 2);
    let label = "digests/finetune";
    assert_ne!(
        fast[label], reference[label],
        "a fast fine-tune runs under its own class"
    );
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
