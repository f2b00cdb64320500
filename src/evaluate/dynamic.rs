//! The dynamic criterion: where the geometric check found the robot can pick and place with
//! the grasp, the trial simulated with contacts ([`crate::dynamics`]); where it cannot, the
//! robot never moves, and the trial fails where the geometric check stopped.

use anyhow::Result;

use super::criterion::{Criterion, Grasp, Judge, Judgement};
use super::{Evaluator, HeldStep, Step, TrialStep, Verdict, Verdicts};
use crate::dynamics::{self, DynamicsSpec, PartBody, Phase};
use crate::robot::pick_place::PickPlaceStep;

pub struct Dynamic;

impl Judge for Dynamic {
    fn criterion(&self) -> Criterion {
        Criterion::DYNAMIC
    }

    fn applies(&self, evaluator: &Evaluator) -> bool {
        evaluator.dynamics.is_some()
    }

    fn judge(&self, grasp: &Grasp, before: &Verdicts) -> Result<Judgement> {
        let (spec, part) = grasp
            .on
            .evaluator
            .dynamics
            .expect("judged only where it applies");
        judge(spec, part, grasp, &before[&Criterion::GEOMETRIC])
    }
}

/// The step a failing phase of the protocol counts as: the close and the lift are the trial's
/// and the robot's own steps.
pub fn step(phase: Phase) -> Step {
    match phase {
        Phase::Close => Step::Trial(TrialStep::Close),
        Phase::Lift => Step::Robot(PickPlaceStep::Lift),
        Phase::Tug => Step::Held(HeldStep::Tug),
        Phase::Carry => Step::Held(HeldStep::Carry),
        Phase::Insert => Step::Held(HeldStep::Insert),
        Phase::Release => Step::Held(HeldStep::Release),
    }
}

/// The grasp judged dynamically, after its geometric verdict.
fn judge(
    spec: &DynamicsSpec,
    part: &PartBody,
    grasp: &Grasp,
    geometric: &Verdict,
) -> Result<Judgement> {
    if !geometric.place {
        return Ok(geometric.clone().into());
    }
    let (pick, place) = (grasp.on.pick, grasp.on.evaluator.place);
    let trial = dynamics::Trial {
        part,
        t_world_object_pick: pick.t_world_object,
        t_world_tcp: pick.t_world_object * *grasp.t_object_tcp,
        opening: grasp.on.evaluator.gripper.opening,
        t_world_object_place: place.t_world_object,
        t_world_tcp_place: place.t_world_object * *grasp.t_object_tcp,
        obstacles: &place.obstacles,
    };
    let outcome = dynamics::simulate(spec, &trial)?;
    let verdict = match outcome.failure {
        None => Verdict {
            pick: true,
            place: true,
            failed: None,
            cause: None,
            reason: None,
        },
        Some(f) => Verdict {
            pick: !f.phase.is_pick(),
            place: false,
            failed: Some(step(f.phase)),
            cause: Some(f.cause),
            reason: Some(f.reason),
        },
    };
    Ok(Judgement {
        verdict,
        samples: outcome.samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_phase_counts_as_a_step_on_its_side_of_the_pick() {
        for phase in [
            Phase::Close,
            Phase::Lift,
            Phase::Tug,
            Phase::Carry,
            Phase::Insert,
            Phase::Release,
        ] {
            assert_eq!(step(phase).is_pick(), phase.is_pick(), "{phase:?}");
        }
        assert_eq!(step(Phase::Close).name(), "close");
        assert_eq!(step(Phase::Insert).name(), "insert");
    }
}
