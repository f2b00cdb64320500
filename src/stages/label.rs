//! `label`: pick grasps labelled valid by proximity (a place grasp corresponds to them) or by
//! feasibility (the robot can pick the part with them and place it).

use anyhow::{Result, bail};
use parry3d_f64::math::Pose3;
use serde::Serialize;
use serde_json::{Value as Json, json};

use super::artifact::read_json;
use super::sample::SAMPLE_OUTPUT;
use super::{PartSpec, params_of};
use crate::engine::{Context, Input, Stage};
use crate::grasp::correspond::{Tolerance, dedupe, label, nearest_pairs};
use crate::grasp::gripper::Gripper;
use crate::grasp::record::{GraspRecord, LabelCounts, Labels, SceneGrasps};
use crate::robot::task::{RobotSpec, TaskCheck, TaskOutcome};
use crate::scene::SceneSpec;

pub const LABEL_OUTPUT: &str = "labels.json";
/// With `method: feasibility`: each kept pick grasp with the task check's outcome.
pub const FEASIBILITY_OUTPUT: &str = "feasibility.json";

pub struct LabelStage {
    pub tolerance: Tolerance,
    /// The robot task, when labelling by feasibility.
    pub feasibility: Option<Feasibility>,
    /// The sample stage instances of the pick scene and (for proximity) the place scene.
    pub pick_task: String,
    pub place_task: String,
}

/// What the robot check needs: the part, the hand, both scenes and the robot.
#[derive(Clone, Debug, Serialize)]
pub struct Feasibility {
    pub part: PartSpec,
    pub gripper: Gripper,
    pub pick: SceneSpec,
    pub place: SceneSpec,
    pub robot: RobotSpec,
}

impl Feasibility {
    pub fn task_check(&self) -> Result<TaskCheck> {
        let solid = self.part.solid()?;
        TaskCheck::new(
            &self.robot,
            &self.gripper,
            &solid,
            &self.pick.build(&solid)?,
            &self.place.build(&solid)?,
        )
    }
}

const WHAT_TO_CHANGE: &str = "change the part's resting pose (`pick.resting`), its place \
pose (`place.part_pose`) or the fixtures (`place.obstacles`), or sample more grasps \
(`pick.sampling`, `place.sampling`)";

/// Why proximity labelled no pick grasp valid: the counts and the nearest pairs.
fn no_corresponding_grasp(picks: &[Pose3], places: &[Pose3], tol: &Tolerance) -> String {
    let pairs = nearest_pairs(picks, places, tol);
    let nearest: Vec<String> = pairs
        .iter()
        .take(3)
        .map(|n| {
            format!(
                "pick grasp {} and place grasp {}: {:.1} mm, {:.1} deg",
                n.pick,
                n.place,
                n.distance_m * 1e3,
                n.angle_deg
            )
        })
        .collect();
    format!(
        "no pick grasp is valid: none of the {} pick grasps (after dropping near-duplicates) has \
         a place grasp among {} within {} mm and {} deg{}. A fine-tune on a dataset without a \
         positive would learn nothing; {WHAT_TO_CHANGE}, or set `label.method: feasibility` to \
         see which step of the robot task fails",
        picks.len(),
        places.len(),
        tol.position_m * 1e3,
        tol.angle_deg,
        if nearest.is_empty() {
            String::new()
        } else {
            format!("; the nearest pairs: {}", nearest.join("; "))
        }
    )
}

