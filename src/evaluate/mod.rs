//! Whether a planned grasp does the assembly step, judged by each registered criterion
//! ([`criterion`]: a criterion is data, a name with a judge behind it):
//!
//! - **geometric** and **physical** ([`geometric`]): the paper's robot check on geometry
//!   alone, and the same after the closed hand holds the part;
//! - **dynamic** ([`dynamic`]): where the robot can move as the geometric check planned, the
//!   pick, the carry and the insertion simulated with contacts.
//!
//! And the rates over an evaluation set, with Wilson intervals, per criterion. A trial and a
//! summary hold their criteria as data (a map by criterion), so that every table, sheet and
//! episode shows them all without code of its own per criterion.

pub mod criterion;
pub mod dynamic;
pub mod episode;
pub mod geometric;

pub use crate::stats::Rate;
pub use criterion::{Criterion, Grasp, Judge, Judgement, register};

/// Every built-in criterion's judge, in the order tables show them: a new criterion is its
/// judge's module and a line here. Each judges after those before it (a judge may refine an
/// earlier verdict), so the paper's comes first.
const JUDGES: [&dyn Judge; 3] = [
    &geometric::Geometric,
    &geometric::Physical,
    &dynamic::Dynamic,
];

use std::collections::BTreeMap;

use anyhow::Result;
use parry3d_f64::math::{Pose3, Vector};
use serde::{Deserialize, Serialize};

use crate::dynamics::{DynamicsSpec, PartBody, Sample};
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
    Held(HeldStep),
}

/// The steps of the dynamic criterion's protocol that neither the trial nor the robot check
/// has (its close and lift are theirs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeldStep {
    /// Pulled at the part's weight along five directions, lifted.
    Tug,
    /// Carried to above its place.
    Carry,
    /// Lowered into its place.
    Insert,
    /// Let go of at its place.
    Release,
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
            Step::Trial(_) | Step::Held(HeldStep::Tug) => true,
            Step::Robot(s) => s.is_pick(),
            Step::Held(_) => false,
        }
    }

    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .expect("steps serialize as their names")
    }
}

/// A trial's verdict under each criterion it was judged by.
pub type Verdicts = BTreeMap<Criterion, Verdict>;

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
    pub(crate) fn failed(step: Step, cause: String, reason: String) -> Verdict {
        Verdict {
            pick: false,
            place: false,
            failed: Some(step),
            cause: Some(cause),
            reason: Some(reason),
        }
    }

    pub(crate) fn of(outcome: &PickPlaceOutcome) -> Verdict {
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
    /// By criterion: `geometric`, `physical`, ... beside the fields above.
    #[serde(flatten)]
    pub verdicts: Verdicts,
}

/// How a trial stands under its criteria.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standing {
    /// Placed under every criterion.
    Placed,
    /// Placed under some, not all.
    Partly,
    Failed,
}

impl Trial {
    /// The trial's verdict under `criterion`; a trial not judged by it failed it (a
    /// criterion can only be missing where nothing was judged).
    pub fn verdict(&self, criterion: Criterion) -> &Verdict {
        static UNJUDGED: std::sync::LazyLock<Verdict> = std::sync::LazyLock::new(|| Verdict {
            pick: false,
            place: false,
            failed: None,
            cause: Some("not judged".to_string()),
            reason: Some("not judged by this criterion".to_string()),
        });
        self.verdicts.get(&criterion).unwrap_or(&UNJUDGED)
    }

    /// A frame on which the policy found no grasp: every criterion fails at `plan`.
    pub fn unplanned(frame: u64, criteria: &[Criterion]) -> Trial {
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
            verdicts: criteria.iter().map(|&c| (c, none.clone())).collect(),
        }
    }

    pub fn standing(&self) -> Standing {
        let placed = self.verdicts.values().filter(|v| v.place).count();
        match placed {
            0 => Standing::Failed,
            n if n == self.verdicts.len() => Standing::Placed,
            _ => Standing::Partly,
        }
    }

    /// The verdicts in a line: "geometric placed; physical failed at close: ...".
    pub fn describe(&self) -> String {
        let verdicts: Vec<String> = self
            .verdicts
            .iter()
            .map(|(c, v)| match (&v.failed, &v.reason) {
                (Some(step), Some(reason)) => {
                    format!("{} failed at {}: {reason}", c.name(), step.name())
                }
                _ => format!("{} placed", c.name()),
            })
            .collect();
        verdicts.join("; ")
    }
}

