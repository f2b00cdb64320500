//! Where a hand brought straight down onto the part as it lies closes on it, by how deep the
//! TCP sits under the part's top: the quantity a planar policy's depth offsets set.
//!
//! A planar policy proposes a jaw line in the image and puts the TCP a sampled offset under
//! the nearest surface on that line. Whether any such offset can hold a given part is a
//! property of the part's shape (a box's side is vertical at every depth, a cylinder's only at
//! its equator), so a range written for one part can miss another entirely. This probe answers
//! it before anything is rendered: jaw lines over the part's footprint, seen from straight
//! above, each closed at a depth by the same [`Sampler::close`] the physical criterion uses.

use std::collections::BTreeMap;

use parry3d_f64::math::{Mat3, Pose3, Rot3, Vector};

use super::sampler::Sampler;
use crate::scene::Solid;
use crate::scene::solid::bounds;

/// Jaw-line centres per side of the footprint's grid and jaw directions per half turn: 5 x 5 x
/// 8 lines, enough to meet a part's graspable sections without making `check` slow.
const GRID: usize = 5;
const DIRECTIONS: usize = 8;
/// Points along a jaw line whose highest surface sets its top.
const LINE_POINTS: usize = 16;

/// One jaw line: its centre on the part's top (world) and its horizontal direction.
#[derive(Clone, Copy, Debug)]
struct JawLine {
    top: Vector,
    direction: Vector,
}

/// Straight-down grasps on a part lying at `t_world_object`, closed by a sampler on that scene.
pub struct TopDown<'a> {
    sampler: &'a Sampler<'a>,
    t_world_object: Pose3,
    lines: Vec<JawLine>,
}

impl<'a> TopDown<'a> {
    /// Jaw lines `jaw_length` long (the policy's widest grasp) over the part's footprint, each
    /// with the highest point of the part under it; lines that see no part are left out.
    pub fn new(
        sampler: &'a Sampler<'a>,
        solid: &Solid,
        t_world_object: Pose3,
        jaw_length: f64,
    ) -> Self {
        let (lo, hi) = world_bounds(solid, &t_world_object);
        let above = hi.z + 0.1;
        let top_at = |x: f64, y: f64| {
            solid
                .cast_ray(
                    t_world_object.inverse_transform_point(Vector::new(x, y, above)),
                    t_world_object.rotation.inverse() * -Vector::Z,
                    above - lo.z + 0.1,
                )
                .map(|(t, _)| above - t)
        };
        let mut lines = Vec::new();
        for i in 0..GRID {
            for j in 0..GRID {
                let f = |k: usize| (k as f64 + 0.5) / GRID as f64;
                let (x, y) = (lo.x + f(i) * (hi.x - lo.x), lo.y + f(j) * (hi.y - lo.y));
                for d in 0..DIRECTIONS {
                    let a = std::f64::consts::PI * d as f64 / DIRECTIONS as f64;
                    let direction = Vector::new(a.cos(), a.sin(), 0.0);
                    let top = (0..LINE_POINTS)
                        .filter_map(|s| {
                            let t = (s as f64 / (LINE_POINTS - 1) as f64 - 0.5) * jaw_length;
                            top_at(x + t * direction.x, y + t * direction.y)
                        })
                        .reduce(f64::max);
                    if let Some(z) = top {
                        lines.push(JawLine {
                            top: Vector::new(x, y, z),
                            direction,
                        });
                    }
                }
            }
        }
        TopDown {
            sampler,
            t_world_object,
            lines,
        }
    }

    /// T_object_tcp for `line` with the TCP `depth` under its top: z (the approach) down, y
    /// the jaw axis, as the table-normal approach executes a planar grasp.
    fn grasp(&self, line: &JawLine, depth: f64) -> Pose3 {
        let z = -Vector::Z;
        let y = line.direction;
        let t_world_tcp = Pose3::from_parts(
            line.top + z * depth,
            Rot3::from_mat3(&Mat3::from_cols(y.cross(z), y, z)),
        );
        self.t_world_object.inverse() * t_world_tcp
    }

    /// Whether some jaw line closes on the part with its TCP `depth` (m) under its top; where
    /// none does, how many fail for each cause (`CloseFailure::cause`).
    pub fn closes_at(&self, depth: f64) -> Result<(), BTreeMap<String, usize>> {
        let mut causes = BTreeMap::new();
        for line in &self.lines {
            match self.sampler.close(&self.grasp(line, depth)) {
                Ok(_) => return Ok(()),
                Err(e) => *causes.entry(e.cause()).or_default() += 1,
            }
        }
        Err(causes)
    }
}

/// The part's bounding box in the world, from its hull.
fn world_bounds(solid: &Solid, t_world_object: &Pose3) -> (Vector, Vector) {
    let hull: Vec<Vector> = solid
        .hull_points()
        .iter()
        .map(|p| t_world_object.transform_point(*p))
        .collect();
    bounds(&hull)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::gripper::Gripper;
    use crate::grasp::sampler::SamplerConfig;
    use crate::scene::{Part, PoseSpec, Primitive, Scene};

    /// The closing at each depth of a one-primitive part turned by `rpy_deg`, its centre
    /// `height` above the table.
    fn probe(shape: Primitive, rpy_deg: [f64; 3], height: f64, depths: &[f64]) -> Vec<bool> {
        let pose = PoseSpec {
            position: [0.0; 3],
            rpy_deg,
        };
        let solid = Solid::new(&[Part { shape, pose }]).unwrap();
        let t_world_object = Pose3::from_translation(Vector::new(0.5, 0.0, height));
        let scene = Scene::new("pick", t_world_object, &[]).unwrap();
        let gripper = Gripper::default();
        let config = SamplerConfig {
            friction: 0.5,
            ..SamplerConfig::default()
        };
        let com = solid.mass_properties().com;
        let sampler = Sampler::new(&solid, com, &scene, &gripper, &config);
        let top_down = TopDown::new(&sampler, &solid, t_world_object, 0.05);
        depths
            .iter()
            .map(|d| top_down.closes_at(*d).is_ok())
            .collect()
    }

    #[test]
    fn a_box_closes_just_under_its_top_and_a_lying_cylinder_only_near_its_equator() {
        let cube = Primitive::Box {
            size: [0.03, 0.03, 0.03],
        };
        assert_eq!(probe(cube, [0.0; 3], 0.015, &[0.001, 0.015]), [true, true]);
        // 40 mm across and longer than the hand opens, its axis along x: its side faces up
        // beyond the friction cone (0.5: 27 deg) down to 0.55 r = 11 mm under its top.
        let cylinder = Primitive::Cylinder {
            radius: 0.02,
            height: 0.1,
        };
        let depths = [0.001, 0.008, 0.014, 0.019];
        assert_eq!(
            probe(cylinder, [0.0, 90.0, 0.0], 0.02, &depths),
            [false, false, true, true]
        );
    }
}