/// Why feasibility labelled no pick grasp valid: the failing steps, counted.
fn no_feasible_grasp(outcomes: &[TaskOutcome]) -> String {
    let mut by_step = std::collections::BTreeMap::<String, usize>::new();
    for o in outcomes {
        let step = o.failed_stage.map_or_else(
            || "unknown".to_string(),
            |s| format!("{s:?}").to_lowercase(),
        );
        *by_step.entry(step).or_default() += 1;
    }
    let steps: Vec<String> = by_step.iter().map(|(s, n)| format!("{s}: {n}")).collect();
    let example = outcomes
        .iter()
        .find_map(|o| o.reason.as_deref())
        .unwrap_or("no reason given");
    format!(
        "no pick grasp is valid: the robot task failed for all {} pick grasps (after dropping \
         near-duplicates), by step: {} (for example: {example}; the stage's log has every \
         outcome). A fine-tune on a dataset without a positive would learn nothing; \
         {WHAT_TO_CHANGE}",
        outcomes.len(),
        steps.join(", "),
    )
}

#[derive(Serialize)]
struct Checked<'a> {
    grasp: &'a GraspRecord,
    outcome: &'a TaskOutcome,
}

fn read_grasps(ctx: &Context, role: &str) -> Result<SceneGrasps> {
    read_json(
        &ctx.input(role)?.join(SAMPLE_OUTPUT),
        "a grasps file of the sample stage",
    )
}

impl Stage for LabelStage {
    fn kind(&self) -> &'static str {
        "label"
    }
    fn version(&self) -> u32 {
        1
    }
    fn params(&self) -> Json {
        match &self.feasibility {
            None => json!({ "tolerance": self.tolerance }),
            Some(f) => json!({ "tolerance": self.tolerance, "feasibility": params_of(f) }),
        }
    }
    fn inputs(&self) -> Vec<Input> {
        match &self.feasibility {
            None => vec![
                Input::task("pick", &self.pick_task),
                Input::task("place", &self.place_task),
            ],
            Some(f) => std::iter::once(Input::task("pick", &self.pick_task))
                .chain(f.part.mesh_input())
                .collect(),
        }
    }
    fn outputs(&self) -> Vec<String> {
        let mut out = vec![LABEL_OUTPUT.to_string()];
        if self.feasibility.is_some() {
            out.push(FEASIBILITY_OUTPUT.to_string());
        }
        out
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let picks = read_grasps(ctx, "pick")?.in_object_frame();
        let pose = |g: &GraspRecord| Pose3::from(&g.pose);
        let pick_poses: Vec<Pose3> = picks.iter().map(pose).collect();
        let kept = dedupe(&pick_poses, &self.tolerance);
        let kept_poses: Vec<Pose3> = kept.iter().map(|&i| pick_poses[i]).collect();
        let (valid, places) = match &self.feasibility {
            None => {
                let places = read_grasps(ctx, "place")?.in_object_frame();
                let place_poses: Vec<Pose3> = places.iter().map(pose).collect();
                let valid = label(&kept_poses, &place_poses, &self.tolerance);
                if !valid.contains(&true) {
                    bail!(no_corresponding_grasp(
                        &kept_poses,
                        &place_poses,
                        &self.tolerance
                    ));
                }
                (valid, places.len())
            }
            Some(f) => {
                let check = f.task_check()?;
                let outcomes: Vec<TaskOutcome> = kept
                    .iter()
                    .zip(&kept_poses)
                    .map(|(&i, t_object_tcp)| check.check(t_object_tcp, picks[i].width))
                    .collect();
                let checked: Vec<Checked> = kept
                    .iter()
                    .zip(&outcomes)
                    .map(|(&i, outcome)| Checked {
                        grasp: &picks[i],
                        outcome,
                    })
                    .collect();
                std::fs::write(
                    ctx.out_dir().join(FEASIBILITY_OUTPUT),
                    serde_json::to_vec_pretty(&checked)?,
                )?;
                if !outcomes.iter().any(|o| o.success) {
                    for (i, o) in outcomes.iter().enumerate() {
                        ctx.log(format!(
                            "pick grasp {i}: {:?}: {}",
                            o.failed_stage,
                            o.reason.as_deref().unwrap_or("")
                        ));
                    }
                    bail!(no_feasible_grasp(&outcomes));
                }
                (outcomes.iter().map(|o| o.success).collect(), 0)
            }
        };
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
            place_sampled: places,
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
