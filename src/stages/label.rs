//! `label`: pick grasps labelled valid by proximity (a place grasp corresponds to them) or by
//! feasibility (the robot can pick the part with them and place it).

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use super::sample::{SampleOutput, SampleStage};
use super::{PartSpec, WrittenKeys};
use crate::artifact::Record;
use crate::engine::{Context, Declared, Input, Inputs, Output, Produces, Stage, Upstream};
use crate::grasp::correspond::{Tolerance, closest_apart, dedupe, label, nearest_pairs};
use crate::grasp::gripper::Gripper;
use crate::grasp::record::{ChosenPose, GraspRecord, LabelCounts, Labels, PassedOver};
use crate::robot::pick_place::{
    Failure, OutcomeRecord, PickPlaceCheck, PickPlaceOutcome, PickPlaceStep, RobotSpec,
};
use crate::scene::{Resting, SceneSpec, stable_poses};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "label";

/// The label stage's output folder: `labels.json`, and with `method: feasibility`
/// `feasibility.json`.
pub struct LabelOutput {
    dir: PathBuf,
}

impl Output for LabelOutput {
    fn at(dir: &Path) -> Self {
        LabelOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl LabelOutput {
    const LABELS: Record<Labels> = Record::new("labels.json", "a labels file of the label stage");
    const FEASIBILITY: Record<Vec<CheckedGrasp>> =
        Record::new("feasibility.json", "a feasibility file of the label stage");

    /// The kept pick grasps, valid and not, in the object frame.
    pub fn labels(&self) -> Result<Labels> {
        Self::LABELS.read(&self.dir)
    }

    /// The pose `first_valid` took.
    pub fn chosen_pose(&self) -> Result<ChosenPose> {
        Self::LABELS.read(&self.dir)?.resting.with_context(|| {
            format!(
                "{}: labels without the pose `resting: first_valid` took",
                self.dir.display()
            )
        })
    }

    /// How the part rests on the table: `asked`, or under `first_valid` the pose these labels
    /// took.
    pub fn resting(&self, asked: &Resting) -> Result<Resting> {
        Ok(match asked {
            Resting::FirstValid => Resting::Stable(self.chosen_pose()?.stable),
            r => r.clone(),
        })
    }

    /// With `method: feasibility`: each kept pick grasp with the robot check's outcome.
    pub fn feasibility(&self) -> Result<Vec<CheckedGrasp>> {
        Self::FEASIBILITY.read(&self.dir)
    }
}

#[derive(Declared)]
pub struct LabelStage {
    pub tolerance: Tolerance,
    /// The robot task, when labelling by feasibility.
    #[key(nested, absent_if = Option::is_none)]
    pub feasibility: Option<Feasibility>,
    /// The grasps sampled in the pick scene, and (for proximity, exactly when `feasibility` is
    /// none) in the place scene. In the key as `posed`, the sampling of `Picks::Posed`; absent
    /// for sampled picks, whose key is an input.
    #[key(input, rename = "posed", with = Picks::key_form, absent_if = Picks::is_sampled)]
    pub pick: Picks,
    #[key(input)]
    pub place: Option<Upstream<SampleOutput>>,
    /// The keys its remedies name; not in the key, as they change no label.
    #[key(skip)]
    pub written: WrittenKeys,
}

/// Where a label stage's pick grasps come from.
pub enum Picks {
    /// A sample stage's, in the resting pose the file gives.
    Sampled(Upstream<SampleOutput>),
    /// `resting: first_valid`: sampled here, as `sample` samples them, in the stable poses most
    /// probable first until a pose admits a valid grasp; with `chosen_by`, in the pose that
    /// label stage took (the part alone of the isolation comparison).
    Posed {
        sample: SampleStage,
        chosen_by: Option<Upstream<LabelOutput>>,
    },
}

impl Picks {
    fn is_sampled(&self) -> bool {
        matches!(self, Picks::Sampled(_))
    }

    fn key_form(&self) -> Json {
        match self {
            Picks::Sampled(_) => Json::Null,
            Picks::Posed { sample, .. } => sample.params(),
        }
    }
}

/// Sampled picks come in by their task; posed ones are sampled here, from the part's mesh, in
/// the pose the label stage `chosen_by` took.
impl Inputs for Picks {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        match self {
            Picks::Sampled(pick) => pick.push_inputs(inputs),
            Picks::Posed { sample, chosen_by } => {
                chosen_by.push_inputs(inputs);
                sample.part.push_inputs(inputs);
            }
        }
    }
}

/// What the robot check needs: the part, the hand, both scenes and the robot.
#[derive(Clone, Debug, Declared)]
pub struct Feasibility {
    #[key(input, with = PartSpec::key_form)]
    pub part: PartSpec,
    pub gripper: Gripper,
    pub pick: SceneSpec,
    #[key(input, param)]
    pub place: SceneSpec,
    #[key(input, param)]
    pub robot: RobotSpec,
}

impl Feasibility {
    fn resting(&self, resting: Resting) -> Feasibility {
        Feasibility {
            pick: self.pick.with_resting(resting),
            ..self.clone()
        }
    }

