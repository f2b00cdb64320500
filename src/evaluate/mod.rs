//! Whether a planned grasp does the assembly step, judged twice:
//!
//! - **geometric**, the paper's criterion (MoveIt Task Constructor on geometry alone): the
//!   pick-and-place check with the part attached where the pads stop, the hand allowed to
//!   touch the part at the grasp; no holding test;
//! - **physical**: the same, after the hand, closed at the grasp, holds the part (its approach
//!   clear of the part and the table, both pads on the part, force closure at the friction).
//!
//! And the rates over an evaluation set, with Wilson intervals, per criterion.

pub mod episode;

use std::collections::BTreeMap;

use anyhow::Result;
use parry3d_f64::math::{Pose3, Vector};
use serde::{Deserialize, Serialize};

use crate::grasp::gripper::Gripper;
use crate::grasp::record::PoseRecord;
use crate::grasp::sampler::{Sampler, SamplerConfig};
use crate::policy::ImageGrasp;
use crate::policy::cem::Plan;
use crate::robot::pick_place::{
    Motion, PickPlaceCheck, PickPlaceOutcome, PickPlaceStep, RobotSpec,
};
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

    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .expect("steps serialize as their names")
    }
}

/// The two criteria a trial is judged by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// The paper's: collisions and reachability only.
    Geometric,
    /// The geometric criterion after the closed hand holds the part.
    Physical,
}

impl Criterion {
    pub const ALL: [Criterion; 2] = [Criterion::Geometric, Criterion::Physical];

    pub fn name(self) -> &'static str {
        match self {
            Criterion::Geometric => "geometric",
            Criterion::Physical => "physical",
        }
    }
}

/// A trial under one criterion: whether the part was picked and placed, and where and why
/// not.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub pick: bool,
    pub place: bool,
    pub failed: Option<Step>,
    /// The failure without its numbers, for counting alike ones ("left finger - block").
    pub cause: Option<String>,
    pub reason: Option<String>,
}

impl Verdict {
    fn failed(step: Step, cause: String, reason: String) -> Verdict {
        Verdict {
            pick: false,
            place: false,
            failed: Some(step),
            cause: Some(cause),
            reason: Some(reason),
        }
    }

    fn of(outcome: &PickPlaceOutcome) -> Verdict {
        let failure = outcome.failure();
        Verdict {
            pick: outcome.is_picked(),
            place: outcome.is_placed(),
            failed: failure.map(|f| Step::Robot(f.step)),
            cause: failure.map(|f| f.cause()),
            reason: failure.map(ToString::to_string),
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
    /// Where the pads stop on the part (m): the width the part is attached at.
    pub width: Option<f64>,
    pub geometric: Verdict,
    pub physical: Verdict,
}

/// How a trial stands under the two criteria (the physical one implies the geometric).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standing {
    Both,
    GeometricOnly,
    Neither,
}

impl Trial {
    pub fn verdict(&self, criterion: Criterion) -> &Verdict {
        match criterion {
            Criterion::Geometric => &self.geometric,
            Criterion::Physical => &self.physical,
        }
    }

    /// A frame on which the policy found no grasp: both criteria fail at `plan`.
    pub fn unplanned(frame: u64) -> Trial {
        let none = Verdict::failed(
            Step::PLAN,
            "no grasp planned".to_string(),
            "no antipodal grasp in the image".to_string(),
        );
        Trial {
            frame,
            grasp: None,
            quality: None,
            t_world_tcp: None,
            width: None,
            geometric: none.clone(),
            physical: none,
        }
    }

    pub fn standing(&self) -> Standing {
        match (self.physical.place, self.geometric.place) {
            (true, _) => Standing::Both,
            (false, true) => Standing::GeometricOnly,
            (false, false) => Standing::Neither,
        }
    }

