//! A grasp for a robot cell: a depth image from outside the tool in ([`request`]), the best
//! grasp out ([`answer`]), once (`orchestrate grasp`, the worker's `grasp` job) or as an HTTP
//! service ([`http`], `orchestrate serve`), as the paper queried gqcnn's grasp planning
//! service. The policy and the network are the policy stage's ([`crate::model::planner`]), so
//! a rendered frame gets the plan the stage made on it; this module owns decoding, the checks
//! and the answer's fields.
//!
//! Runs in the libtorch worker only: the orchestrator resolves the settings (from an
//! experiment's policy stage or a model folder) and hands them over as a job.

pub mod answer;
pub mod http;
pub mod request;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use crate::grasp::record::PoseRecord;
use crate::model::numerics::Numerics;
use crate::model::planner::{Frame, Planner};
use crate::policy::sampler::DepthView;
use crate::policy::spec::PolicySpec;
use crate::render::camera::Intrinsics;
use crate::render::frames::Jaw;
pub use answer::Answer;
pub use request::{Decoded, Problem, Request};

/// What the service plans with.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// The model folder (`model.json`, `weights.safetensors`).
    pub model: PathBuf,
    /// The square (image px) the model's training crops were cut at.
    pub crop_size: usize,
    /// The policy with its depth range resolved.
    pub policy: PolicySpec,
    pub seed: u64,
    /// For requests without intrinsics: the experiment camera's.
    pub intrinsics: Option<Intrinsics>,
    /// For requests without a pose: the experiment camera's T_world_camera.
    pub t_world_camera: Option<PoseRecord>,
    /// Said in every answer: `experiments/peg.yaml: peg/policy.finetuned.same-camera`.
    pub source: String,
    /// A grasp whose quality falls below this is answered with a `warning`.
    #[serde(default = "default_min_quality")]
    pub min_quality: f64,
}

/// Below this quality the network gives a grasp little chance: it is still the best the
/// search found, so it is answered, with a warning.
pub const DEFAULT_MIN_QUALITY: f64 = 0.05;

fn default_min_quality() -> f64 {
    DEFAULT_MIN_QUALITY
}

impl Settings {
    /// The request's frame, checked, with the server's camera where it sends none.
    pub fn decode(&self, request: &Request) -> Result<Decoded, Problem> {
        let default_pose = self.t_world_camera.as_ref().map(Pose3::from);
        let mut decoded = request::decode(request, self.intrinsics.as_ref())?;
        decoded.t_world_camera = decoded.t_world_camera.or(default_pose);
        Ok(decoded)
    }
}

/// A loaded model with its settings: answers one request at a time.
pub struct Service {
    planner: Planner,
    settings: Settings,
}

impl Service {
    pub fn load(settings: Settings, numerics: &Numerics) -> Result<Service> {
        let planner = Planner::load(
            &settings.model,
            numerics,
            settings.crop_size,
            settings.policy.clone(),
            settings.seed,
        )?;
        Ok(Service { planner, settings })
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    pub fn answer(&mut self, frame: &Decoded) -> Result<Answer> {
        let start = Instant::now();
        let planned = self.planner.plan(&Frame {
            index: frame.frame,
            intrinsics: &frame.intrinsics,
            width: frame.width,
            height: frame.height,
            depth: &frame.depth,
            mask: frame.mask.as_deref(),
            t_world_camera: frame.t_world_camera,
        })?;
        let view = DepthView {
            width: frame.width,
            height: frame.height,
            depth: &frame.depth,
            mask: frame.mask.as_deref(),
        };
        let width_px = self.planner.jaw_px(&view, &frame.intrinsics);
        Ok(Answer::new(
            planned,
            frame.t_world_camera.as_ref(),
            width_px,
            &self.settings,
            &answer::Framed {
                index: frame.frame,
                holes: crate::policy::holes::count(&frame.depth),
            },
            start.elapsed().as_secs_f64(),
        ))
    }
}

/// `orchestrate-torch grasp JOB.json`: one request, the answer to `out` (and the grasp drawn
/// on the image to `draw`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspJob {
    pub numerics: Numerics,
    pub settings: Settings,
    pub request: Request,
    pub out: PathBuf,
    #[serde(default)]
    pub draw: Option<PathBuf>,
}

impl GraspJob {
    pub fn run(self) -> Result<Answer> {
        let mut service = Service::load(self.settings, &self.numerics)?;
        let frame = service.settings().decode(&self.request)?;
        let answer = service.answer(&frame)?;
        if let Some(path) = &self.draw {
            let jaw = answer.grasp.as_ref().map(|g| Jaw {
                centre_px: g.center_px,
                angle: g.angle,
                width_px: g.width_px,
            });
            crate::render::frames::write_depth_with_grasp(
                path,
                frame.width,
                frame.height,
                &frame.depth,
                jaw.as_ref(),
            )?;
        }
        std::fs::write(&self.out, serde_json::to_vec_pretty(&answer)?)
            .with_context(|| format!("cannot write {}", self.out.display()))?;
        Ok(answer)
    }
}

/// `orchestrate-torch serve JOB.json`: the HTTP service until SIGTERM or Ctrl-C.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeJob {
    pub numerics: Numerics,
    pub settings: Settings,
    pub bind: SocketAddr,
    /// Requests larger than this get 413.
    pub max_body_bytes: usize,
    /// Requests waiting for the model beyond this get 503.
    pub queue: usize,
}
