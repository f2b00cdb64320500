//! The robot check's two criteria: the **geometric**, the paper's (MoveIt Task Constructor on
//! geometry alone: the pick-and-place check with the part attached where the pads stop, the
//! hand allowed to touch the part at the grasp; no holding test), and the **physical**: the
//! same after the hand, closed at the grasp, holds the part (its approach clear of the part and
//! the table, both pads on the part, force closure at the friction).

use anyhow::Result;

use super::criterion::{Criterion, Grasp, Judge, Judgement};
use super::{Step, Verdict, Verdicts};

pub struct Geometric;

impl Judge for Geometric {
    fn criterion(&self) -> Criterion {
        Criterion::GEOMETRIC
    }

    fn judge(&self, grasp: &Grasp, _: &Verdicts) -> Result<Judgement> {
        Ok(Verdict::of(grasp.outcome).into())
    }
}

pub struct Physical;

impl Judge for Physical {
    fn criterion(&self) -> Criterion {
        Criterion::PHYSICAL
    }

    fn judge(&self, grasp: &Grasp, _: &Verdicts) -> Result<Judgement> {
        Ok(match grasp.on.sampler.close(grasp.t_object_tcp) {
            // Held: the pads stop where `jaw_width` found them, so the robot check is the same.
            Ok(_) => Verdict::of(grasp.outcome),
            Err(failure) => Verdict::failed(Step::CLOSE, failure.cause(), failure.to_string()),
        }
        .into())
    }
}
