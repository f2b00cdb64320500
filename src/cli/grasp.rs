//! `grasp` and `serve`: a model planning on depth images a user brings, once or as an HTTP
//! service (`crate::service`). Both resolve what to plan with here (an experiment's policy
//! stage, or a model folder or cache key with Dex-Net 2.0's policy) and hand it to the libtorch
//! worker, which this process never loads.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context as _, Result, bail};
use clap::Args;

use super::Global;
use crate::engine::Store;
use crate::grasp::record::PoseRecord;
use crate::model::job::TrainedOutput;
use crate::model::numerics::Numerics;
use crate::policy::spec::PolicySpec;
use crate::render::camera::{Intrinsics, IntrinsicsSpec};
use crate::service::request::Image;
use crate::service::{GraspJob, Request, ServeJob, Settings};
use crate::stages::{AssemblyPipeline, service_settings, worker_path};

/// Which model plans, and with what settings.
#[derive(Args, Debug)]
pub(super) struct ModelArgs {
    /// An experiment whose policy stage to plan as: its policy, crop size, seed and camera, and
    /// (for a model name) its model from the cache
    #[arg(long, value_name = "FILE")]
    experiment: Option<PathBuf>,
    /// With `--experiment`, a model of its `evaluate.models` (`base`, `finetuned`); without,
    /// a model folder, the key (or a 4-digit prefix) of a fine-tune or pretraining in the
    /// cache, or its label (`peg/finetune`)
    #[arg(long)]
    model: String,
    /// With `--experiment`, the set of `evaluate.sets` whose camera and policy stage to use
    /// [default: the first]
    #[arg(long, value_name = "SET")]
    camera: Option<String>,
    /// The camera's intrinsics: `primesense` or `fx,fy,cx,cy,width,height` (pixels); a request
    /// may send its own
    #[arg(long, value_name = "K")]
    intrinsics: Option<String>,
    /// Without `--experiment`: the square (image px) the model's training crops were cut at
    #[arg(long, default_value_t = 96)]
    crop_size: usize,
    /// A grasp of lower quality is answered with a `warning`
    #[arg(long, default_value_t = crate::service::DEFAULT_MIN_QUALITY)]
    min_quality: f64,
}

/// `orchestrate grasp`'s own arguments.
#[derive(Args, Debug)]
pub(super) struct GraspArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The depth image: `.npy` or `.npz` (float32 metres) or a 16-bit PNG (millimetres)
    #[arg(long, value_name = "FILE")]
    depth: PathBuf,
    /// The part's pixels (non-zero): `.npy`, `.npz` or an 8-bit PNG
    #[arg(long, value_name = "FILE")]
    mask: Option<PathBuf>,
    /// T_world_camera as `x,y,z,qx,qy,qz,qw` (metres, unit quaternion): the answer then gives
    /// the grasp in the world too
    #[arg(long, value_name = "POSE")]
    pose: Option<String>,
    /// Seeds the search (a rendered frame's index gives its policy stage's plan)
    #[arg(long, default_value_t = 0)]
    frame: u64,
    /// Also write the grasp drawn on the depth image to this PNG
    #[arg(long, value_name = "PNG")]
    draw: Option<PathBuf>,
}

/// `orchestrate serve`'s own arguments.
#[derive(Args, Debug)]
pub(super) struct ServeArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The port to listen on (0: any free one, printed)
    #[arg(long, default_value_t = 8000)]
    port: u16,
    /// The address to listen on; loopback unless a cell's network needs another
    #[arg(long, default_value = "127.0.0.1")]
    bind: std::net::IpAddr,
    /// Requests larger than this many MiB are refused (413)
    #[arg(long, default_value_t = 16)]
    max_body_mb: usize,
    /// Requests that may wait for the model; beyond, 503
    #[arg(long, default_value_t = 64)]
    queue: usize,
}

