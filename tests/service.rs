//! `orchestrate grasp` and `orchestrate serve` as a robot cell uses them, against real
//! processes on loopback: on a rendered peg frame, `grasp` gives the policy stage's own plan,
//! the Python client (`examples/grasp_client.py`) gets the same answer from the server, the
//! cell's loop (`examples/cell_loop.py`) moves to the server's grasp, on a structured-light
//! sensor's frames the Franka hand's grasp is on the part above the table, and a
//! battery of bad requests each gets a 4xx naming its field while the server keeps serving;
//! SIGTERM ends it cleanly.

use std::path::{Path, PathBuf};
use std::process::Command;

use base64::Engine as _;
use orchestrate::dataset::npz::npy;
use orchestrate::engine::Output;
use orchestrate::grasp::record::PoseRecord;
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

/// `--pose`'s text for a pose.
fn pose_arg(pose: &PoseRecord) -> String {
    let (p, q) = (pose.position, pose.quaternion_xyzw);
    format!(
        "{},{},{},{},{},{},{}",
        p[0], p[1], p[2], q[0], q[1], q[2], q[3]
    )
}

/// A rendered peg frame (1000) with the plan the policy stage made on it and the camera's pose.
fn rendered_frame(cache: &Path) -> (PathBuf, PathBuf, Value, PoseRecord) {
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
    let record = frames.record().unwrap();
    let shot = record.frames.iter().find(|f| f.index == 1000).unwrap();
    (
        frames.depth_path(1000),
        frames.mask_path(1000),
        serde_json::to_value(plan).unwrap(),
        shot.camera_pose.clone(),
    )
}

