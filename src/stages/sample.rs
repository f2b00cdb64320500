//! `sample`: antipodal grasps on the part in one scene (pick or place).

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

use super::{PartSpec, Sampling};
use crate::artifact::Record;
use crate::engine::{Context, Declared, Output, Produces, Stage};
use crate::grasp::gripper::Gripper;
use crate::grasp::record::SceneGrasps;
use crate::grasp::sampler::{Sampler, SamplerConfig, nothing_kept, sample_runs};
use crate::scene::SceneSpec;

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "sample";

/// The sample stage's output folder: `grasps.json`.
pub struct SampleOutput {
    dir: PathBuf,
}

impl Output for SampleOutput {
    fn at(dir: &Path) -> Self {
        SampleOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl SampleOutput {
    const GRASPS: Record<SceneGrasps> =
        Record::new("grasps.json", "a grasps file of the sample stage");

    /// The scene and its grasps, in the world frame.
    pub fn grasps(&self) -> Result<SceneGrasps> {
        Self::GRASPS.read(&self.dir)
    }
}

#[derive(Clone, Debug, Declared)]
pub struct SampleStage {
    pub seed: u64,
    #[key(input, with = PartSpec::key_form)]
    pub part: PartSpec,
    pub gripper: Gripper,
    pub sampler: SamplerConfig,
    pub sampling: Sampling,
    #[key(input, param)]
    pub scene: SceneSpec,
}

impl SampleStage {
    /// Each run's seed, from the experiment's seed, the scene and the run index.
    fn run_seeds(&self) -> Vec<u64> {
        (0..self.sampling.runs)
            .map(|run| {
                let h = blake3::hash(
                    format!("sample/{}/{run}/{}", self.scene.name(), self.seed).as_bytes(),
                );
                u64::from_le_bytes(h.as_bytes()[..8].try_into().expect("8 bytes"))
            })
            .collect()
    }
}

impl Produces for SampleStage {
    type Output = SampleOutput;
}

impl Stage for SampleStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn threads(&self) -> usize {
        // One sampling run per thread.
        self.sampling.runs
    }
    fn expected_seconds(&self) -> f64 {
        0.002 * (self.sampling.runs * self.sampling.grasps_per_run) as f64
    }
    fn version(&self) -> u32 {
        1
    }
    fn outputs(&self) -> Vec<String> {
        vec![SampleOutput::GRASPS.declared()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let record = self.sample(ctx)?.map_err(anyhow::Error::msg)?;
        SampleOutput::GRASPS.write(ctx.out_dir(), &record)
    }
}

impl SampleStage {
    /// The scene's grasps, or why sampling kept none: the label stage's `first_valid` tries
    /// another pose for that, where any other failure is the run's.
    pub fn sample(&self, ctx: &mut Context) -> Result<Result<SceneGrasps, String>> {
        self.gripper.validate()?;
        let solid = self.part.solid().context("part")?;
        let com = solid.mass_properties().com;
        let scene = self.scene.build(&solid)?;
        let config = SamplerConfig {
            max_approach_angle_deg: self.sampling.max_approach_angle_deg,
            ..self.sampler.clone()
        };
        let sampler = Sampler::new(&solid, com, &scene, &self.gripper, &config);
        ctx.log(format!(
            "{} scene: {} runs of {} grasps",
            scene.name, self.sampling.runs, self.sampling.grasps_per_run
        ));
        let (grasps, stats) =
            sample_runs(&sampler, &self.run_seeds(), self.sampling.grasps_per_run);
        for (run, s) in stats.iter().enumerate() {
            ctx.log(format!(
                "run {run}: {} candidates, {} antipodal, {} collision-free, {} kept",
                s.candidates, s.antipodal, s.collision_free, s.kept
            ));
        }
        if grasps.is_empty() {
            // An empty grasp set would be built and cached, and fail two stages later
            // without saying which scene came up empty or why.
            let key = format!("{}.sampling.max_approach_angle_deg", scene.name);
            return Ok(Err(nothing_kept(
                &scene.name,
                &stats,
                &config,
                self.gripper.opening,
                config.max_approach_angle_deg.map(|_| key.as_str()),
            )));
        }
        let record = SceneGrasps::new(&scene.name, &scene.t_world_object, &grasps, stats);
        Ok(Ok(record))
    }

    /// The grasps as the label stage reads them from this stage's file: serde_json parses a
    /// float to within its last bit, not always exactly, and labels sampled in the label stage
    /// (`first_valid`) must be those of the same pose sampled here.
    pub fn sample_as_read(&self, ctx: &mut Context) -> Result<Result<SceneGrasps, String>> {
        Ok(match self.sample(ctx)? {
            Ok(record) => Ok(serde_json::from_slice(&serde_json::to_vec(&record)?)?),
            Err(why) => Err(why),
        })
    }
}

/// What `show` says of a sample artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    Ok(sampled(&SampleOutput::at(out).grasps()?))
}

fn sampled(g: &SceneGrasps) -> Vec<String> {
    let sum =
        |f: fn(&crate::grasp::sampler::SampleStats) -> usize| g.runs.iter().map(f).sum::<usize>();
    vec![format!(
        "scene `{}`: {} grasps kept in {} runs; of {} candidates, {} antipodal, {} with a \
         collision-free approach",
        g.scene,
        g.grasps.len(),
        g.runs.len(),
        sum(|s| s.candidates),
        sum(|s| s.antipodal),
        sum(|s| s.collision_free),
    )]
}
