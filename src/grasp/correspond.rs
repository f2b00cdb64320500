//! Which pick grasps also work for the place: grasps compared in the object frame.
//!
//! Two grasps correspond when their centres are within a distance and their orientations
//! within an angle. A parallel jaw turned half a turn about its approach axis is the same
//! grasp (the fingers swap), so that turn is free.

use std::f64::consts::PI;

use parry3d_f64::math::{Pose3, Rot3};
use serde::{Deserialize, Serialize};

use crate::spec::invalid::{Checked, expect, positive};

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerance {
    pub position_m: f64,
    pub angle_deg: f64,
}

impl Tolerance {
    pub fn validate(&self) -> Checked {
        positive("position_m", self.position_m)?;
        expect(
            "angle_deg",
            self.angle_deg > 0.0 && self.angle_deg <= 180.0,
            || format!("must be in (0, 180] degrees, got {}", self.angle_deg),
        )
    }
}

impl Default for Tolerance {
    /// The paper's thresholds.
    fn default() -> Self {
        Tolerance {
            position_m: 0.005,
            angle_deg: 10.0,
        }
    }
}

/// The rotation angle (rad) between two grasp orientations, modulo the jaw's symmetry.
pub fn grasp_angle(a: Rot3, b: Rot3) -> f64 {
    let flipped = b * Rot3::from_rotation_z(PI);
    a.angle_between(b).min(a.angle_between(flipped))
}

pub fn same_grasp(a: &Pose3, b: &Pose3, tol: &Tolerance) -> bool {
    (a.translation - b.translation).length() <= tol.position_m
        && grasp_angle(a.rotation, b.rotation) <= tol.angle_deg.to_radians()
}

/// Indices of the grasps to keep, best first in, best first out: each grasp is dropped when
/// it corresponds to one already kept.
pub fn dedupe(t_object_grasps: &[Pose3], tol: &Tolerance) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, g) in t_object_grasps.iter().enumerate() {
        if !kept
            .iter()
            .any(|&k| same_grasp(&t_object_grasps[k], g, tol))
        {
            kept.push(i);
        }
    }
    kept
}

/// For each pick grasp: whether some place grasp corresponds to it.
pub fn label(picks: &[Pose3], places: &[Pose3], tol: &Tolerance) -> Vec<bool> {
    picks
        .iter()
        .map(|p| places.iter().any(|q| same_grasp(p, q, tol)))
        .collect()
}

/// A pick grasp and the place grasp nearest to it, and how far apart they are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    pub pick: usize,
    pub place: usize,
    pub distance_m: f64,
    pub angle_deg: f64,
}

impl Nearest {
    /// Distance in units of the tolerance: a pair corresponds when both parts are within 1.
    fn excess(&self, tol: &Tolerance) -> f64 {
        (self.distance_m / tol.position_m).max(self.angle_deg / tol.angle_deg)
    }
}

/// For each pick grasp its nearest place grasp (by the larger of the two distances in units of
/// the tolerance), nearest pairs first; empty without place grasps.
pub fn nearest_pairs(picks: &[Pose3], places: &[Pose3], tol: &Tolerance) -> Vec<Nearest> {
    let mut pairs: Vec<Nearest> = picks
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            places
                .iter()
                .enumerate()
                .map(|(j, q)| Nearest {
                    pick: i,
                    place: j,
                    distance_m: (p.translation - q.translation).length(),
                    angle_deg: grasp_angle(p.rotation, q.rotation).to_degrees(),
                })
                .min_by(|a, b| a.excess(tol).total_cmp(&b.excess(tol)))
        })
        .collect();
    pairs.sort_by(|a, b| a.excess(tol).total_cmp(&b.excess(tol)));
    pairs
}

