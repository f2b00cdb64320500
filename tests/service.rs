//! `orchestrate grasp` and `orchestrate serve` as a robot cell uses them, against real
//! processes on loopback: on a rendered peg frame, `grasp` gives the policy stage's own plan,
//! the Python client (`examples/grasp_client.py`) gets the same answer from the server, and a
//! battery of bad requests each gets a 4xx naming its field while the server keeps serving;
//! SIGTERM ends it cleanly.

use std::path::{Path, PathBuf};
use std::process::Command;

use base64::Engine as _;
use orchestrate::dataset::npz::npy;
use orchestrate::engine::Output;
use orchestrate::model::job::PlansOutput;
use orchestrate::stages::RenderOutput;
use serde_json::{Value, json};

mod common;
use common::server::{self, Server, json_output};

/// `orchestrate` with the tiny evaluation's settings.
fn orchestrate(cache: &Path) -> Command {
    server::orchestrate(cache, &common::TINY_EVALUATION)
}

/// `--depth`, `--mask` and `--frame` of a rendered frame.
fn frame_args<'a>(command: &'a mut Command, depth: &Path, mask: &Path) -> &'a mut Command {
    command
        .arg("--depth")
        .arg(depth)
        .arg("--mask")
        .arg(mask)
        .args(["--frame", "1000"])
}

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The answer without its timing, which is the only field that differs between runs.
fn timeless(mut answer: Value) -> Value {
    answer.as_object_mut().unwrap().remove("seconds");
    answer
}

/// A rendered peg frame (1000) with the plan the policy stage made on it.
fn rendered_frame(cache: &Path) -> (PathBuf, PathBuf, Value) {
    let (dag, outcomes) = common::run_file(
        Path::new("experiments/peg.yaml"),
        &common::TINY_EVALUATION,
        cache,
    );
    assert!(outcomes.ok(), "{:?}", outcomes.outcomes);
    let frames = RenderOutput::at(&common::out_dir(cache, &dag, "peg/render.tiny"));
    let plans = PlansOutput::at(&common::out_dir(cache, &dag, "peg/policy.base.tiny"))
        .plans()
        .unwrap();
    let plan = plans.frames.iter().find(|f| f.frame == 1000).unwrap();
    (
        frames.depth_path(1000),
        frames.mask_path(1000),
        serde_json::to_value(plan).unwrap(),
    )
}

#[test]
fn grasp_gives_the_policy_stages_plan_and_the_python_client_gets_it_from_the_server() {
    let cache = common::scratch("service-cache");
    let (depth, mask, stage) = rendered_frame(&cache);
    let answer = json_output(frame_args(
        orchestrate(&cache).args([
            "grasp",
            "--experiment",
            "experiments/peg.yaml",
            "--model",
            "base",
        ]),
        &depth,
        &mask,
    ));
    let grasp = &answer["grasp"];
    let planned = &stage["plan"]["grasp"];
    assert_eq!(grasp["center_px"], json!([planned["u"], planned["v"]]));
    assert_eq!(grasp["angle"], planned["angle"]);
    assert_eq!(grasp["depth"], planned["depth"]);
    let quality = |v: &Value| v.as_f64().unwrap() as f32;
    assert_eq!(
        quality(&grasp["q_value"]),
        quality(&stage["plan"]["quality"])
    );
    let [x, y, z] = ["x", "y", "z"].map(|k| grasp["pose"]["position"][k].clone());
    assert_eq!(json!([x, y, z]), stage["t_camera_grasp"]["position"]);
    // The experiment's camera is the set's: the world pose comes with it.
    assert!(grasp["world"]["pose"]["position"]["z"].as_f64().unwrap() < 0.1);
    assert_eq!(
        answer["policy"]["source"],
        "experiments/peg.yaml: peg/policy.base.tiny"
    );

    let server = Server::peg(&cache, &common::TINY_EVALUATION, "base");
    let python = concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/python");
    let served = json_output(frame_args(
        Command::new(python)
            .arg("examples/grasp_client.py")
            .arg("--url")
            .arg(format!("http://{}", server.addr)),
        &depth,
        &mask,
    ));
    assert_eq!(timeless(served), timeless(answer));
    assert!(server.stop().success());
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn bad_requests_get_a_4xx_naming_the_field_and_the_server_keeps_serving() {
    let cache = common::scratch("service-bad");
    // No experiment: no camera of its own, so a request must bring its intrinsics.
    let server = Server::start({
        let mut c = server::orchestrate(&cache, &[]);
        c.args([
            "serve",
            "--model",
            "models/gqcnn-2.0-base",
            "--max-body-mb",
            "4",
        ]);
        c
    });
    let k =
        json!({"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480});
    let table = |depth: &[f32], shape: &[usize]| json!({"npy": b64(&npy(depth, shape).unwrap())});
    let flat = vec![0.7f32; 480 * 640];
    let mut nan = flat.clone();
    nan[100] = f32::NAN;
    let cases: Vec<(&str, Value, u16, &str)> = vec![
        ("malformed JSON", json!("not json"), 400, "body"),
        ("no depth", json!({"intrinsics": k}), 400, "body"),
        (
            "a colour image",
            json!({"depth": table(&vec![0.7; 64 * 64 * 3], &[64, 64, 3]), "intrinsics": k}),
            422,
            "depth.npy",
        ),
        (
            "NaNs",
            json!({"depth": table(&nan, &[480, 640]), "intrinsics": k}),
            422,
            "depth",
        ),
        (
            "all zero",
            json!({"depth": table(&vec![0.0; 480 * 640], &[480, 640]), "intrinsics": k}),
            422,
            "depth",
        ),
        (
            "a mask of the wrong size",
            json!({"depth": table(&flat, &[480, 640]), "intrinsics": k,
                   "mask": {"npy": b64(&npy(&[1u8; 100], &[10, 10]).unwrap())}}),
            422,
            "mask",
        ),
        (
            "no intrinsics",
            json!({"depth": table(&flat, &[480, 640])}),
            422,
            "intrinsics",
        ),
        (
            "not base64",
            json!({"depth": {"npy": "%%%"}, "intrinsics": k}),
            422,
            "depth.npy",
        ),
    ];
    for (what, request, status, field) in &cases {
        let (got, body) = server.grasp(request);
        assert_eq!(got, *status, "{what}: {body}");
        assert_eq!(body["field"], *field, "{what}: {body}");
        assert!(!body["expected"].as_str().unwrap().is_empty(), "{what}");
    }
    // Larger than the limit: refused before it is read.
    let (status, body) = server.send("POST", "/grasp", &vec![b' '; 5 << 20]);
    assert_eq!((status, &body["field"]), (413, &json!("body")), "{body}");
    // A flat table: no grasp, said in words, not an error.
    let (status, body) =
        server.grasp(&json!({"depth": table(&flat, &[480, 640]), "intrinsics": k}));
    assert_eq!(status, 200, "{body}");
    assert!(body["grasp"].is_null());
    assert!(
        body["no_grasp"]
            .as_str()
            .unwrap()
            .contains("no antipodal grasp")
    );
    let (status, health) = server.send("GET", "/health", b"");
    assert_eq!(status, 200);
    assert_eq!(health["served"], 1);
    assert_eq!(health["refused"], cases.len() + 1);
    assert!(
        server.stop().success(),
        "SIGTERM ends the server with status 0"
    );
    let _ = std::fs::remove_dir_all(&cache);
}