#[test]
fn grasp_gives_the_policy_stages_plan_and_the_python_client_gets_it_from_the_server() {
    let cache = common::scratch("service-cache");
    let (depth, mask, stage, camera) = rendered_frame(&cache);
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
    // Its `--set`s make a variant of the file, whose policy stage it names.
    assert_eq!(
        answer["policy"]["source"],
        format!(
            "experiments/peg.yaml: {}/policy.base.tiny",
            common::peg_variant(&common::TINY_EVALUATION)
        )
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

    // The cell's loop moves the TCP to the grasp the server gives for its capture.
    let moved = Command::new(python)
        .arg("examples/cell_loop.py")
        .arg("--url")
        .arg(format!("http://{}", server.addr))
        .arg("--pose")
        .arg(pose_arg(&camera))
        .arg(&depth)
        .output()
        .unwrap();
    assert!(
        moved.status.success(),
        "{}",
        String::from_utf8_lossy(&moved.stderr)
    );
    let targets: Vec<Value> = String::from_utf8(moved.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (_, direct) = server.grasp(&json!({
        "depth": {"npz": b64(&std::fs::read(&depth).unwrap())},
        "t_world_camera": camera,
        "frame": 0,
    }));
    let world = &direct["grasp"]["world"]["pose"];
    assert_eq!(targets.len(), 3, "{targets:?}");
    assert_eq!(targets[1]["target"], "grasp");
    assert_eq!(targets[1]["position"], world["position"]);
    assert_eq!(targets[1]["orientation"], world["orientation"]);
    let z = |t: &Value| t["position"]["z"].as_f64().unwrap();
    assert!(z(&targets[0]) > z(&targets[1]) && z(&targets[2]) > z(&targets[1]));
    assert!(server.stop().success());
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn the_grasp_command_says_what_is_wrong_in_its_own_flags() {
    let dir = common::scratch("grasp-words");
    let image = |name: &str, value: f32, [w, h]: [usize; 2]| {
        let path = dir.join(name);
        std::fs::write(&path, npy(&vec![value; w * h], &[h, w]).unwrap()).unwrap();
        path
    };
    let small = image("small.npy", 0.7, [100, 50]);
    let millimetres = image("mm.npy", 700.0, [640, 480]);
    let refused = |args: &[&str], depth: &Path| {
        let out = orchestrate(&dir.join("cache"))
            .arg("grasp")
            .args(args)
            .arg("--depth")
            .arg(depth)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {out:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let peg = ["--experiment", "experiments/peg.yaml", "--model", "base"];
    // Nothing is built for these: each is refused before any model is looked for.
    let folder = ["--model", "models/gqcnn-2.0-base"];
    for (args, depth, says) in [
        (
            &folder[..],
            &small,
            "--intrinsics: the camera's intrinsics, `--intrinsics fx,fy,cx,cy,width,height` \
             (pixels) or `--intrinsics primesense`: without `--experiment` there is no camera",
        ),
        (
            &[&folder[..], &["--intrinsics", "primesense"]].concat(),
            &small,
            "--depth: an image of the given (`--intrinsics`, else the experiment's) camera, \
             640 x 480 pixels, found 100 x 50: give `--intrinsics fx,fy,cx,cy,100,50` for the \
             camera that took it",
        ),
        (
            &[&folder[..], &["--intrinsics", "primesense"]].concat(),
            &millimetres,
            "--depth: depths in metres, found a median of 700 m",
        ),
        (
            &[&peg[..], &["--camera", "train"]].concat(),
            &small,
            "--camera train: expected a set of experiments/peg.yaml's `evaluate.sets`: `tiny` \
             (camera `train`); `train` is the camera of set `tiny`",
        ),
        (
            &[
                "--experiment",
                "experiments/peg.yaml",
                "--model",
                "finetuned",
            ],
            &small,
            "--model finetuned: expected a model of experiments/peg.yaml's `evaluate.models`: \
             base",
        ),
    ] {
        let err = refused(args, depth);
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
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
    // A NaN is a hole the planner fills; an infinity is no depth at all.
    let mut infinite = flat.clone();
    infinite[100] = f32::INFINITY;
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
            "an infinite depth",
            json!({"depth": table(&infinite, &[480, 640]), "intrinsics": k}),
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

/// A 10 x 20 px patch of the bare table, 80 px clear of the part: where a sensor hole must not
/// draw the grasp.
fn bare_patch(mask: &[bool], width: usize, height: usize) -> [usize; 2] {
    let clear = |u0: usize, v0: usize| {
        (v0.saturating_sub(80)..(v0 + 90).min(height))
            .all(|v| (u0.saturating_sub(80)..(u0 + 100).min(width)).all(|u| !mask[v * width + u]))
    };
    (40..height - 50)
        .step_by(10)
        .flat_map(|v| (40..width - 60).step_by(10).map(move |u| [u, v]))
        .find(|&[u, v]| clear(u, v))
        .expect("a bare patch of table")
}

#[test]
fn on_a_structured_light_sensors_frames_the_franka_grasp_is_on_the_part_above_the_table() {
    let cache = common::scratch("service-sensor");
    let mut sets = common::TINY_EVALUATION.to_vec();
    sets.extend([
        "evaluate.sets=[{name: tiny, title: Sensor, camera: train, frames: 4, first_frame: 1000, \
         noise: {axial: {a: 0.0012, b: 0.0019, c: 0.4}, structured_light: {}}}]",
    ]);
    let (dag, outcomes) = common::run_file(Path::new("experiments/peg.yaml"), &sets, &cache);
    assert!(outcomes.ok(), "{:?}", outcomes.outcomes);
    let frames = RenderOutput::at(&common::out_dir(&cache, &dag, "peg/render.tiny"));
    let record = frames.record().unwrap();
    assert_eq!(record.frames.len(), 4);
    for f in &record.frames {
        let (mut depth, [height, width]) = frames.depth(f.index).unwrap();
        let part = frames.part_mask(f.index).unwrap();
        let sensor_holes = depth.iter().filter(|&&d| d == 0.0).count();
        assert!(
            sensor_holes > 500,
            "frame {}: {sensor_holes} holes",
            f.index
        );
        let [pu, pv] = bare_patch(&part, width, height);
        for v in pv..pv + 10 {
            depth[v * width + pu..v * width + pu + 20].fill(0.0);
        }
        let holed = cache.join(format!("holed_{}.npy", f.index));
        std::fs::write(&holed, npy(&depth, &[height, width]).unwrap()).unwrap();
        let (p, q) = (f.camera_pose.position, f.camera_pose.quaternion_xyzw);
        let pose = format!(
            "{},{},{},{},{},{},{}",
            p[0], p[1], p[2], q[0], q[1], q[2], q[3]
        );
        for masked in [true, false] {
            let mut command = server::orchestrate(&cache, &[]);
            command.args(["grasp", "--model", "models/gqcnn-2.0-base"]);
            command.args(["--intrinsics", "primesense", "--pose", &pose, "--depth"]);
            command.arg(&holed);
            if masked {
                command.arg("--mask").arg(frames.mask_path(f.index));
            }
            let answer = json_output(&mut command);
            let what = format!("frame {} (mask: {masked}): {answer}", f.index);
            assert!(
                answer["policy"]["holes_filled"].as_u64().unwrap() >= 200,
                "{what}"
            );
            let grasp = &answer["grasp"];
            let [u, v] = [0, 1].map(|i| grasp["center_px"][i].as_f64().unwrap());
            // On the part: within 3 px of one of its pixels, so not on the patch.
            let near_part = (-3i64..=3).any(|dv| {
                (-3i64..=3).any(|du| {
                    let (x, y) = (u.round() as i64 + du, v.round() as i64 + dv);
                    part[y as usize * width + x as usize]
                })
            });
            assert!(near_part, "{what}");
            // The fingertips, 8.8 mm past the TCP down the approach, above the table (z = 0).
            let world = &grasp["world"];
            let tcp_z = world["pose"]["position"]["z"].as_f64().unwrap();
            let down = world["approach_axis"][2].as_f64().unwrap();
            assert!(tcp_z + 0.0088 * down > 0.0, "{what}");
        }
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// The shell commands of a guide's `sh` blocks, one per line: continuations joined, comments
/// and blank lines dropped, split into words (the guide quotes nothing).
fn guide_commands(page: &str) -> Vec<Vec<String>> {
    let mut commands = Vec::new();
    let mut in_sh = false;
    let mut line = String::new();
    for raw in page.lines() {
        match raw.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            text if in_sh && !text.starts_with('#') && !text.is_empty() => {
                line.push_str(text.trim_end_matches('\\'));
                line.push(' ');
                if !text.ends_with('\\') {
                    assert!(!line.contains(['\'', '"']), "a quoted word: {line}");
                    commands.push(line.split_whitespace().map(String::from).collect());
                    line.clear();
                }
            }
            _ => {}
        }
    }
    commands
}

/// Every command of docs/service.md as written, in order, in a folder holding the files it
/// names (`frame.npy`, `mask.png`, `capture.npy`: a rendered peg frame), each `orchestrate`
/// with a cache and the tiny fine-tune's `--set`s, each `serve` on a free port that the Python
/// clients after it are pointed at.
#[test]
fn every_command_of_the_service_guide_runs_as_written() {
    const TINY_FINETUNE: [&str; 8] = [
        "render.frames=3",
        "finetune.train.epochs=1",
        "finetune.base_model=tests/fixtures/tiny-gqcnn",
        "evaluate.models=[{name: base, title: Shipped base, model: {folder: models/gqcnn-2.0-base}, crop_size: 96}, {name: finetuned, model: finetuned}]",
        "evaluate.sets=[{name: tiny, title: Two frames, camera: train, frames: 2, first_frame: 1000}]",
        "evaluate.policy.seed_samples=60",
        "evaluate.policy.samples_per_iteration=20",
        "evaluate.policy.iterations=2",
    ];
    let cache = common::scratch("service-guide-cache");
    let (depth, mask, _, _) = rendered_frame(&cache);
    let dir = common::scratch("service-guide");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for shared in ["experiments", "models", "examples", "tests"] {
        std::os::unix::fs::symlink(root.join(shared), dir.join(shared)).unwrap();
    }
    let (pixels, shape) = orchestrate::dataset::npz::read_npz::<f32>(&depth).unwrap();
    for name in ["frame.npy", "capture.npy"] {
        std::fs::write(dir.join(name), npy(&pixels, &shape).unwrap()).unwrap();
    }
    std::fs::copy(&mask, dir.join("mask.png")).unwrap();

    let python = concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/python");
    let page = std::fs::read_to_string("docs/service.md").unwrap();
    let commands = guide_commands(&page);
    assert!(commands.len() >= 6, "{commands:?}");
    let mut server: Option<Server> = None;
    for words in &commands {
        let words: Vec<&str> = words
            .iter()
            .map(String::as_str)
            .filter(|w| *w != "&")
            .collect();
        match words[0] {
            "orchestrate" => {
                let mut command = server::orchestrate(&cache, &TINY_FINETUNE);
                command.current_dir(&dir);
                let mut args = words[1..].iter();
                while let Some(&arg) = args.next() {
                    // Every `serve` gets a free port, not the guide's.
                    if arg == "--port" {
                        args.next();
                        continue;
                    }
                    command.arg(arg);
                }
                if words[1] == "serve" {
                    if let Some(old) = server.take() {
                        assert!(old.stop().success());
                    }
                    server = Some(Server::start(command));
                    continue;
                }
                let out = command.output().unwrap();
                assert!(
                    out.status.success(),
                    "{}: {}",
                    words.join(" "),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            "python3" => {
                let addr = &server.as_ref().expect("a server before its client").addr;
                let args = words[1..].iter().map(|w| w.replace("127.0.0.1:8000", addr));
                let out = Command::new(python)
                    .args(args)
                    .current_dir(&dir)
                    .output()
                    .unwrap();
                assert!(
                    out.status.success(),
                    "{}: {}",
                    words.join(" "),
                    String::from_utf8_lossy(&out.stderr)
                );
                assert!(!out.stdout.is_empty(), "{}: no answer", words.join(" "));
            }
            other => panic!("docs/service.md runs `{other}`, which this test does not know"),
        }
    }
    assert!(
        dir.join("grasp.png").is_file(),
        "`--draw grasp.png` drew it"
    );
    if let Some(s) = server {
        assert!(s.stop().success());
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&cache);
}