    pub fn pick_place_check(&self) -> Result<PickPlaceCheck> {
        let solid = self.part.solid()?;
        PickPlaceCheck::new(
            &self.robot,
            &self.gripper,
            &solid,
            &self.pick.build(&solid)?,
            &self.place.build(&solid)?,
        )
    }
}

/// The settings that decide which pick grasps the place admits, as the file writes them.
fn what_to_change(keys: &WrittenKeys) -> String {
    format!(
        "change the part's resting pose (`{}`; `orchestrate poses FILE` lists its stable poses \
         and the valid grasps of each), its place pose (`{}`) or the fixtures (`{}`)",
        keys.resting, keys.place_pose, keys.fixtures
    )
}

/// Within this many tolerances the nearest pair is a matter of sampling density: more grasps
/// on both sides put one nearer. Beyond it the scenes' grasps are on other parts of the part
/// or come from other directions, and more of them will not meet.
const NEAR_MISS: f64 = 2.0;

/// Why proximity labelled no pick grasp valid: the counts, the nearest pairs, and what can
/// help given how they miss.
fn no_corresponding_grasp(
    picks: &[Pose3],
    places: &[Pose3],
    tol: &Tolerance,
    keys: &WrittenKeys,
) -> String {
    let what_to_change = what_to_change(keys);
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
    let (distance, angle) = closest_apart(picks, places, tol);
    let near = pairs.first().is_some_and(|n| {
        n.distance_m <= NEAR_MISS * tol.position_m && n.angle_deg <= NEAR_MISS * tol.angle_deg
    });
    let help = if near {
        format!(
            "the nearest pair misses by less than {NEAR_MISS} tolerances, so more grasps can \
             close it: sample more in both scenes (`{}`, `{}`; {} and {} now), or \
             {what_to_change}",
            keys.pick_sampling,
            keys.place_sampling,
            picks.len(),
            places.len()
        )
    } else if let Some(angle) = angle {
        format!(
            "pick and place grasps meet the part at the same places but at least {angle:.0} deg \
             apart in direction, which more grasps will not close: the pick scene's approaches \
             (the resting pose, `{}.max_approach_angle_deg`) are not the ones the place \
             leaves free; {what_to_change}",
            keys.pick_sampling
        )
    } else {
        format!(
            "no place grasp comes within {:.1} mm of a pick grasp, so the place scene leaves \
             free other parts of the part than the pick scene reaches, and more grasps will not \
             meet; {what_to_change}",
            distance * 1e3
        )
    };
    format!(
        "no pick grasp is valid: none of the {} pick grasps (after dropping near-duplicates) has \
         a place grasp among {} within {} mm and {} deg{}. A fine-tune on a dataset without a \
         positive would learn nothing. {}; `label.method: feasibility` shows which step of the \
         robot task fails",
        picks.len(),
        places.len(),
        tol.position_m * 1e3,
        tol.angle_deg,
        if nearest.is_empty() {
            String::new()
        } else {
            format!("; the nearest pairs: {}", nearest.join("; "))
        },
        upper_first(&help)
    )
}

fn upper_first(s: &str) -> String {
    let mut chars = s.chars();
    chars
        .next()
        .map(|c| c.to_uppercase().chain(chars).collect())
        .unwrap_or_default()
}

/// Why feasibility labelled no pick grasp valid: the failing steps, counted.
fn no_feasible_grasp(outcomes: &[PickPlaceOutcome], keys: &WrittenKeys) -> String {
    let what_to_change = what_to_change(keys);
    let failures: Vec<&Failure> = outcomes.iter().filter_map(|o| o.failure()).collect();
    let mut by_step = std::collections::BTreeMap::<PickPlaceStep, usize>::new();
    for f in &failures {
        *by_step.entry(f.step).or_default() += 1;
    }
    let steps: Vec<String> = by_step
        .iter()
        .map(|(s, n)| format!("{}: {n}", format!("{s:?}").to_lowercase()))
        .collect();
    let example = failures
        .first()
        .map_or_else(|| "no reason given".to_string(), |f| f.to_string());
    format!(
        "no pick grasp is valid: the robot task failed for all {} pick grasps (after dropping \
         near-duplicates), by step: {} (for example: {example}; the stage's log has every \
         outcome). A fine-tune on a dataset without a positive would learn nothing; \
         {what_to_change}, or sample more pick grasps (`{}`)",
        outcomes.len(),
        steps.join(", "),
        keys.pick_sampling
    )
}

/// A pick grasp and what the robot check made of it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckedGrasp {
    pub grasp: GraspRecord,
    pub outcome: OutcomeRecord,
}