/// The part, the hand and the robot, and the place scene; the pick scene is each frame's.
/// Without `dynamics` (its physics, and the part as the simulation holds it) a grasp is judged
/// by the geometric and physical criteria only.
pub struct Evaluator<'a> {
    pub solid: &'a Solid,
    pub gripper: &'a Gripper,
    pub sampler: &'a SamplerConfig,
    pub robot: &'a RobotSpec,
    pub place: &'a Scene,
    pub dynamics: Option<(&'a DynamicsSpec, &'a PartBody)>,
}

/// Where the frame's camera and part were, and what the policy planned there (with its
/// T_camera_grasp).
pub struct Frame<'a> {
    pub index: u64,
    pub t_world_camera: Pose3,
    pub t_world_object: Pose3,
    pub plan: Option<(&'a Plan, Pose3)>,
}

/// A grasp judged by each criterion, the width the part is attached at, the robot's motion
/// the geometric check visited, and the bodies over time where the trial was simulated.
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    pub width: f64,
    pub verdicts: Verdicts,
    pub motion: Motion,
    pub simulated: Vec<Sample>,
}

impl Judged {
    /// Its verdict under `criterion`, which the judge judged by.
    pub fn verdict(&self, criterion: Criterion) -> &Verdict {
        &self.verdicts[&criterion]
    }
}

/// The checks of one pick scene, built once for every grasp judged on it (a frame's trial,
/// or the many datapoints a dataset labels on one frame).
pub struct OnFrame<'a> {
    sampler: Sampler<'a>,
    check: PickPlaceCheck,
    evaluator: &'a Evaluator<'a>,
    pick: &'a Scene,
}

impl OnFrame<'_> {
    /// The criteria this judge judges by.
    pub fn criteria(&self) -> Vec<Criterion> {
        self.evaluator.criteria()
    }

    /// The grasp T_object_tcp under each criterion, judged in their order; the bodies over
    /// time are the executed criterion's.
    pub fn judge(&self, t_object_tcp: &Pose3) -> Result<Judged> {
        let width = self.sampler.jaw_width(t_object_tcp);
        let (outcome, motion) = self.check.check_with_motion(t_object_tcp, width);
        let grasp = Grasp {
            t_object_tcp,
            width,
            outcome: &outcome,
            on: self,
        };
        let mut verdicts = Verdicts::new();
        let mut simulated = Vec::new();
        for judge in self.evaluator.judges() {
            let judged = judge.judge(&grasp, &verdicts)?;
            if judge.criterion() == Criterion::EXECUTED {
                simulated = judged.samples;
            }
            verdicts.insert(judge.criterion(), judged.verdict);
        }
        Ok(Judged {
            width,
            verdicts,
            motion,
            simulated,
        })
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

    /// Whether the grasp succeeds under the physical criterion and, where the evaluator
    /// simulates, the dynamic one too: the part held, placed, and come to rest at its place.
    /// The simulation runs only where the cheaper checks pass.
    pub fn holds_places_and_settles(&self, t_object_tcp: &Pose3) -> Result<bool> {
        if !self.holds_and_places(t_object_tcp) {
            return Ok(false);
        }
        if self.evaluator.dynamics.is_none() {
            return Ok(true);
        }
        Ok(self.judge(t_object_tcp)?.verdict(Criterion::DYNAMIC).place)
    }
}