/// The settings and numerics class `args` name.
fn resolve(global: &Global, args: &ModelArgs) -> Result<(Settings, Numerics)> {
    let (mut settings, numerics) = match &args.experiment {
        Some(file) => {
            let (store, loaded) = global.open(&AssemblyPipeline, file, &[])?;
            let label = policy_label(global, file, &args.model, args.camera.as_deref())?;
            service_settings(file, &loaded.dag, &store, &label)?
        }
        None => {
            if args.camera.is_some() {
                bail!("--camera names a set of an experiment: give --experiment too");
            }
            let model = model_folder(&global.cache, &args.model)?;
            let settings = Settings {
                source: format!(
                    "{} with Dex-Net 2.0's search for the Franka hand (its reach, the open \
                     fingers checked against the image)",
                    model.display()
                ),
                model,
                crop_size: args.crop_size,
                policy: PolicySpec::franka(),
                seed: 0,
                intrinsics: None,
                t_world_camera: None,
                min_quality: crate::service::DEFAULT_MIN_QUALITY,
            };
            (settings, Numerics::EXACT)
        }
    };
    if let Some(text) = &args.intrinsics {
        settings.intrinsics = Some(parse_intrinsics(text)?);
    }
    if !(0.0..=1.0).contains(&args.min_quality) {
        bail!(
            "--min-quality {}: expected a quality between 0 and 1",
            args.min_quality
        );
    }
    settings.min_quality = args.min_quality;
    Ok((settings, numerics))
}

/// The policy stage instance of the experiment's first variant that plans with `model` on `set`
/// (without one, the first of `evaluate.sets`).
fn policy_label(global: &Global, file: &Path, model: &str, set: Option<&str>) -> Result<String> {
    let variants = crate::spec::load::<crate::stages::Experiment>(file, &global.sets)?;
    let first = variants.first().context("an experiment without variants")?;
    let evaluate = first
        .experiment
        .evaluate
        .as_ref()
        .filter(|e| !e.sets.is_empty())
        .with_context(|| format!("{}: no `evaluate.sets` to plan as", file.display()))?;
    let set = match set {
        None => evaluate.sets[0].name.clone(),
        Some(set) if evaluate.sets.iter().any(|s| s.name == set) => set.to_string(),
        Some(set) => {
            let sets: Vec<String> = evaluate
                .sets
                .iter()
                .map(|s| format!("`{}` (camera `{}`)", s.name, s.camera))
                .collect();
            let hint = match evaluate.sets.iter().find(|s| s.camera == set) {
                Some(s) => format!("; `{set}` is the camera of set `{}`", s.name),
                None => String::new(),
            };
            bail!(
                "--camera {set}: expected a set of {}'s `evaluate.sets`: {}{hint}",
                file.display(),
                sets.join(", ")
            );
        }
    };
    if !evaluate.models.iter().any(|m| m.name == model) {
        let models: Vec<&str> = evaluate.models.iter().map(|m| m.name.as_str()).collect();
        bail!(
            "--model {model}: expected a model of {}'s `evaluate.models`: {}",
            file.display(),
            models.join(", ")
        );
    }
    let variant = crate::load::file_label(file, global.variation.as_deref()).in_sweep(&first.name);
    let policy = crate::stages::names::policy(model, &set);
    Ok(crate::engine::Label::new(&variant.to_string(), &policy).to_string())
}

/// A model folder, or the model of a training stage in the cache by key or label.
fn model_folder(cache: &Path, model: &str) -> Result<PathBuf> {
    let dir = Path::new(model);
    if dir.is_dir() {
        return Ok(dir.to_path_buf());
    }
    let store = Store::open(cache)?;
    let key = match store.last_key(model) {
        Some(key) => key,
        None => store.resolve_prefix(model).with_context(|| {
            format!(
                "--model {model}: not a folder, a label built in {} or a key",
                cache.display()
            )
        })?,
    };
    let manifest = store.manifest(&key)?;
    if !matches!(manifest.stage.as_str(), "finetune" | "train") {
        bail!(
            "--model {model}: {} is a `{}` artifact; expected a fine-tune or a pretraining",
            key.hex(),
            manifest.stage
        );
    }
    Ok(TrainedOutput::at(&store.out_dir(&key)).model())
}

fn parse_intrinsics(text: &str) -> Result<Intrinsics> {
    if text == "primesense" {
        return IntrinsicsSpec::Primesense.resolve();
    }
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 6 && v[4].fract() == 0.0 && v[5].fract() == 0.0)
        .with_context(|| {
            format!("--intrinsics {text}: expected `primesense` or fx,fy,cx,cy,width,height")
        })?;
    Ok(Intrinsics {
        fx: values[0],
        fy: values[1],
        cx: values[2],
        cy: values[3],
        width: values[4] as u32,
        height: values[5] as u32,
    })
}

