//! The open hand against what the camera sees. Dex-Net's policy proposes a planar grasp for a
//! point hand: nothing stops its fingertips, 8.8 mm past the TCP, from ending in the table
//! beside a thin part, or a finger from coming down on a neighbour. Here a candidate is kept
//! only where both open fingers, at the grasp and on their way down the approach, stay in
//! front of every surface the depth image shows (the space behind an observed surface is
//! taken as occupied: the camera cannot tell it is free).

use parry3d_f64::math::Vector;
use serde::{Deserialize, Serialize};

use super::sampler::{DepthView, nearest_depth_on_jaw};
use super::{Approach, ImageGrasp, Table};
use crate::grasp::gripper::{Gripper, MAX_OPENING};
use crate::render::camera::Intrinsics;
use crate::spec::invalid::{Checked, expect, non_negative};

/// `policy.hand`: check the open fingers against the depth image.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HandSpec {
    /// How far apart the fingers are on the approach (m): in an experiment its
    /// `gripper.opening` [default: the Franka hand's 0.08].
    pub opening_m: f64,
    /// How far before the grasp the approach starts (m): the fingers sweep down the approach
    /// axis over this distance.
    pub approach_m: f64,
    /// How far in front of every observed surface the fingers must stay (m) [default: 0.002:
    /// a depth pixel sees the table 1.3 mm wide at 0.7 m, so a finger that the image puts on
    /// the surface may be a fraction of a millimetre in it; on the peg's other camera one
    /// finger 0.1 mm into the table passed a margin of 0]. Negative lets a finger reach that
    /// far behind a surface: a noisy sensor's spread.
    pub margin_m: f64,
}

impl Default for HandSpec {
    fn default() -> Self {
        HandSpec {
            opening_m: MAX_OPENING,
            approach_m: 0.10,
            margin_m: 0.002,
        }
    }
}

impl HandSpec {
    pub fn validate(&self) -> Checked {
        expect(
            "opening_m",
            self.opening_m > 0.0 && self.opening_m <= MAX_OPENING,
            || {
                format!(
                    "the Franka hand opens from 0 to {MAX_OPENING} m, got {}",
                    self.opening_m
                )
            },
        )?;
        non_negative("approach_m", self.approach_m)?;
        expect("margin_m", self.margin_m.abs() <= 0.05, || {
            format!(
                "a margin of {} m is not one a finger's check can hold: give a few millimetres \
                 (negative: how far a finger may reach behind a surface)",
                self.margin_m
            )
        })
    }
}

/// The check with what it needs of the frame: the camera, how the hand approaches, and the
/// table's upward normal in the camera frame (for the table-normal approach).
pub struct HandCheck<'a> {
    pub spec: &'a HandSpec,
    pub intrinsics: &'a Intrinsics,
    pub approach: Approach,
    pub table_up: Vector,
    /// The jaw line's length (px) that the nearest surface is taken on.
    pub width_px: f64,
}

/// Points sampled on a finger's faces, about this far apart (m): under a pixel at the
/// depths a table camera sees a part from.
const SPACING_M: f64 = 0.002;

