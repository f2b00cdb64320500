//! `label`: pick grasps labelled by whether a place grasp corresponds to them.

use anyhow::{Context as _, Result};
use parry3d_f64::math::Pose3;
use serde_json::{Value as Json, json};

use super::sample::SAMPLE_OUTPUT;
use crate::engine::{Context, Input, Stage};
use crate::grasp::correspond::{Tolerance, dedupe, label};
use crate::grasp::record::{GraspRecord, LabelCounts, Labels, SceneGrasps};

pub const LABEL_OUTPUT: &str = "labels.json";

pub struct LabelStage {
    pub tolerance: Tolerance,
}

fn read_grasps(ctx: &Context, role: &str) -> Result<SceneGrasps> {
    let path = ctx.input(role)?.join(SAMPLE_OUTPUT);
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| {
        format!(
            "{} is not a grasps file of the sample stage",
            path.display()
        )
    })
}

impl Stage for LabelStage {
    fn kind(&self) -> &'static str {
        "label"
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        json!({ "tolerance": self.tolerance })
    }
    fn inputs(&self) -> Vec<Input> {
        vec![
            Input::task("pick", "sample.pick"),
            Input::task("place", "sample.place"),
        ]
    }
    fn outputs(&self) -> Vec<String> {
        vec![LABEL_OUTPUT.to_string()]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let picks = read_grasps(ctx, "pick")?.in_object_frame();
        let places = read_grasps(ctx, "place")?.in_object_frame();
        let pose = |g: &GraspRecord| Pose3::from(&g.pose);
        let pick_poses: Vec<Pose3> = picks.iter().map(pose).collect();
        let place_poses: Vec<Pose3> = places.iter().map(pose).collect();
        let kept = dedupe(&pick_poses, &self.tolerance);
        let kept_poses: Vec<Pose3> = kept.iter().map(|&i| pick_poses[i]).collect();
        let valid = label(&kept_poses, &place_poses, &self.tolerance);
        let (mut yes, mut no) = (Vec::new(), Vec::new());
        for (&i, ok) in kept.iter().zip(valid) {
            if ok {
                yes.push(picks[i].clone())
            } else {
                no.push(picks[i].clone())
            }
        }
        let counts = LabelCounts {
            pick_sampled: picks.len(),
            pick_duplicates_dropped: picks.len() - kept.len(),
            place_sampled: places.len(),
            valid: yes.len(),
            invalid: no.len(),
        };
        ctx.log(format!("{counts:?}"));
        let labels = Labels {
            valid: yes,
            invalid: no,
            counts,
        };
        std::fs::write(
            ctx.out_dir().join(LABEL_OUTPUT),
            serde_json::to_vec_pretty(&labels)?,
        )?;
        Ok(())
    }
}
