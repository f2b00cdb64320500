//! The dynamic criterion: where the geometric check found the robot can pick and place with
//! the grasp, the trial simulated with contacts ([`crate::dynamics`]); where it cannot, the
//! robot never moves, and the trial fails where the geometric check stopped.

use anyhow::Result;
use parry3d_f64::math::Pose3;

use super::{HeldStep, Step, TrialStep, Verdict};
use crate::dynamics::{self, DynamicsSpec, PartBody, Phase, Sample};
use crate::grasp::gripper::Gripper;
use crate::robot::pick_place::PickPlaceStep;
use crate::scene::Scene;

/// The part, the hand and the trial's two scenes.
pub struct Setup<'a> {
    pub part: &'a PartBody,
    pub gripper: &'a Gripper,
    pub pick: &'a Scene,
    pub place: &'a Scene,
}

/// A trial under the dynamic criterion, and the bodies over time where it was simulated.
pub struct Judged {
    pub verdict: Verdict,
    pub samples: Vec<Sample>,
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

/// The grasp T_object_tcp judged dynamically, after its geometric verdict.
pub fn judge(
    spec: &DynamicsSpec,
    setup: &Setup,
    t_object_tcp: &Pose3,
    geometric: &Verdict,
) -> Result<Judged> {
    if !geometric.place {
        return Ok(Judged {
            verdict: geometric.clone(),
            samples: Vec::new(),
        });
    }
    let trial = dynamics::Trial {
        part: setup.part,
        t_world_object_pick: setup.pick.t_world_object,
        t_world_tcp: setup.pick.t_world_object * *t_object_tcp,
        opening: setup.gripper.opening,
        t_world_object_place: setup.place.t_world_object,
        t_world_tcp_place: setup.place.t_world_object * *t_object_tcp,
        obstacles: &setup.place.obstacles,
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
    Ok(Judged {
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
