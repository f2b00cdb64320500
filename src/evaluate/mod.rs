//! Whether a planned grasp does the task: carried from the camera to the part, closed on it
//! (both pads touch it, force closure, nothing hit), then the robot's pick-and-place check.
//! And the rates over an evaluation set, with Wilson intervals.

use std::collections::BTreeMap;

use anyhow::Result;
use parry3d_f64::math::{Pose3, Vector};
use serde::{Deserialize, Serialize};

use crate::grasp::gripper::Gripper;
use crate::grasp::record::PoseRecord;
use crate::grasp::sampler::{Sampler, SamplerConfig};
use crate::policy::ImageGrasp;
use crate::policy::cem::Plan;
use crate::robot::pick_place::{PickPlaceCheck, PickPlaceStep, RobotSpec};
use crate::scene::{Scene, Solid};

/// Where a trial failed: before the robot (planning, closing the hand), or at a step of the
/// pick and place. Written as the step's name ("plan", "close", "grasp", ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Step {
    Trial(TrialStep),
    Robot(PickPlaceStep),
}

/// The steps of a trial before the robot moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStep {
    /// The policy found no grasp in the image.
    Plan,
    /// The hand, closed at the grasp, does not hold the part.
    Close,
}

impl Step {
    pub const PLAN: Step = Step::Trial(TrialStep::Plan);
    pub const CLOSE: Step = Step::Trial(TrialStep::Close);

    /// Steps up to the lift pick the part; the rest place it.
    pub fn is_pick(self) -> bool {
        match self {
            Step::Trial(_) => true,
            Step::Robot(s) => s.is_pick(),
        }
    }
}

/// One frame's trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub frame: u64,
    pub grasp: Option<ImageGrasp>,
    pub quality: Option<f32>,
    pub t_world_tcp: Option<PoseRecord>,
    /// The closed hand's width on the part (m).
    pub width: Option<f64>,
    pub pick: bool,
    pub place: bool,
    pub failed: Option<Step>,
    pub reason: Option<String>,
}

/// The part, the hand and the robot, and the place scene; the pick scene is each frame's.
pub struct Evaluator<'a> {
    pub solid: &'a Solid,
    pub gripper: &'a Gripper,
    pub sampler: &'a SamplerConfig,
    pub robot: &'a RobotSpec,
    pub place: &'a Scene,
}

/// Where the frame's camera and part were, and what the policy planned there (with its
/// T_camera_grasp).
pub struct Frame<'a> {
    pub index: u64,
    pub t_world_camera: Pose3,
    pub t_world_object: Pose3,
    pub plan: Option<(&'a Plan, Pose3)>,
}

impl Evaluator<'_> {
    pub fn trial(&self, frame: &Frame) -> Result<Trial> {
        let mut trial = Trial {
            frame: frame.index,
            grasp: None,
            quality: None,
            t_world_tcp: None,
            width: None,
            pick: false,
            place: false,
            failed: Some(Step::PLAN),
            reason: Some("no antipodal grasp in the image".to_string()),
        };
        let Some((plan, t_camera_grasp)) = frame.plan else {
            return Ok(trial);
        };
        let t_world_tcp = frame.t_world_camera * t_camera_grasp;
        trial.grasp = Some(plan.grasp);
        trial.quality = Some(plan.quality);
        trial.t_world_tcp = Some((&t_world_tcp).into());
        let t_object_tcp = frame.t_world_object.inverse() * t_world_tcp;
        let pick = Scene::new("pick", frame.t_world_object, &[])?;
        let com: Vector = self.solid.mass_properties().com;
        let closure = match Sampler::new(self.solid, com, &pick, self.gripper, self.sampler)
            .close(&t_object_tcp)
        {
            Ok(c) => c,
            Err(failure) => {
                trial.failed = Some(Step::CLOSE);
                trial.reason = Some(failure.to_string());
                return Ok(trial);
            }
        };
        trial.width = Some(closure.width);
        let check = PickPlaceCheck::new(self.robot, self.gripper, self.solid, &pick, self.place)?;
        let outcome = check.check(&t_object_tcp, closure.width);
        trial.pick = outcome.is_picked();
        trial.place = outcome.is_placed();
        trial.failed = outcome.failure().map(|f| Step::Robot(f.step));
        trial.reason = outcome.failure().map(ToString::to_string);
        Ok(trial)
    }
}

