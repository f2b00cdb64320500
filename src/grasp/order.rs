//! What the assembly order takes away: the same pick grasps labelled against the place scene
//! (the fixture and the parts placed before) and against the part alone in its assembled pose
//! (the paper's GraspIt! setup, where nothing but the part is modelled).

use serde::{Deserialize, Serialize};

use super::record::{GraspRecord, Labels};
use crate::stats::Rate;

/// Two labellings of one set of pick grasps compared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderCost {
    /// Pick grasps labelled (near-duplicates dropped), the same in both.
    pub pick_grasps: usize,
    pub place_grasps_alone: usize,
    pub place_grasps_in_scene: usize,
    pub valid_alone: usize,
    pub valid_in_scene: usize,
    /// Of the grasps valid with the part alone, the share the scene takes away: the labels
    /// that modelling the part in isolation gets wrong at the place.
    pub taken_away: Rate,
    /// Valid in the scene, not alone: place grasps sampled elsewhere, never a geometric gain
    /// (the scene only adds bodies), so a measure of sampling noise.
    pub valid_only_in_scene: usize,
}

/// Compares `in_scene` and `alone`, two labellings of the same pick grasps.
pub fn order_cost(in_scene: &Labels, alone: &Labels) -> OrderCost {
    let valid_in = |labels: &Labels, g: &GraspRecord| labels.valid.contains(g);
    let lost = alone
        .valid
        .iter()
        .filter(|g| !valid_in(in_scene, g))
        .count();
    let gained = in_scene
        .valid
        .iter()
        .filter(|g| !valid_in(alone, g))
        .count();
    OrderCost {
        pick_grasps: alone.valid.len() + alone.invalid.len(),
        place_grasps_alone: alone.counts.place_sampled,
        place_grasps_in_scene: in_scene.counts.place_sampled,
        valid_alone: alone.valid.len(),
        valid_in_scene: in_scene.valid.len(),
        taken_away: Rate::new(lost, alone.valid.len()),
        valid_only_in_scene: gained,
    }
}

impl OrderCost {
    /// The comparison as a sentence.
    pub fn sentence(&self) -> String {
        let t = &self.taken_away;
        format!(
            "of {} pick grasps, {} are valid with the part alone ({} place grasps) and {} in the \
             place scene ({} place grasps): the scene takes away {} of the {} ({:.0}%, 95% \
             [{:.0}%, {:.0}%]); {} valid only in the scene (a matching place grasp sampled in one \
             scene and not the other: nothing the scene adds makes a grasp valid)",
            self.pick_grasps,
            self.valid_alone,
            self.place_grasps_alone,
            self.valid_in_scene,
            self.place_grasps_in_scene,
            t.successes,
            t.trials,
            100.0 * t.rate,
            100.0 * t.ci95[0],
            100.0 * t.ci95[1],
            self.valid_only_in_scene
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::record::{LabelCounts, PoseRecord};

    fn grasp(rank: usize) -> GraspRecord {
        GraspRecord {
            pose: PoseRecord {
                position: [rank as f64 * 0.01, 0.0, 0.0],
                quaternion_xyzw: [0.0, 0.0, 0.0, 1.0],
            },
            width: 0.02,
            force_closure: true,
            quality: 0.5,
            robust_quality: 0.5,
            rank,
            run: 0,
        }
    }

    fn labels(valid: &[usize], invalid: &[usize], places: usize) -> Labels {
        Labels {
            valid: valid.iter().map(|&r| grasp(r)).collect(),
            invalid: invalid.iter().map(|&r| grasp(r)).collect(),
            counts: LabelCounts {
                pick_sampled: valid.len() + invalid.len(),
                pick_duplicates_dropped: 0,
                place_sampled: places,
                valid: valid.len(),
                invalid: invalid.len(),
            },
            resting: None,
        }
    }

    #[test]
    fn the_scene_takes_away_what_is_valid_alone_and_not_among_the_earlier_parts() {
        let alone = labels(&[1, 2, 3, 4], &[5], 200);
        let scene = labels(&[2, 4, 5], &[1, 3], 120);
        let c = order_cost(&scene, &alone);
        assert_eq!((c.pick_grasps, c.valid_alone, c.valid_in_scene), (5, 4, 3));
        assert_eq!((c.taken_away.successes, c.taken_away.trials), (2, 4));
        assert_eq!(c.valid_only_in_scene, 1);
        assert!(c.taken_away.ci95[0] < 0.5 && 0.5 < c.taken_away.ci95[1]);
        assert!(
            c.sentence().contains("takes away 2 of the 4 (50%"),
            "{}",
            c.sentence()
        );
    }
}
