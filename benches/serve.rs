//! `cargo bench --bench serve`: `orchestrate serve` under load on loopback. The server plans
//! with `experiments/peg.yaml`'s base policy stage (the shipped GQCNN-2.0, the peg's search);
//! N = 1, 4 and 16 clients each send their share of a bounded number of requests, each a
//! rendered peg frame as a base64 `.npz` with its mask, one connection per request. Printed
//! per N: throughput, p50 and p99 latency (the client's, request sent to answer read), failed
//! requests, and the policy's own time per frame (the answers' `seconds`: planning alone, in
//! the server's model thread) with p50's ratio to it.
//!
//! The target (issue 33): at N = 1, p50 at most 1.2x the policy's time; at N = 16, no failed
//! request (the model thread plans one at a time, so there p50 is about 16 policy times).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use base64::Engine as _;
use orchestrate::engine::Output;
use orchestrate::stages::RenderOutput;
use serde_json::json;

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // The benchmark uses a part of the tests' helpers.
mod common;
use common::median;
use common::server::{Server, send};

/// Rendered frames the requests cycle through.
const FRAMES: u64 = 8;
/// (clients, requests in all).
const LOADS: [(usize, usize); 3] = [(1, 12), (4, 24), (16, 48)];

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let cache = common::scratch("serve-bench");
    let sets = [
        "finetune=null".to_string(),
        "evaluate.models=[{name: base, model: {folder: models/gqcnn-2.0-base}, crop_size: 96}]"
            .to_string(),
        format!(
            "evaluate.sets=[{{name: bench, camera: train, frames: {FRAMES}, first_frame: 1000}}]"
        ),
    ];
    let set_refs: Vec<&str> = sets.iter().map(String::as_str).collect();
    // Render the frames (the policy stage runs too: its plans are not used here).
    let (dag, outcomes) = common::run_file(Path::new("experiments/peg.yaml"), &set_refs, &cache);
    assert!(outcomes.ok(), "{:?}", outcomes.outcomes);
    let frames = RenderOutput::at(&common::out_dir(&cache, &dag, "peg/render.bench"));
    let b64 = |path: &Path| {
        base64::engine::general_purpose::STANDARD.encode(std::fs::read(path).unwrap())
    };
    let requests: Arc<Vec<Vec<u8>>> = Arc::new(
        (1000..1000 + FRAMES)
            .map(|i| {
                json!({
                    "depth": {"npz": b64(&frames.depth_path(i))},
                    "mask": {"png": b64(&frames.mask_path(i))},
                    "frame": i,
                })
                .to_string()
                .into_bytes()
            })
            .collect(),
    );
    let server = Server::peg(&cache, &set_refs, "base");
    println!(
        "orchestrate serve, experiments/peg.yaml's base policy, {FRAMES} peg frames (640 x 480 \
         .npz + mask, {} KiB a request), {} cores",
        requests[0].len() / 1024,
        std::thread::available_parallelism().map_or(1, usize::from)
    );
    println!(
        "{:>7} {:>8} {:>6} {:>10} {:>8} {:>8} {:>10} {:>12}",
        "clients", "requests", "failed", "req/s", "p50 s", "p99 s", "policy s", "p50/policy"
    );
    for (clients, total) in LOADS {
        let start = Instant::now();
        let workers: Vec<_> = (0..clients)
            .map(|c| {
                let (requests, addr) = (requests.clone(), server.addr.clone());
                std::thread::spawn(move || {
                    let mut out = Vec::new();
                    for r in (c..total).step_by(clients) {
                        let t = Instant::now();
                        let (status, answer) =
                            send(&addr, "POST", "/grasp", &requests[r % requests.len()]);
                        out.push((
                            status,
                            t.elapsed().as_secs_f64(),
                            answer["seconds"].as_f64(),
                        ));
                    }
                    out
                })
            })
            .collect();
        let results: Vec<(u16, f64, Option<f64>)> = workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect();
        let wall = start.elapsed().as_secs_f64();
        let failed = results.iter().filter(|r| r.0 != 200).count();
        let mut latency: Vec<f64> = results.iter().map(|r| r.1).collect();
        latency.sort_by(f64::total_cmp);
        let p99 = latency[((latency.len() as f64 * 0.99).ceil() as usize).min(latency.len()) - 1];
        let policy: Vec<f64> = results.iter().filter_map(|r| r.2).collect();
        let (p50, policy) = (median(latency.clone()), median(policy));
        println!(
            "{clients:>7} {total:>8} {failed:>6} {:>10.2} {p50:>8.3} {p99:>8.3} {policy:>10.3} {:>12.2}",
            total as f64 / wall,
            p50 / policy
        );
    }
    assert!(server.stop().success());
    let _ = std::fs::remove_dir_all(&cache);
}