/// A success rate with its 95% Wilson score interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    pub successes: usize,
    pub trials: usize,
    pub rate: f64,
    pub ci95: [f64; 2],
}

impl Rate {
    pub fn new(successes: usize, trials: usize) -> Rate {
        Rate {
            successes,
            trials,
            rate: if trials == 0 {
                0.0
            } else {
                successes as f64 / trials as f64
            },
            ci95: wilson(successes, trials, 1.959_963_984_540_054),
        }
    }
}

/// Wilson's score interval for `k` successes in `n` trials at `z` standard deviations; no
/// trials say nothing: [0, 1].
pub fn wilson(k: usize, n: usize, z: f64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// An evaluation set's rates: the task (pick and place), the pick, and the place among the
/// frames whose pick succeeded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub frames: usize,
    pub task: Rate,
    pub pick: Rate,
    pub place: Rate,
    /// Failed trials by the step that failed.
    pub failures: BTreeMap<Step, usize>,
    pub mean_quality: Option<f64>,
}

pub fn summarise(trials: &[Trial]) -> Summary {
    let count = |f: fn(&Trial) -> bool| trials.iter().filter(|t| f(t)).count();
    let picked = count(|t| t.pick);
    let mut failures = BTreeMap::new();
    for step in trials.iter().filter_map(|t| t.failed) {
        *failures.entry(step).or_insert(0) += 1;
    }
    let qualities: Vec<f64> = trials
        .iter()
        .filter_map(|t| t.quality.map(f64::from))
        .collect();
    Summary {
        frames: trials.len(),
        task: Rate::new(count(|t| t.place), trials.len()),
        pick: Rate::new(picked, trials.len()),
        place: Rate::new(count(|t| t.place), picked),
        failures,
        mean_quality: (!qualities.is_empty())
            .then(|| qualities.iter().sum::<f64>() / qualities.len() as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_the_closed_form() {
        // 18 of 20: the textbook interval [0.699, 0.972].
        let [lo, hi] = wilson(18, 20, 1.959_963_984_540_054);
        assert!(
            (lo - 0.6990).abs() < 5e-4 && (hi - 0.9721).abs() < 5e-4,
            "{lo} {hi}"
        );
        // All or nothing stays inside [0, 1] and leaves room on the open side.
        let [lo, hi] = wilson(20, 20, 1.96);
        assert!(
            lo > 0.8 && lo < 0.85 && (hi - 1.0).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, 1.96), [0.0, 1.0]);
    }

    fn trial(pick: bool, place: bool, failed: Option<Step>) -> Trial {
        Trial {
            frame: 0,
            grasp: None,
            quality: Some(0.5),
            t_world_tcp: None,
            width: None,
            pick,
            place,
            failed,
            reason: None,
        }
    }

    #[test]
    fn place_counts_among_the_picked_frames() {
        let trials = [
            trial(true, true, None),
            trial(true, false, Some(Step::Robot(PickPlaceStep::Place))),
            trial(false, false, Some(Step::CLOSE)),
            trial(true, true, None),
        ];
        let s = summarise(&trials);
        assert_eq!((s.task.successes, s.task.trials), (2, 4));
        assert_eq!((s.pick.successes, s.pick.trials), (3, 4));
        assert_eq!((s.place.successes, s.place.trials), (2, 3));
        assert_eq!(s.failures[&Step::Robot(PickPlaceStep::Place)], 1);
        assert_eq!(s.failures[&Step::CLOSE], 1);
        assert!(Step::Robot(PickPlaceStep::Lift).is_pick());
        assert!(!Step::Robot(PickPlaceStep::Place).is_pick());
    }
}
