//! A benchmark once per numerics mode, side by side in one `cargo bench` run: without
//! `--numerics`, the benchmark runs itself again with `--numerics exact`, then with
//! `--numerics fast`; with it, the process pins that mode's class (executing itself again in
//! the pinned environment where needed), as the libtorch worker does.

use std::process::Command;

use orchestrate::model::device::DeviceSetting;
use orchestrate::model::numerics::{Mode, Numerics};

/// This process's class and its arguments without `--numerics MODE`; no class in the parent,
/// which has then run every mode.
pub fn per_mode() -> (Option<Numerics>, Vec<String>) {
    let mut args: Vec<String> = std::env::args().collect();
    let Some(i) = args.iter().position(|a| a == "--numerics") else {
        for mode in ["exact", "fast"] {
            let status = Command::new(std::env::current_exe().unwrap())
                .args(&args[1..])
                .args(["--numerics", mode])
                .status()
                .unwrap();
            assert!(status.success(), "the {mode} run failed");
        }
        return (None, args);
    };
    let mode: Mode =
        serde_json::from_value(serde_json::json!(args[i + 1])).expect("--numerics exact or fast");
    args.drain(i..i + 2);
    let numerics = Numerics::resolve(mode, DeviceSetting::Cpu).unwrap();
    numerics.enter().unwrap();
    tch::set_num_threads(numerics.threads as i32);
    tch::set_num_interop_threads(1);
    println!("== {}", numerics.describe());
    (Some(numerics), args)
}