impl<'a> Evaluator<'a> {
    /// The registered judges that apply to it, in their order.
    fn judges(&self) -> Vec<&'static dyn Judge> {
        criterion::judges()
            .into_iter()
            .filter(|j| j.applies(self))
            .collect()
    }

    /// The criteria it judges by, in their order.
    pub fn criteria(&self) -> Vec<Criterion> {
        self.judges().iter().map(|j| j.criterion()).collect()
    }

    /// The judge of grasps on the part lying in `pick` (the table and the part at its
    /// T_world_object).
    pub fn on_frame(&'a self, pick: &'a Scene) -> Result<OnFrame<'a>> {
        let com: Vector = self.solid.mass_properties().com;
        Ok(OnFrame {
            sampler: Sampler::new(self.solid, com, pick, self.gripper, self.sampler),
            check: PickPlaceCheck::new(self.robot, self.gripper, self.solid, pick, self.place)?,
            evaluator: self,
            pick,
        })
    }

    /// The grasp T_object_tcp on the part lying at T_world_object, under each criterion.
    pub fn judge(&self, t_world_object: Pose3, t_object_tcp: &Pose3) -> Result<Judged> {
        let pick = Scene::new("pick", t_world_object, &[])?;
        self.on_frame(&pick)?.judge(t_object_tcp)
    }

    /// The frame's trial, the motion of its robot check and its simulation (none without a
    /// plan).
    pub fn trial(&self, frame: &Frame) -> Result<(Trial, Motion, Vec<Sample>)> {
        let Some((plan, t_camera_grasp)) = frame.plan else {
            let trial = Trial::unplanned(frame.index, &self.criteria());
            return Ok((trial, Motion::default(), Vec::new()));
        };
        let t_world_tcp = frame.t_world_camera * t_camera_grasp;
        let t_object_tcp = frame.t_world_object.inverse() * t_world_tcp;
        let Judged {
            width,
            verdicts,
            motion,
            simulated,
        } = self.judge(frame.t_world_object, &t_object_tcp)?;
        let trial = Trial {
            frame: frame.index,
            grasp: Some(plan.grasp),
            quality: Some(plan.quality),
            t_world_tcp: Some((&t_world_tcp).into()),
            width: Some(width),
            verdicts,
        };
        Ok((trial, motion, simulated))
    }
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

/// An evaluation set's rates under each criterion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub frames: usize,
    /// By criterion: `geometric`, `physical`, ... beside the fields here.
    #[serde(flatten)]
    pub rates: BTreeMap<Criterion, Rates>,
    /// The network's quality of the grasps it chose, over the frames it planned on: a ranking
    /// network spreads it, one that learned only the class prior does not.
    pub quality: Option<Spread>,
    /// Trials that two criteria judge differently, among the criteria after the paper's
    /// (which each of them refines), by what failed: `"physical placed, dynamic failed at
    /// insert: jammed at the insertion"`.
    pub disagreements: BTreeMap<String, usize>,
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
    /// The rates under `criterion`: of no trials where the set was not judged by it.
    pub fn rates(&self, criterion: Criterion) -> &Rates {
        static UNJUDGED: std::sync::LazyLock<Rates> =
            std::sync::LazyLock::new(|| rates(std::iter::empty()));
        self.rates.get(&criterion).unwrap_or(&UNJUDGED)
    }

    pub fn criteria(&self) -> impl Iterator<Item = Criterion> + '_ {
        self.rates.keys().copied()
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

/// Per pair of criteria after the paper's, the trials one places and the other does not, by
/// the other's failing step and cause.
fn disagreements(
    trials: &[Trial],
    criteria: &std::collections::BTreeSet<Criterion>,
) -> BTreeMap<String, usize> {
    let refining: Vec<Criterion> = criteria
        .iter()
        .copied()
        .filter(|&c| c != Criterion::GEOMETRIC)
        .collect();
    let mut out = BTreeMap::new();
    for t in trials {
        for &a in &refining {
            for &b in &refining {
                let (va, vb) = (t.verdict(a), t.verdict(b));
                if a == b || !va.place || vb.place {
                    continue;
                }
                let failed = vb.failed.map_or("?".to_string(), Step::name);
                let cause = vb.cause.as_deref().unwrap_or("unknown");
                let key = format!(
                    "{} placed, {} failed at {failed}: {cause}",
                    a.name(),
                    b.name()
                );
                *out.entry(key).or_insert(0) += 1;
            }
        }
    }
    out
}