/// How near the two sets come on each measure alone: the least distance of any pick grasp to
/// any place grasp, and the least angle between a pair within the position tolerance (none
/// when no pair is). Whether more grasps can help depends on which of the two misses.
pub fn closest_apart(picks: &[Pose3], places: &[Pose3], tol: &Tolerance) -> (f64, Option<f64>) {
    let mut distance = f64::INFINITY;
    let mut angle: Option<f64> = None;
    for p in picks {
        for q in places {
            let d = (p.translation - q.translation).length();
            distance = distance.min(d);
            if d <= tol.position_m {
                let a = grasp_angle(p.rotation, q.rotation).to_degrees();
                angle = Some(angle.map_or(a, |best| best.min(a)));
            }
        }
    }
    (distance, angle)
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Vector;

    use super::*;

    fn pose(x: f64, yaw_deg: f64) -> Pose3 {
        Pose3::from_parts(
            Vector::new(x, 0.0, 0.0),
            Rot3::from_rotation_x(0.3) * Rot3::from_rotation_z(yaw_deg.to_radians()),
        )
    }

    #[test]
    fn closest_apart_measures_position_and_angle_each_alone() {
        let tol = Tolerance::default();
        let picks = [pose(0.0, 0.0)];
        let (d, a) = closest_apart(&picks, &[pose(0.003, 40.0), pose(0.02, 1.0)], &tol);
        assert!((d - 0.003).abs() < 1e-9, "{d}");
        assert!((a.unwrap() - 40.0).abs() < 1e-6, "{a:?}");
        let (d, a) = closest_apart(&picks, &[pose(0.02, 0.0)], &tol);
        assert!((d - 0.02).abs() < 1e-9 && a.is_none());
    }

    #[test]
    fn correspondence_honours_both_thresholds() {
        let tol = Tolerance::default();
        assert!(same_grasp(&pose(0.0, 0.0), &pose(0.004, 9.0), &tol));
        assert!(!same_grasp(&pose(0.0, 0.0), &pose(0.006, 0.0), &tol));
        assert!(!same_grasp(&pose(0.0, 0.0), &pose(0.0, 11.0), &tol));
    }

    #[test]
    fn correspondence_is_symmetric_under_the_half_turn_about_the_approach_axis() {
        let tol = Tolerance::default();
        let a = pose(0.0, 0.0);
        let flipped = pose(0.001, 180.0 + 5.0);
        assert!(same_grasp(&a, &flipped, &tol));
        assert!(same_grasp(&flipped, &a, &tol));
        // A quarter turn is a different grasp.
        assert!(!same_grasp(&a, &pose(0.0, 90.0), &tol));
        // A half turn about another axis is too.
        let other = Pose3::from_parts(a.translation, a.rotation * Rot3::from_rotation_x(PI));
        assert!(!same_grasp(&a, &other, &tol));
    }

    #[test]
    fn dedupe_keeps_the_first_of_each_cluster_and_label_finds_matches() {
        let tol = Tolerance::default();
        let picks = [
            pose(0.0, 0.0),
            pose(0.001, 2.0),
            pose(0.02, 0.0),
            pose(0.0201, 180.0),
        ];
        assert_eq!(dedupe(&picks, &tol), [0, 2]);
        let places = [pose(0.0205, 3.0)];
        assert_eq!(label(&[picks[0], picks[2]], &places, &tol), [false, true]);
    }

    #[test]
    fn nearest_pairs_come_nearest_first_in_units_of_the_tolerance() {
        let tol = Tolerance::default();
        let picks = [pose(0.0, 0.0), pose(0.1, 0.0)];
        let places = [pose(0.03, 0.0), pose(0.1, 40.0)];
        let pairs = nearest_pairs(&picks, &places, &tol);
        // 40 degrees is 4 tolerances, 3 cm is 6.
        assert_eq!((pairs[0].pick, pairs[0].place), (1, 1));
        assert!((pairs[0].angle_deg - 40.0).abs() < 1e-9 && pairs[0].distance_m < 1e-12);
        assert_eq!((pairs[1].pick, pairs[1].place), (0, 0));
        assert!((pairs[1].distance_m - 0.03).abs() < 1e-12);
        assert!(nearest_pairs(&picks, &[], &tol).is_empty());
    }
}