fn parse_pose(text: &str) -> Result<PoseRecord> {
    let v: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 7)
        .with_context(|| format!("--pose {text}: expected x,y,z,qx,qy,qz,qw"))?;
    Ok(PoseRecord {
        position: [v[0], v[1], v[2]],
        quaternion_xyzw: [v[3], v[4], v[5], v[6]],
    })
}

pub(super) fn grasp(global: &Global, args: &GraspArgs) -> Result<ExitCode> {
    let (settings, numerics) = resolve(global, &args.model)?;
    let request = Request {
        depth: Image::of_file(&args.depth).context("--depth")?,
        mask: args
            .mask
            .as_deref()
            .map(Image::of_file)
            .transpose()
            .context("--mask")?,
        intrinsics: None,
        t_world_camera: args.pose.as_deref().map(parse_pose).transpose()?,
        frame: args.frame,
    };
    // Checked here first, so that what is wrong is said in this command's flags.
    crate::service::request::decode_for(
        &request,
        settings.intrinsics.as_ref(),
        crate::service::request::Audience::CommandLine,
    )
    .map_err(|p| anyhow::anyhow!("{p}"))?;
    let scratch = tempfile_dir()?;
    let out = scratch.join("answer.json");
    let job = GraspJob {
        numerics,
        settings,
        request,
        out: out.clone(),
        draw: args.draw.clone(),
    };
    let job_path = scratch.join("grasp-job.json");
    std::fs::write(&job_path, serde_json::to_vec(&job)?)?;
    let worker = worker_path()?;
    let run = Command::new(&worker)
        .arg("grasp")
        .arg(&job_path)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot start {}", worker.display()))?;
    let answer = std::fs::read(&out);
    let _ = std::fs::remove_dir_all(&scratch);
    if !run.status.success() {
        let stderr = String::from_utf8_lossy(&run.stderr);
        let error = stderr
            .lines()
            .filter_map(|l| l.strip_prefix("error: "))
            .next_back()
            .unwrap_or(stderr.trim());
        bail!("{error}");
    }
    let answer = answer.context("the worker wrote no answer")?;
    println!("{}", String::from_utf8_lossy(&answer));
    Ok(ExitCode::SUCCESS)
}

pub(super) fn serve(global: &Global, args: &ServeArgs) -> Result<ExitCode> {
    let (settings, numerics) = resolve(global, &args.model)?;
    let job = ServeJob {
        numerics,
        settings,
        bind: std::net::SocketAddr::new(args.bind, args.port),
        max_body_bytes: args.max_body_mb << 20,
        queue: args.queue,
    };
    let scratch = tempfile_dir()?;
    let job_path = scratch.join("serve-job.json");
    std::fs::write(&job_path, serde_json::to_vec(&job)?)?;
    let worker = worker_path()?;
    // The worker becomes this process, so that SIGTERM from a supervisor reaches the server.
    use std::os::unix::process::CommandExt as _;
    let error = Command::new(&worker).arg("serve").arg(&job_path).exec();
    Err(error).with_context(|| format!("cannot start {}", worker.display()))
}

/// A fresh folder of this process's own under the system's temporary folder.
fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "orchestrate-grasp-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    ));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_and_poses_parse_or_say_what_was_expected() {
        let k = parse_intrinsics("500, 501, 320, 240, 640, 480").unwrap();
        assert_eq!((k.fx, k.fy, k.width, k.height), (500.0, 501.0, 640, 480));
        assert_eq!(parse_intrinsics("primesense").unwrap().fx, 525.0);
        let err = parse_intrinsics("500,320,240").unwrap_err().to_string();
        assert!(err.contains("fx,fy,cx,cy,width,height"), "{err}");
        assert!(parse_intrinsics("1,1,1,1,640.5,480").is_err());
        let pose = parse_pose("0.5,0,0.7,1,0,0,0").unwrap();
        assert_eq!(pose.quaternion_xyzw, [1.0, 0.0, 0.0, 0.0]);
        assert!(parse_pose("1,2,3").is_err());
    }
}