impl HandCheck<'_> {
    /// Whether the open fingers of grasp `g`, at the grasp and over the approach, pass through
    /// no surface `view` shows.
    pub fn clear(&self, view: &DepthView, g: &ImageGrasp) -> bool {
        let table = Table {
            up: self.table_up,
            nearest_depth: nearest_depth_on_jaw(view, g, self.width_px).unwrap_or(g.depth),
        };
        let t_camera_grasp = g.t_camera_grasp(self.intrinsics, self.approach, &table);
        self.finger_points()
            .iter()
            .all(|&p| self.in_front(view, &(t_camera_grasp * p)))
    }

    /// Whether a point (camera frame) lies in front of the surface its pixel sees, or outside
    /// the image (where nothing is known against it).
    fn in_front(&self, view: &DepthView, p: &Vector) -> bool {
        if p.z <= 0.0 {
            return true;
        }
        let (u, v, _) = self.intrinsics.project(*p);
        let (x, y) = (u.round(), v.round());
        if x < 0.0 || y < 0.0 || x >= view.width as f64 || y >= view.height as f64 {
            return true;
        }
        let seen = f64::from(view.depth[y as usize * view.width + x as usize]);
        // A hole (0, or not finite) shows nothing to pass through.
        !(seen.is_finite() && seen > 0.0) || p.z <= seen - self.spec.margin_m
    }

    /// Both fingers' surfaces in the grasp frame, each finger swept back up the approach
    /// (-z) by the approach distance: their tips and their sides.
    fn finger_points(&self) -> Vec<Vector> {
        let mut points = Vec::new();
        for finger in Gripper::default().boxes(self.spec.opening_m).iter().skip(1) {
            let (c, h) = (finger.t_grasp_box.translation, finger.shape.half_extents);
            let (lo, hi) = (c - h, c + h);
            let top = lo.z - self.spec.approach_m;
            let steps = |a: f64, b: f64| ((b - a) / SPACING_M).ceil().max(1.0) as usize;
            let along = |a: f64, b: f64| {
                let n = steps(a, b);
                (0..=n).map(move |i| a + (b - a) * i as f64 / n as f64)
            };
            // The tip face, and the four sides from the tip up the swept length.
            for x in along(lo.x, hi.x) {
                for y in along(lo.y, hi.y) {
                    points.push(Vector::new(x, y, hi.z));
                }
            }
            for z in along(top, hi.z) {
                for x in along(lo.x, hi.x) {
                    points.push(Vector::new(x, lo.y, z));
                    points.push(Vector::new(x, hi.y, z));
                }
                for y in along(lo.y, hi.y) {
                    points.push(Vector::new(lo.x, y, z));
                    points.push(Vector::new(hi.x, y, z));
                }
            }
        }
        points
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::sampler::vga_view;
    use crate::render::camera::IntrinsicsSpec;

    /// A camera 0.7 m above a table, a 10 mm tall block of 30 mm under its centre.
    fn table_with_block() -> (Vec<f32>, Intrinsics) {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let mut depth = vec![0.7f32; 640 * 480];
        let half = (0.015 * k.fx / 0.69) as i64;
        for y in (k.cy as i64 - half)..(k.cy as i64 + half) {
            for x in (k.cx as i64 - half)..(k.cx as i64 + half) {
                depth[y as usize * 640 + x as usize] = 0.69;
            }
        }
        (depth, k)
    }

    fn check<'a>(spec: &'a HandSpec, k: &'a Intrinsics) -> HandCheck<'a> {
        HandCheck {
            spec,
            intrinsics: k,
            approach: Approach::OpticalAxis,
            table_up: Vector::new(0.0, 0.0, -1.0),
            width_px: 0.08 * k.fx / 0.69,
        }
    }

    #[test]
    fn fingertips_above_the_table_pass_and_in_it_do_not() {
        let (depth, k) = table_with_block();
        let view = vga_view(&depth, None);
        let spec = HandSpec::default();
        let hand = check(&spec, &k);
        // The table lies 10 mm under the block's top. The TCP 5 mm under the top puts the
        // tips 13.8 mm under it: 3.8 mm into the table.
        let deep = ImageGrasp::new(k.cx, k.cy, 0.0, 0.695);
        assert!(!hand.clear(&view, &deep));
        // The TCP 1 mm above the top: the tips 7.8 mm under it, 2.2 mm above the table.
        let shallow = ImageGrasp::new(k.cx, k.cy, 0.0, 0.689);
        assert!(hand.clear(&view, &shallow));
        // The tips 1 mm above the table: inside the 2 mm margin, refused; with no margin kept.
        let skimming = ImageGrasp::new(k.cx, k.cy, 0.0, 0.7 - 0.0088 - 0.001);
        assert!(!hand.clear(&view, &skimming));
        let bare = HandSpec {
            margin_m: 0.0,
            ..HandSpec::default()
        };
        assert!(check(&bare, &k).clear(&view, &skimming));
        // The tips 1 mm into the table: refused, unless the margin is negative by that much
        // sensor noise.
        let touching = ImageGrasp::new(k.cx, k.cy, 0.0, 0.7 - 0.0088 + 0.001);
        assert!(!check(&bare, &k).clear(&view, &touching));
        let noisy = HandSpec {
            margin_m: -0.002,
            ..HandSpec::default()
        };
        assert!(check(&noisy, &k).clear(&view, &touching));
    }

    #[test]
    fn a_finger_coming_down_on_a_neighbour_is_refused() {
        let (mut depth, k) = table_with_block();
        // A 40 mm tall neighbour where the +v finger comes down (jaw along v).
        let at = |mm: f64| (k.cy + mm * 1e-3 * k.fx / 0.66) as usize;
        for y in at(38.0)..at(60.0) {
            for x in (k.cx as usize - 20)..(k.cx as usize + 20) {
                depth[y * 640 + x] = 0.66;
            }
        }
        let view = vga_view(&depth, None);
        let spec = HandSpec::default();
        let hand = check(&spec, &k);
        let across_v = ImageGrasp::new(k.cx, k.cy, std::f64::consts::FRAC_PI_2 - 1e-9, 0.689);
        let across_u = ImageGrasp::new(k.cx, k.cy, 0.0, 0.689);
        assert!(!hand.clear(&view, &across_v));
        assert!(hand.clear(&view, &across_u));
        // Without the approach's sweep the finger's own 53.8 mm still meets the neighbour's top
        // (29 mm above the grasp); a sensor hole there shows nothing to hit.
        for y in at(38.0)..at(60.0) {
            for x in (k.cx as usize - 20)..(k.cx as usize + 20) {
                depth[y * 640 + x] = 0.0;
            }
        }
        assert!(hand.clear(&vga_view(&depth, None), &across_v));
    }
}
