//! The Franka hand as collision boxes, in the grasp frame.
//!
//! The grasp frame is the TCP: origin midway between the finger pads, z the approach axis
//! (pointing from the hand towards the part), y the closing axis (the fingers slide along it),
//! x = y cross z. Numbers from the hand's published geometry, in its hand frame, whose origin
//! is 0.1034 m behind the TCP along z.

use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::shape::Cuboid;
use serde::{Deserialize, Serialize};

use crate::spec::invalid::{Checked, expect};

/// Hand frame to TCP along z (m).
pub const TCP_OFFSET: f64 = 0.1034;
/// The fingers' full stroke: each slides 0 to 0.04 m.
pub const MAX_OPENING: f64 = 0.08;

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    /// How far the fingers are opened for the approach (m), at most 0.08.
    #[serde(default = "default_opening")]
    pub opening: f64,
}

fn default_opening() -> f64 {
    MAX_OPENING
}

impl Default for Gripper {
    fn default() -> Self {
        Gripper {
            opening: MAX_OPENING,
        }
    }
}

/// A box of the hand: its pose in the grasp frame and its half extents.
#[derive(Clone, Debug)]
pub struct HandBox {
    pub name: &'static str,
    pub t_grasp_box: Pose3,
    pub shape: Cuboid,
}

impl Gripper {
    pub fn validate(&self) -> Checked {
        expect(
            "opening",
            self.opening > 0.0 && self.opening <= MAX_OPENING,
            || {
                format!(
                    "impossible gripper opening {} m: the Franka hand opens from 0 to \
                     {MAX_OPENING} m",
                    self.opening
                )
            },
        )
    }

    /// The hand's collision boxes with the fingers `opening` apart.
    pub fn boxes(&self, opening: f64) -> Vec<HandBox> {
        // Extents in the hand frame: (min, max) per axis.
        let in_hand = |name, lo: [f64; 3], hi: [f64; 3]| {
            let lo = Vector::from(lo);
            let hi = Vector::from(hi);
            let centre = (lo + hi) / 2.0 - Vector::new(0.0, 0.0, TCP_OFFSET);
            HandBox {
                name,
                t_grasp_box: Pose3::from_translation(centre),
                shape: Cuboid::new((hi - lo) / 2.0),
            }
        };
        let w = opening / 2.0;
        vec![
            in_hand(
                "hand",
                [-0.0316, -0.1040, -0.0259],
                [0.0316, 0.1004, 0.0660],
            ),
            // Fingers from their joint (z = 0.0584) to the tip (0.1122), 17.5 mm wide along x,
            // 15.2 mm thick behind the pad surface.
            in_hand(
                "left finger",
                [-0.00875, w, 0.0584],
                [0.00875, w + 0.0152, 0.1122],
            ),
            in_hand(
                "right finger",
                [-0.00875, -w - 0.0152, 0.0584],
                [0.00875, -w, 0.1122],
            ),
        ]
    }

    /// The space the fingers sweep while closing from the opening onto a part `width` wide.
    pub fn closing_sweep(&self, width: f64) -> Vec<HandBox> {
        let (inner, outer) = (width / 2.0, self.opening / 2.0 + FINGER_THICKNESS);
        [("left finger closing", 1.0), ("right finger closing", -1.0)]
            .into_iter()
            .map(|(name, side)| {
                let y = side * (inner + outer) / 2.0;
                HandBox {
                    name,
                    t_grasp_box: Pose3::from_translation(Vector::new(
                        0.0,
                        y,
                        (FINGER_Z.0 + FINGER_Z.1) / 2.0 - TCP_OFFSET,
                    )),
                    shape: Cuboid::new(Vector::new(
                        FINGER_HALF_WIDTH,
                        (outer - inner) / 2.0,
                        (FINGER_Z.1 - FINGER_Z.0) / 2.0,
                    )),
                }
            })
            .collect()
    }

    /// Points on the inner face of a finger pad (grasp frame, `side` +1 for the left finger
    /// at +y), `nx` across by `nz` along its length, with the fingers `opening` apart: where
    /// the pad can first touch a part as it closes.
    pub fn pad_points(opening: f64, side: f64, nx: usize, nz: usize) -> Vec<Vector> {
        let (z0, z1) = (FINGER_Z.0 - TCP_OFFSET, FINGER_Z.1 - TCP_OFFSET);
        let along = |i: usize, n: usize| {
            if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.5
            }
        };
        (0..nx)
            .flat_map(|i| (0..nz).map(move |j| (i, j)))
            .map(|(i, j)| {
                Vector::new(
                    FINGER_HALF_WIDTH * (2.0 * along(i, nx) - 1.0),
                    side * opening / 2.0,
                    z0 + (z1 - z0) * along(j, nz),
                )
            })
            .collect()
    }
}

/// Finger extents in the hand frame: from the finger joint to the tip along z, 17.5 mm wide
/// along x, 15.2 mm thick behind the pad surface.
const FINGER_Z: (f64, f64) = (0.0584, 0.1122);

/// How far under the nearest surface the TCP can sit (m): from the fingertips, 8.8 mm past the
/// TCP, just reaching it, to the fingers' whole length in it (their base 45 mm behind the TCP).
pub const TCP_DEPTH_REACH: [f64; 2] = [TCP_OFFSET - FINGER_Z.1, TCP_OFFSET - FINGER_Z.0];
const FINGER_HALF_WIDTH: f64 = 0.00875;
pub const FINGER_THICKNESS: f64 = 0.0152;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingertips_reach_just_past_the_tcp() {
        let boxes = Gripper::default().boxes(0.08);
        let finger = &boxes[1];
        let tip = finger.t_grasp_box.translation.z + finger.shape.half_extents.z;
        assert!((tip - (0.1122 - TCP_OFFSET)).abs() < 1e-12);
        let inner = finger.t_grasp_box.translation.y - finger.shape.half_extents.y;
        assert!((inner - 0.04).abs() < 1e-12);
        // The hand body is entirely behind the TCP.
        let hand = &boxes[0];
        assert!(hand.t_grasp_box.translation.z + hand.shape.half_extents.z < -0.03);
    }

    #[test]
    fn the_closing_sweep_spans_from_the_part_to_the_open_fingers() {
        let sweep = Gripper::default().closing_sweep(0.02);
        let left = &sweep[0];
        let inner = left.t_grasp_box.translation.y - left.shape.half_extents.y;
        let outer = left.t_grasp_box.translation.y + left.shape.half_extents.y;
        assert!((inner - 0.01).abs() < 1e-12 && (outer - 0.0552).abs() < 1e-12);
        assert!(sweep[1].t_grasp_box.translation.y < 0.0);
    }

    #[test]
    fn pad_points_cover_the_inner_face_of_the_finger() {
        let points = Gripper::pad_points(0.08, -1.0, 3, 5);
        assert_eq!(points.len(), 15);
        let right = &Gripper::default().boxes(0.08)[2];
        for p in &points {
            let local = *p - right.t_grasp_box.translation;
            let h = right.shape.half_extents;
            assert!((local.y - h.y).abs() < 1e-12, "{local:?}");
            assert!(local.x.abs() <= h.x + 1e-12 && local.z.abs() <= h.z + 1e-12);
        }
    }

    #[test]
    fn an_impossible_opening_is_rejected() {
        assert!(
            Gripper { opening: 0.1 }
                .validate()
                .unwrap_err()
                .to_string()
                .contains("0 to 0.08 m")
        );
        assert!(Gripper { opening: 0.0 }.validate().is_err());
        assert!(Gripper::default().validate().is_ok());
    }
}
