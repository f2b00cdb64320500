//! Procedural objects for a task-agnostic grasp corpus: random compounds of boxes, cylinders,
//! spheres and capsules, each primitive overlapping the one before it, scaled so that a 5 cm
//! parallel-jaw gripper can close on them (as Dex-Net 2.0 rescaled its meshes).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::solid::{Part, PoseSpec, Primitive, Solid};
use crate::spec::invalid::{Checked, expect};

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Fewest and most primitives per object.
    #[serde(default = "default_primitives")]
    pub primitives: [usize; 2],
    /// The range of the object's smallest bounding-box extent (m): what the gripper closes on.
    #[serde(default = "default_thickness")]
    pub thickness_m: [f64; 2],
    /// No object is longer than this (m).
    #[serde(default = "default_longest")]
    pub longest_m: f64,
}

fn default_primitives() -> [usize; 2] {
    [1, 4]
}
fn default_thickness() -> [f64; 2] {
    [0.015, 0.045]
}
fn default_longest() -> f64 {
    0.15
}

impl Default for ObjectSpec {
    fn default() -> Self {
        ObjectSpec {
            primitives: default_primitives(),
            thickness_m: default_thickness(),
            longest_m: default_longest(),
        }
    }
}

impl ObjectSpec {
    pub fn validate(&self) -> Checked {
        let [lo, hi] = self.primitives;
        expect("primitives", lo >= 1 && lo <= hi, || {
            format!(
                "must be [fewest, most] with 1 <= fewest <= most, not {:?}",
                self.primitives
            )
        })?;
        let [t0, t1] = self.thickness_m;
        expect(
            "thickness_m",
            t0 > 0.0 && t0 <= t1 && t1 < self.longest_m,
            || "must be a range of positive lengths below longest_m".to_string(),
        )
    }
}

/// One random object's parts, in an object frame with its centre near the origin.
pub fn random_parts(spec: &ObjectSpec, rng: &mut ChaCha8Rng) -> Vec<Part> {
    let count = rng.random_range(spec.primitives[0]..=spec.primitives[1]);
    let mut parts: Vec<Part> = Vec::with_capacity(count);
    let mut anchor = [0.0f64; 3];
    for _ in 0..count {
        let size = |rng: &mut ChaCha8Rng| rng.random_range(0.5..1.5);
        let shape = match rng.random_range(0..4) {
            0 => Primitive::Box {
                size: [size(rng), size(rng), size(rng)],
            },
            1 => Primitive::Cylinder {
                radius: size(rng) / 2.0,
                height: size(rng) * 1.5,
            },
            2 => Primitive::Sphere {
                radius: size(rng) / 2.0,
            },
            _ => Primitive::Capsule {
                radius: size(rng) / 3.0,
                height: size(rng) * 1.5,
            },
        };
        // Each primitive's centre lies within half a unit of the previous one's: they overlap,
        // so the object is one piece.
        let position = anchor.map(|a| a + rng.random_range(-0.5..0.5));
        let rpy_deg = [0; 3].map(|_| rng.random_range(0.0..360.0));
        anchor = position;
        parts.push(Part {
            shape,
            pose: PoseSpec { position, rpy_deg },
        });
    }
    let unit = Solid::new(&parts).expect("positive sizes make a valid solid");
    let (lo, hi) = unit.aabb();
    let mut extents = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z];
    extents.sort_by(f64::total_cmp);
    let centre = (lo + hi) / 2.0;
    let thickness = rng.random_range(spec.thickness_m[0]..=spec.thickness_m[1]);
    let scale = (thickness / extents[0]).min(spec.longest_m / extents[2]);
    parts
        .into_iter()
        .map(|p| Part {
            shape: scaled(&p.shape, scale),
            pose: PoseSpec {
                position: [
                    (p.pose.position[0] - centre.x) * scale,
                    (p.pose.position[1] - centre.y) * scale,
                    (p.pose.position[2] - centre.z) * scale,
                ],
                rpy_deg: p.pose.rpy_deg,
            },
        })
        .collect()
}

fn scaled(shape: &Primitive, s: f64) -> Primitive {
    match shape {
        Primitive::Box { size } => Primitive::Box {
            size: size.map(|x| x * s),
        },
        Primitive::Cylinder { radius, height } => Primitive::Cylinder {
            radius: radius * s,
            height: height * s,
        },
        Primitive::Sphere { radius } => Primitive::Sphere { radius: radius * s },
        Primitive::Capsule { radius, height } => Primitive::Capsule {
            radius: radius * s,
            height: height * s,
        },
    }
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Vector;
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn objects_are_valid_solids_a_gripper_can_close_on() {
        let spec = ObjectSpec::default();
        for seed in 0..10 {
            let parts = random_parts(&spec, &mut ChaCha8Rng::seed_from_u64(seed));
            assert!((1..=4).contains(&parts.len()));
            let solid = Solid::new(&parts).unwrap();
            let (lo, hi) = solid.aabb();
            let mut e = [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z];
            e.sort_by(f64::total_cmp);
            assert!(e[0] <= 0.045 + 1e-9 && e[2] <= 0.15 + 1e-9, "{e:?}");
            let m = solid.mass_properties();
            assert!(m.volume > 0.0 && m.com.length() < 0.1, "{m:?}");
            // Closed: every edge of the surface is shared by an even number of triangles
            // (two per primitive surface it lies on).
            let key = |p: Vector| [p.x, p.y, p.z].map(|c| (c * 1e7).round() as i64);
            let mut edges = std::collections::HashMap::new();
            for t in solid.surface_triangles(&parry3d_f64::math::Pose3::identity()) {
                for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                    let (a, b) = (key(a), key(b));
                    *edges
                        .entry(if a < b { (a, b) } else { (b, a) })
                        .or_insert(0) += 1;
                }
            }
            assert!(
                edges.values().all(|n| n % 2 == 0),
                "seed {seed}: an open surface"
            );
        }
        let a = random_parts(&spec, &mut ChaCha8Rng::seed_from_u64(3));
        let b = random_parts(&spec, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(a, b);
    }
}