pub fn summarise(trials: &[Trial]) -> Summary {
    let qualities: Vec<f64> = trials
        .iter()
        .filter_map(|t| t.quality.map(f64::from))
        .collect();
    let criteria: std::collections::BTreeSet<Criterion> = trials
        .iter()
        .flat_map(|t| t.verdicts.keys().copied())
        .collect();
    Summary {
        frames: trials.len(),
        disagreements: disagreements(trials, &criteria),
        rates: criteria
            .into_iter()
            .map(|c| (c, rates(trials.iter().map(|t| t.verdict(c)))))
            .collect(),
        quality: Spread::of(&qualities),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            verdicts: Verdicts::from([
                (Criterion::GEOMETRIC, geometric),
                (Criterion::PHYSICAL, physical),
            ]),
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
        let g = s.rates(Criterion::GEOMETRIC);
        assert_eq!((g.task.successes, g.task.trials), (3, 4));
        assert_eq!((g.pick.successes, g.pick.trials), (4, 4));
        assert_eq!((g.place.successes, g.place.trials), (3, 4));
        let p = s.rates(Criterion::PHYSICAL);
        assert_eq!((p.task.successes, p.pick.successes), (2, 3));
        assert_eq!((p.place.successes, p.place.trials), (2, 3));
        assert_eq!(p.failures[&Step::CLOSE], 1);
        assert_eq!(p.causes["close: a cause"], 1);
        assert_eq!(g.causes["place: a cause"], 1);
        assert!(Step::Robot(PickPlaceStep::Lift).is_pick());
        assert!(!Step::Robot(PickPlaceStep::Place).is_pick());
    }

    #[test]
    fn criteria_after_the_papers_that_disagree_are_counted_by_what_failed() {
        let ok = verdict(true, true, None);
        let jammed = verdict(true, false, Some(Step::Held(HeldStep::Insert)));
        let not_held = verdict(false, false, Some(Step::CLOSE));
        let judged = |physical: &Verdict, dynamic: &Verdict| Trial {
            verdicts: Verdicts::from([
                (Criterion::GEOMETRIC, ok.clone()),
                (Criterion::PHYSICAL, physical.clone()),
                (Criterion::DYNAMIC, dynamic.clone()),
            ]),
            ..trial(ok.clone(), ok.clone())
        };
        let trials = [
            judged(&ok, &jammed),
            judged(&ok, &jammed),
            judged(&not_held, &ok),
            judged(&ok, &ok),
        ];
        let d = summarise(&trials).disagreements;
        assert_eq!(d.len(), 2, "{d:?}");
        assert_eq!(d["physical placed, dynamic failed at insert: a cause"], 2);
        assert_eq!(d["dynamic placed, physical failed at close: a cause"], 1);
        // The paper's criterion is refined by the others, not set against them.
        assert!(
            summarise(&trials[..1])
                .disagreements
                .keys()
                .all(|k| !k.contains("geometric"))
        );
    }

    #[test]
    fn steps_are_written_by_name_and_read_back() {
        let steps = [
            Step::PLAN,
            Step::CLOSE,
            Step::Robot(PickPlaceStep::Retreat),
            Step::Held(HeldStep::Insert),
        ];
        let json = serde_json::to_string(&steps).unwrap();
        assert_eq!(json, r#"["plan","close","retreat","insert"]"#);
        assert_eq!(serde_json::from_str::<Vec<Step>>(&json).unwrap(), steps);
        let by_step: BTreeMap<Step, usize> = steps.iter().map(|&s| (s, 1)).collect();
        let json = serde_json::to_string(&by_step).unwrap();
        assert_eq!(
            serde_json::from_str::<BTreeMap<Step, usize>>(&json).unwrap(),
            by_step
        );
    }
}