    /// Both verdicts in a line: "geometric placed; physical failed at close: ...".
    pub fn describe(&self) -> String {
        let verdict = |c: Criterion| {
            let v = self.verdict(c);
            match (&v.failed, &v.reason) {
                (Some(step), Some(reason)) => {
                    format!("{} failed at {}: {reason}", c.name(), step.name())
                }
                _ => format!("{} placed", c.name()),
            }
        };
        format!(
            "{}; {}",
            verdict(Criterion::Geometric),
            verdict(Criterion::Physical)
        )
    }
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

/// A grasp judged by both criteria, the width the part is attached at, and the robot's
/// motion the geometric check visited.
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    pub width: f64,
    pub geometric: Verdict,
    pub physical: Verdict,
    pub motion: Motion,
}

/// The checks of one pick scene, built once for every grasp judged on it (a frame's trial,
/// or the many datapoints a dataset labels on one frame).
pub struct OnFrame<'a> {
    sampler: Sampler<'a>,
    check: PickPlaceCheck,
}

impl OnFrame<'_> {
    /// The grasp T_object_tcp under both criteria.
    pub fn judge(&self, t_object_tcp: &Pose3) -> Judged {
        let width = self.sampler.jaw_width(t_object_tcp);
        let (outcome, motion) = self.check.check_with_motion(t_object_tcp, width);
        let geometric = Verdict::of(&outcome);
        let physical = match self.sampler.close(t_object_tcp) {
            // Held: the pads stop where `jaw_width` found them, so the robot check is the same.
            Ok(_) => geometric.clone(),
            Err(failure) => Verdict::failed(Step::CLOSE, failure.cause(), failure.to_string()),
        };
        Judged {
            width,
            geometric,
            physical,
            motion,
        }
    }

    /// Whether the grasp succeeds under the physical criterion: the hand holds the part and
    /// the robot picks and places it. The same answer as `judge(..).physical`, without the
    /// robot check where the hand does not hold, and without the motion.
    pub fn holds_and_places(&self, t_object_tcp: &Pose3) -> bool {
        self.sampler.close(t_object_tcp).is_ok()
            && self
                .check
                .check(t_object_tcp, self.sampler.jaw_width(t_object_tcp))
                .is_placed()
    }
}

impl Evaluator<'_> {
    /// The judge of grasps on the part lying in `pick` (the table and the part at its
    /// T_world_object).
    pub fn on_frame<'s>(&'s self, pick: &'s Scene) -> Result<OnFrame<'s>> {
        let com: Vector = self.solid.mass_properties().com;
        Ok(OnFrame {
            sampler: Sampler::new(self.solid, com, pick, self.gripper, self.sampler),
            check: PickPlaceCheck::new(self.robot, self.gripper, self.solid, pick, self.place)?,
        })
    }

    /// The grasp T_object_tcp on the part lying at T_world_object, under both criteria.
    pub fn judge(&self, t_world_object: Pose3, t_object_tcp: &Pose3) -> Result<Judged> {
        let pick = Scene::new("pick", t_world_object, &[])?;
        Ok(self.on_frame(&pick)?.judge(t_object_tcp))
    }

    /// The frame's trial, and the motion of its robot check (none without a plan).
    pub fn trial(&self, frame: &Frame) -> Result<(Trial, Motion)> {
        let Some((plan, t_camera_grasp)) = frame.plan else {
            return Ok((Trial::unplanned(frame.index), Motion::default()));
        };
        let t_world_tcp = frame.t_world_camera * t_camera_grasp;
        let t_object_tcp = frame.t_world_object.inverse() * t_world_tcp;
        let Judged {
            width,
            geometric,
            physical,
            motion,
        } = self.judge(frame.t_world_object, &t_object_tcp)?;
        let trial = Trial {
            frame: frame.index,
            grasp: Some(plan.grasp),
            quality: Some(plan.quality),
            t_world_tcp: Some((&t_world_tcp).into()),
            width: Some(width),
            geometric,
            physical,
        };
        Ok((trial, motion))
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

/// An evaluation set's rates under one criterion: the task (pick and place), the pick, and
/// the place among the frames whose pick succeeded; the failures by step and by cause.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    pub task: Rate,
    pub pick: Rate,
    pub place: Rate,
    pub failures: BTreeMap<Step, usize>,
    /// Failed trials by step and cause: `"place: left finger - block"`.
    pub causes: BTreeMap<String, usize>,
}