impl Produces for LabelStage {
    type Output = LabelOutput;
}

impl Stage for LabelStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn expected_seconds(&self) -> f64 {
        // The robot check is about 10 ms a grasp; proximity is instant.
        if self.feasibility.is_some() {
            1.0
        } else {
            0.01
        }
    }
    fn version(&self) -> u32 {
        1
    }
    fn outputs(&self) -> Vec<String> {
        let mut out = vec![LabelOutput::LABELS.declared()];
        if self.feasibility.is_some() {
            out.push(LabelOutput::FEASIBILITY.declared());
        }
        out
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let attempt = match &self.pick {
            Picks::Sampled(pick) => {
                let picks = ctx.read(pick)?.grasps()?.in_object_frame();
                self.label(ctx, picks, self.feasibility.as_ref())?
            }
            Picks::Posed { sample, chosen_by } => self.first_valid(ctx, sample, chosen_by)?,
        };
        if let Some(checked) = &attempt.checked {
            LabelOutput::FEASIBILITY.write(ctx.out_dir(), checked)?;
        }
        let labels = attempt.labels.map_err(anyhow::Error::msg)?;
        LabelOutput::LABELS.write(ctx.out_dir(), &labels)
    }
}

/// One pose's labelling: the robot check's outcomes (feasibility), and the labels or why none
/// is valid.
struct Attempt {
    checked: Option<Vec<CheckedGrasp>>,
    labels: Result<Labels, String>,
}