/// An evaluation set's rates under both criteria.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub frames: usize,
    pub geometric: Rates,
    pub physical: Rates,
    /// The network's quality of the grasps it chose, over the frames it planned on: a ranking
    /// network spreads it, one that learned only the class prior does not.
    pub quality: Option<Spread>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(values: &[f64]) -> Option<Spread> {
        (!values.is_empty()).then(|| Spread {
            mean: values.iter().sum::<f64>() / values.len() as f64,
            min: values.iter().copied().fold(f64::INFINITY, f64::min),
            max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

impl Summary {
    pub fn rates(&self, criterion: Criterion) -> &Rates {
        match criterion {
            Criterion::Geometric => &self.geometric,
            Criterion::Physical => &self.physical,
        }
    }
}

fn rates<'a>(verdicts: impl Iterator<Item = &'a Verdict> + Clone) -> Rates {
    let n = verdicts.clone().count();
    let picked = verdicts.clone().filter(|v| v.pick).count();
    let placed = verdicts.clone().filter(|v| v.place).count();
    let mut failures = BTreeMap::new();
    let mut causes = BTreeMap::new();
    for v in verdicts {
        if let Some(step) = v.failed {
            *failures.entry(step).or_insert(0) += 1;
            let cause = v.cause.as_deref().unwrap_or("unknown");
            *causes
                .entry(format!("{}: {cause}", step.name()))
                .or_insert(0) += 1;
        }
    }
    Rates {
        task: Rate::new(placed, n),
        pick: Rate::new(picked, n),
        place: Rate::new(placed, picked),
        failures,
        causes,
    }
}

pub fn summarise(trials: &[Trial]) -> Summary {
    let qualities: Vec<f64> = trials
        .iter()
        .filter_map(|t| t.quality.map(f64::from))
        .collect();
    Summary {
        frames: trials.len(),
        geometric: rates(trials.iter().map(|t| &t.geometric)),
        physical: rates(trials.iter().map(|t| &t.physical)),
        quality: Spread::of(&qualities),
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

    fn verdict(pick: bool, place: bool, failed: Option<Step>) -> Verdict {
        Verdict {
            pick,
            place,
            failed,
            cause: failed.map(|_| "a cause".to_string()),
            reason: None,
        }
    }

    fn trial(geometric: Verdict, physical: Verdict) -> Trial {
        Trial {
            frame: 0,
            grasp: None,
            quality: Some(0.5),
            t_world_tcp: None,
            width: None,
            geometric,
            physical,
        }
    }

    #[test]
    fn place_counts_among_the_picked_frames_per_criterion() {
        let place = Some(Step::Robot(PickPlaceStep::Place));
        let ok = verdict(true, true, None);
        let trials = [
            trial(ok.clone(), ok.clone()),
            trial(verdict(true, false, place), verdict(true, false, place)),
            trial(ok.clone(), verdict(false, false, Some(Step::CLOSE))),
            trial(ok.clone(), ok.clone()),
        ];
        let s = summarise(&trials);
        let g = &s.geometric;
        assert_eq!((g.task.successes, g.task.trials), (3, 4));
        assert_eq!((g.pick.successes, g.pick.trials), (4, 4));
        assert_eq!((g.place.successes, g.place.trials), (3, 4));
        let p = &s.physical;
        assert_eq!((p.task.successes, p.pick.successes), (2, 3));
        assert_eq!((p.place.successes, p.place.trials), (2, 3));
        assert_eq!(p.failures[&Step::CLOSE], 1);
        assert_eq!(p.causes["close: a cause"], 1);
        assert_eq!(g.causes["place: a cause"], 1);
        assert!(Step::Robot(PickPlaceStep::Lift).is_pick());
        assert!(!Step::Robot(PickPlaceStep::Place).is_pick());
    }

    #[test]
    fn steps_are_written_by_name_and_read_back() {
        let steps = [Step::PLAN, Step::CLOSE, Step::Robot(PickPlaceStep::Retreat)];
        let json = serde_json::to_string(&steps).unwrap();
        assert_eq!(json, r#"["plan","close","retreat"]"#);
        assert_eq!(serde_json::from_str::<Vec<Step>>(&json).unwrap(), steps);
        let by_step: BTreeMap<Step, usize> = steps.iter().map(|&s| (s, 1)).collect();
        let json = serde_json::to_string(&by_step).unwrap();
        assert_eq!(
            serde_json::from_str::<BTreeMap<Step, usize>>(&json).unwrap(),
            by_step
        );
    }
}