impl LabelStage {
    /// `picks` (object frame) labelled by proximity, or by `feasibility`'s robot check.
    fn label(
        &self,
        ctx: &mut Context,
        picks: Vec<GraspRecord>,
        feasibility: Option<&Feasibility>,
    ) -> Result<Attempt> {
        let pose = |g: &GraspRecord| Pose3::from(&g.pose);
        let pick_poses: Vec<Pose3> = picks.iter().map(pose).collect();
        let kept = dedupe(&pick_poses, &self.tolerance);
        let kept_poses: Vec<Pose3> = kept.iter().map(|&i| pick_poses[i]).collect();
        let (valid, places, checked) = match feasibility {
            None => {
                let place = self
                    .place
                    .as_ref()
                    .context("labels by proximity need the place scene's grasps")?;
                let places = ctx.read(place)?.grasps()?.in_object_frame();
                let place_poses: Vec<Pose3> = places.iter().map(pose).collect();
                let valid = label(&kept_poses, &place_poses, &self.tolerance);
                if !valid.contains(&true) {
                    let why = no_corresponding_grasp(
                        &kept_poses,
                        &place_poses,
                        &self.tolerance,
                        &self.written,
                    );
                    return Ok(Attempt {
                        checked: None,
                        labels: Err(why),
                    });
                }
                (valid, places.len(), None)
            }
            Some(f) => {
                let check = f.pick_place_check()?;
                let outcomes: Vec<PickPlaceOutcome> = kept
                    .iter()
                    .zip(&kept_poses)
                    .map(|(&i, t_object_tcp)| check.check(t_object_tcp, picks[i].width))
                    .collect();
                let checked: Vec<CheckedGrasp> = kept
                    .iter()
                    .zip(&outcomes)
                    .map(|(&i, outcome)| CheckedGrasp {
                        grasp: picks[i].clone(),
                        outcome: outcome.into(),
                    })
                    .collect();
                if !outcomes.iter().any(PickPlaceOutcome::is_placed) {
                    for (i, f) in outcomes.iter().filter_map(|o| o.failure()).enumerate() {
                        ctx.log(format!("pick grasp {i}: {:?}: {f}", f.step));
                    }
                    return Ok(Attempt {
                        checked: Some(checked),
                        labels: Err(no_feasible_grasp(&outcomes, &self.written)),
                    });
                }
                let valid = outcomes.iter().map(PickPlaceOutcome::is_placed).collect();
                (valid, 0, Some(checked))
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
        ctx.log(labelled(&counts));
        Ok(Attempt {
            checked,
            labels: Ok(Labels {
                valid: yes,
                invalid: no,
                counts,
                resting: None,
            }),
        })
    }

    /// `resting: first_valid`: the part's stable poses tried most probable first, each sampled
    /// as `sample` samples and labelled, until one admits a valid grasp; with `chosen_by` the
    /// pose that label stage took alone.
    fn first_valid(
        &self,
        ctx: &mut Context,
        sample: &SampleStage,
        chosen_by: &Option<Upstream<LabelOutput>>,
    ) -> Result<Attempt> {
        let solid = sample.part.solid().context("part")?;
        let poses = stable_poses(solid.hull_points(), solid.mass_properties().com)?;
        let candidates: Vec<usize> = match chosen_by {
            Some(by) => vec![ctx.read(by)?.chosen_pose()?.stable],
            None => (0..poses.len().min(Resting::FIRST_VALID_TRIES)).collect(),
        };
        let mut passed_over = Vec::new();
        for stable in candidates {
            let probability = poses[stable].probability;
            ctx.log(format!(
                "stable pose {stable} (probability {probability:.3})"
            ));
            let posed = SampleStage {
                scene: sample.scene.with_resting(Resting::Stable(stable)),
                ..sample.clone()
            };
            let attempt = match posed.sample_as_read(ctx)? {
                Err(why) => Attempt {
                    checked: None,
                    labels: Err(why),
                },
                Ok(grasps) => {
                    let feasibility =
                        (self.feasibility.as_ref()).map(|f| f.resting(Resting::Stable(stable)));
                    self.label(ctx, grasps.in_object_frame(), feasibility.as_ref())?
                }
            };
            match attempt.labels {
                Ok(mut labels) => {
                    labels.resting = Some(ChosenPose {
                        stable,
                        probability,
                        passed_over,
                    });
                    return Ok(Attempt {
                        checked: attempt.checked,
                        labels: Ok(labels),
                    });
                }
                // The pose the in-scene labels took admits nothing alone: that reason, not a
                // search over poses this stage was not asked to make.
                Err(why) if chosen_by.is_some() => {
                    return Ok(Attempt {
                        checked: attempt.checked,
                        labels: Err(why),
                    });
                }
                Err(why) => {
                    ctx.log(format!("stable pose {stable} passed over: {why}"));
                    passed_over.push(PassedOver {
                        stable,
                        probability,
                        reason: why,
                    });
                }
            }
        }
        Ok(Attempt {
            checked: None,
            labels: Err(no_pose_admits(poses.len(), &passed_over, &self.written)),
        })
    }
}

/// A reason's first sentence: what failed and how often, without its remedies.
fn first_sentence(reason: &str) -> &str {
    reason.split(". ").next().unwrap_or(reason)
}

/// Why `first_valid` found no pose: each pose tried, with why it admits no valid grasp.
fn no_pose_admits(poses: usize, tried: &[PassedOver], keys: &WrittenKeys) -> String {
    let each: Vec<String> = tried
        .iter()
        .map(|p| {
            format!(
                "pose {} (probability {:.3}): {}",
                p.stable,
                p.probability,
                first_sentence(&p.reason)
            )
        })
        .collect();
    format!(
        "no stable pose admits a valid pick grasp: of the part's {poses} stable poses the {} most \
         probable were tried ({}; the stage's log has each pose's full reason). Set the part's \
         resting pose yourself (`{}: {{orientation: {{rpy_deg: [...]}}}}`), or change its place \
         pose (`{}`) or the fixtures (`{}`)",
        tried.len(),
        each.join("; "),
        keys.resting,
        keys.place_pose,
        keys.fixtures
    )
}

/// What `show` says of a label artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    let labels = LabelOutput::at(out).labels()?;
    let mut lines = vec![labelled(&labels.counts)];
    lines.extend(labels.resting.as_ref().map(taken));
    Ok(lines)
}

/// What `first_valid` took and why.
fn taken(c: &ChosenPose) -> String {
    let passed: Vec<String> = c
        .passed_over
        .iter()
        .map(|p| {
            format!(
                "pose {} ({:.3}): {}",
                p.stable,
                p.probability,
                first_sentence(&p.reason)
            )
        })
        .collect();
    let why = if passed.is_empty() {
        "the most probable".to_string()
    } else {
        format!(
            "the most probable that admits a valid grasp; passed over: {}",
            passed.join("; ")
        )
    };
    format!(
        "resting in stable pose {} (probability {:.3}), {why}",
        c.stable, c.probability
    )
}

fn labelled(c: &LabelCounts) -> String {
    let kept = c.pick_sampled - c.pick_duplicates_dropped;
    format!(
        "{} pick grasps ({} near-duplicates dropped), {} place grasps; {} of the {kept} kept \
         pick grasps valid ({:.0}%)",
        c.pick_sampled,
        c.pick_duplicates_dropped,
        c.place_sampled,
        c.valid,
        percent(c.valid, kept)
    )
}

fn percent(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::{Rot3, Vector};

    use super::*;

    fn pose(x: f64, yaw_deg: f64) -> Pose3 {
        Pose3::from_parts(
            Vector::new(x, 0.0, 0.0),
            Rot3::from_rotation_z(yaw_deg.to_radians()),
        )
    }

    #[test]
    fn a_near_miss_suggests_more_grasps_and_a_far_one_does_not() {
        let tol = Tolerance::default();
        let picks = [pose(0.0, 0.0)];
        let near =
            no_corresponding_grasp(&picks, &[pose(0.007, 0.0)], &tol, &WrittenKeys::default());
        assert!(near.contains("more grasps can close it"), "{near}");
        let turned =
            no_corresponding_grasp(&picks, &[pose(0.001, 60.0)], &tol, &WrittenKeys::default());
        assert!(turned.contains("at least 60 deg apart"), "{turned}");
        assert!(!turned.contains("sample more"), "{turned}");
        let elsewhere =
            no_corresponding_grasp(&picks, &[pose(0.05, 0.0)], &tol, &WrittenKeys::default());
        assert!(elsewhere.contains("within 50.0 mm"), "{elsewhere}");
        assert!(!elsewhere.contains("sample more"), "{elsewhere}");
    }

    #[test]
    fn first_valid_says_each_pose_it_passed_over_by_the_first_sentence_of_its_reason() {
        let passed = |stable, reason: &str| PassedOver {
            stable,
            probability: 0.25,
            reason: reason.to_string(),
        };
        let tried = [
            passed(
                0,
                "no pick grasp is valid: 17 fail. A fine-tune would learn nothing",
            ),
            passed(1, "the pick scene kept no grasp"),
        ];
        let none = no_pose_admits(6, &tried, &WrittenKeys::default());
        assert!(none.starts_with("no stable pose admits a valid pick grasp: of the part's 6 stable poses the 2 most probable were tried (pose 0 (probability 0.250): no pick grasp is valid: 17 fail; pose 1"), "{none}");
        assert!(!none.contains("learn nothing"), "{none}");
        assert!(none.contains("`pick.resting: {orientation"), "{none}");
        let chosen = ChosenPose {
            stable: 2,
            probability: 0.1,
            passed_over: tried.to_vec(),
        };
        assert_eq!(
            taken(&chosen),
            "resting in stable pose 2 (probability 0.100), the most probable that admits a \
             valid grasp; passed over: pose 0 (0.250): no pick grasp is valid: 17 fail; pose 1 \
             (0.250): the pick scene kept no grasp"
        );
        let first = ChosenPose {
            passed_over: Vec::new(),
            ..chosen
        };
        assert_eq!(
            taken(&first),
            "resting in stable pose 2 (probability 0.100), the most probable"
        );
    }

    #[test]
    fn label_counts_read_as_a_sentence() {
        let c = LabelCounts {
            pick_sampled: 30,
            pick_duplicates_dropped: 8,
            place_sampled: 200,
            valid: 4,
            invalid: 18,
        };
        assert_eq!(
            labelled(&c),
            "30 pick grasps (8 near-duplicates dropped), 200 place grasps; 4 of the 22 kept pick \
             grasps valid (18%)"
        );
    }
}
