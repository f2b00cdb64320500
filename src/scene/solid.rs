//! A rigid part as a union of posed primitives, in its object frame.
//!
//! Primitives may overlap (the paper's peg is a thin box partly inside a thick one), so mass
//! properties are integrated over the union, never summed per primitive: exactly for polyhedral
//! parts, and for curved ones on polyhedra with `HULL_SEGMENTS` sides.

use anyhow::{Result, bail};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, SharedShape};
use serde::{Deserialize, Serialize};

use super::mesh::{TriangleMesh, volume_and_centroid};
use super::polyhedron::{Polyhedron, union_volume_and_centroid};
use crate::spec::invalid::{Checked, MAX_LENGTH_M, lengths};

/// A primitive centred at its own origin; cylinders and capsules have their axis along z.
/// Checked when read, so a degenerate size is reported at its line in the experiment file.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(
    rename_all = "snake_case",
    deny_unknown_fields,
    try_from = "UncheckedPrimitive"
)]
pub enum Primitive {
    /// Edge lengths along x, y, z (m).
    Box {
        size: [f64; 3],
    },
    Cylinder {
        radius: f64,
        height: f64,
    },
    Sphere {
        radius: f64,
    },
    /// `height` is the length of the axis segment between the two hemisphere centres.
    Capsule {
        radius: f64,
        height: f64,
    },
}

/// A primitive as written, before its sizes are checked (the schema `orchestrate schema`
/// prints): centred at the part frame's point its `pose` gives, cylinders and capsules along z.
#[derive(Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum UncheckedPrimitive {
    /// Edge lengths along x, y, z (m).
    Box {
        size: [f64; 3],
    },
    /// Radius and height along z (m), centred.
    Cylinder {
        radius: f64,
        height: f64,
    },
    Sphere {
        radius: f64,
    },
    /// `height` is the length of the axis segment between the two hemisphere centres (m).
    Capsule {
        radius: f64,
        height: f64,
    },
}

impl TryFrom<UncheckedPrimitive> for Primitive {
    type Error = anyhow::Error;
    fn try_from(u: UncheckedPrimitive) -> Result<Primitive> {
        let p = match u {
            UncheckedPrimitive::Box { size } => Primitive::Box { size },
            UncheckedPrimitive::Cylinder { radius, height } => {
                Primitive::Cylinder { radius, height }
            }
            UncheckedPrimitive::Sphere { radius } => Primitive::Sphere { radius },
            UncheckedPrimitive::Capsule { radius, height } => Primitive::Capsule { radius, height },
        };
        p.validate()?;
        Ok(p)
    }
}

/// A pose as written in experiment files: position (m) and roll, pitch, yaw (degrees, applied
/// about fixed x, then y, then z).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    #[serde(default)]
    pub position: [f64; 3],
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl PoseSpec {
    /// The position within a scene's reach; any angle is a rotation.
    pub fn validate(&self) -> Checked {
        lengths("position", &self.position)
    }

    /// The pose as written: its position, and its rotation as roll, pitch, yaw (degrees).
    pub fn from_pose(pose: &Pose3) -> PoseSpec {
        let (yaw, pitch, roll) = pose.rotation.to_euler(parry3d_f64::glamx::EulerRot::ZYX);
        PoseSpec {
            position: pose.translation.to_array(),
            rpy_deg: [roll, pitch, yaw].map(f64::to_degrees),
        }
    }

    pub fn to_pose(&self) -> Pose3 {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        let rotation =
            Rot3::from_rotation_z(y) * Rot3::from_rotation_y(p) * Rot3::from_rotation_x(r);
        Pose3::from_parts(Vector::from(self.position), rotation)
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Part {
    pub shape: Primitive,
    /// T_object_part.
    #[serde(default)]
    pub pose: PoseSpec,
}

impl Primitive {
    /// Rejects sizes that are not positive and finite, naming the offending value.
    pub fn validate(&self) -> Result<()> {
        let dims: Vec<(&str, f64)> = match self {
            Primitive::Box { size } => vec![
                ("size x", size[0]),
                ("size y", size[1]),
                ("size z", size[2]),
            ],
            Primitive::Cylinder { radius, height } | Primitive::Capsule { radius, height } => {
                vec![("radius", *radius), ("height", *height)]
            }
            Primitive::Sphere { radius } => vec![("radius", *radius)],
        };
        for (name, value) in dims {
            if !(value.is_finite() && value > 0.0 && value <= MAX_LENGTH_M) {
                bail!(
                    "degenerate {}: {name} is {value}, expected a positive length in metres, at \
                     most {MAX_LENGTH_M}",
                    self.name()
                );
            }
        }
        Ok(())
    }

    pub fn name(&self) -> &'static str {
        match self {
            Primitive::Box { .. } => "box",
            Primitive::Cylinder { .. } => "cylinder",
            Primitive::Sphere { .. } => "sphere",
            Primitive::Capsule { .. } => "capsule",
        }
    }

    /// The primitive as a parry shape, with the pose of that shape in the primitive's frame
    /// (parry's cylinders and capsules stand along y, ours along z).
    fn parry_shape(&self) -> (SharedShape, Pose3) {
        let z_up = Pose3::from_parts(
            Vector::ZERO,
            Rot3::from_rotation_x(std::f64::consts::FRAC_PI_2),
        );
        match *self {
            Primitive::Box { size } => (
                SharedShape::new(Cuboid::new(Vector::from(size) / 2.0)),
                Pose3::IDENTITY,
            ),
            Primitive::Sphere { radius } => (SharedShape::new(Ball::new(radius)), Pose3::IDENTITY),
            Primitive::Cylinder { radius, height } => {
                (SharedShape::new(Cylinder::new(height / 2.0, radius)), z_up)
            }
            Primitive::Capsule { radius, height } => {
                (SharedShape::new(Capsule::new_y(height / 2.0, radius)), z_up)
            }
        }
    }

    /// The surface as triangles in the primitive's frame (curved ones with `segments` sides).
    fn surface(&self, segments: u32) -> Vec<[Vector; 3]> {
        let (_, t_part_shape) = self.parry_shape();
        let (vertices, triangles) = match *self {
            Primitive::Box { size } => Cuboid::new(Vector::from(size) / 2.0).to_trimesh(),
            Primitive::Sphere { radius } => Ball::new(radius).to_trimesh(segments, segments / 2),
            Primitive::Cylinder { radius, height } => {
                Cylinder::new(height / 2.0, radius).to_trimesh(segments)
            }
            Primitive::Capsule { radius, height } => {
                Capsule::new_y(height / 2.0, radius).to_trimesh(segments, segments / 2)
            }
        };
        triangles
            .iter()
            .map(|t| t.map(|i| t_part_shape.transform_point(vertices[i as usize])))
            .collect()
    }

    /// Points on the surface whose convex hull is the primitive's (exactly for boxes, as a
    /// polyhedron with `segments` sides around curved surfaces otherwise).
    fn hull_points(&self, segments: usize) -> Vec<Vector> {
        let ring = |radius: f64, z: f64| {
            (0..segments).map(move |k| {
                let t = std::f64::consts::TAU * k as f64 / segments as f64;
                Vector::new(radius * t.cos(), radius * t.sin(), z)
            })
        };
        // Latitude rings of a sphere of `radius` centred at z = `centre`, from `from` to `to`
        // (polar angles), poles included.
        let cap = |radius: f64, centre: f64, from: usize, to: usize| {
            let rings = segments / 2;
            (from..=to).flat_map(move |i| {
                let phi = std::f64::consts::PI * i as f64 / rings as f64;
                let (s, c) = phi.sin_cos();
                let points: Vec<Vector> = if s.abs() < 1e-12 {
                    vec![Vector::new(0.0, 0.0, centre + radius * c)]
                } else {
                    ring(radius * s, centre + radius * c).collect()
                };
                points
            })
        };
        match *self {
            Primitive::Box { size } => {
                let h = Vector::from(size) / 2.0;
                (0..8)
                    .map(|i| {
                        Vector::new(
                            if i & 1 == 0 { -h.x } else { h.x },
                            if i & 2 == 0 { -h.y } else { h.y },
                            if i & 4 == 0 { -h.z } else { h.z },
                        )
                    })
                    .collect()
            }
            Primitive::Cylinder { radius, height } => ring(radius, -height / 2.0)
                .chain(ring(radius, height / 2.0))
                .collect(),
            Primitive::Sphere { radius } => cap(radius, 0.0, 0, segments / 2).collect(),
            Primitive::Capsule { radius, height } => {
                let rings = segments / 2;
                cap(radius, height / 2.0, 0, rings / 2)
                    .chain(cap(radius, -height / 2.0, rings / 2, rings))
                    .collect()
            }
        }
    }
}

/// Volume and centre of mass at uniform density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    pub volume: f64,
    /// In the object frame.
    pub com: Vector,
}

/// A rigid part in its object frame: a union of posed primitives, or a closed triangle mesh.
#[derive(Clone, Debug)]
pub struct Solid {
    /// Each part as a parry shape with T_object_shape, for ray casts and collision tests.
    shapes: Vec<(Pose3, SharedShape)>,
    mass: MassProperties,
    /// Points whose convex hull is the part's.
    hull_points: Vec<Vector>,
    aabb: (Vector, Vector),
    /// The surface as triangles (each primitive's whole surface, for a union), for rendering.
    surface: Vec<[Vector; 3]>,
}

/// Sides of the polyhedra that stand in for curved surfaces in convex hulls.
const HULL_SEGMENTS: usize = 32;

impl Solid {
    pub fn new(parts: &[Part]) -> Result<Solid> {
        if parts.is_empty() {
            bail!("a part needs at least one primitive");
        }
        for (i, part) in parts.iter().enumerate() {
            part.shape
                .validate()
                .map_err(|e| anyhow::anyhow!("part {i}: {e}"))?;
        }
        let per_part: Vec<Vec<Vector>> = parts
            .iter()
            .map(|p| {
                let pose = p.pose.to_pose();
                p.shape
                    .hull_points(HULL_SEGMENTS)
                    .into_iter()
                    .map(|q| pose.transform_point(q))
                    .collect()
            })
            .collect();
        let polyhedra: Vec<Polyhedron> = per_part
            .iter()
            .map(|points| Polyhedron::hull(points).expect("a validated primitive spans a volume"))
            .collect();
        let (volume, com) = union_volume_and_centroid(&polyhedra);
        let shapes = parts
            .iter()
            .map(|p| {
                let (parry, t_part_shape) = p.shape.parry_shape();
                (p.pose.to_pose() * t_part_shape, parry)
            })
            .collect();
        let hull_points: Vec<Vector> = per_part.into_iter().flatten().collect();
        let surface = parts
            .iter()
            .flat_map(|p| {
                let pose = p.pose.to_pose();
                p.shape
                    .surface(HULL_SEGMENTS as u32)
                    .into_iter()
                    .map(move |t| t.map(|q| pose.transform_point(q)))
            })
            .collect();
        Ok(Solid {
            shapes,
            mass: MassProperties { volume, com },
            aabb: bounds(&hull_points),
            hull_points,
            surface,
        })
    }

    /// A part from a closed mesh (see [`super::mesh::load`]), wound outward.
    pub fn from_mesh(mesh: TriangleMesh) -> Result<Solid> {
        let (volume, com) = volume_and_centroid(&mesh);
        let aabb = bounds(&mesh.vertices);
        let hull_points = mesh.vertices.clone();
        let surface = mesh
            .triangles
            .iter()
            .map(|t| t.map(|i| mesh.vertices[i as usize]))
            .collect();
        let shape = SharedShape::trimesh(mesh.vertices, mesh.triangles)
            .map_err(|e| anyhow::anyhow!("cannot build a collision mesh: {e:?}"))?;
        Ok(Solid {
            shapes: vec![(Pose3::IDENTITY, shape)],
            mass: MassProperties { volume, com },
            hull_points,
            aabb,
            surface,
        })
    }

    /// The axis-aligned bounding box in the object frame, as (min, max).
    pub fn aabb(&self) -> (Vector, Vector) {
        self.aabb
    }

    /// Volume and centre of mass at uniform density (a union counts overlaps once).
    pub fn mass_properties(&self) -> MassProperties {
        self.mass
    }

    /// The parts as parry shapes, each with T_object_shape.
    pub fn shapes(&self) -> &[(Pose3, SharedShape)] {
        &self.shapes
    }

    /// The first point where a ray from outside meets the surface: its distance along the unit
    /// `dir` and the outward normal there. From outside, the first hit on any part is on the
    /// union's surface: a point inside another part would have been reached through that part.
    pub fn cast_ray(
        &self,
        origin: Vector,
        dir: Vector,
        max_distance: f64,
    ) -> Option<(f64, Vector)> {
        let ray = Ray::new(origin, dir);
        self.shapes
            .iter()
            .filter_map(|(pose, shape)| {
                shape.cast_ray_and_get_normal(pose, &ray, max_distance, false)
            })
            .min_by(|a, b| a.time_of_impact.total_cmp(&b.time_of_impact))
            // A mesh triangle's normal may face either way; seen from outside it faces the ray.
            .map(|hit| {
                (
                    hit.time_of_impact,
                    if hit.normal.dot(dir) > 0.0 {
                        -hit.normal
                    } else {
                        hit.normal
                    },
                )
            })
    }

    /// The surface triangles carried by `pose` (T_world_object for world coordinates).
    pub fn surface_triangles(&self, pose: &Pose3) -> Vec<[Vector; 3]> {
        self.surface
            .iter()
            .map(|t| t.map(|p| pose.transform_point(p)))
            .collect()
    }

    /// Points (object frame) whose convex hull is the solid's convex hull.
    pub fn hull_points(&self) -> &[Vector] {
        &self.hull_points
    }
}

/// The axis-aligned box of `points`, as (min, max).
pub fn bounds(points: &[Vector]) -> (Vector, Vector) {
    points.iter().fold(
        (
            Vector::splat(f64::INFINITY),
            Vector::splat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(shape: Primitive, position: [f64; 3]) -> Part {
        Part {
            shape,
            pose: PoseSpec {
                position,
                rpy_deg: [0.0; 3],
            },
        }
    }

    /// The paper's peg: a thin box with a thick box around one end.
    pub fn peg() -> Solid {
        Solid::new(&[
            part(
                Primitive::Box {
                    size: [0.10, 0.01, 0.01],
                },
                [0.0; 3],
            ),
            part(
                Primitive::Box {
                    size: [0.03, 0.02, 0.02],
                },
                [0.035, 0.0, 0.0],
            ),
        ])
        .unwrap()
    }

    #[test]
    fn overlapping_parts_count_once() {
        // Union volume 1e-5 + 1.2e-5 - 3e-6 (the overlap) = 1.9e-5 m^3; centre of mass from
        // the thin part outside the overlap (7e-6 at x = -0.015) and the thick part (1.2e-5 at
        // x = 0.035): x = 3.15e-7 / 1.9e-5.
        let m = peg().mass_properties();
        assert!((m.volume - 1.9e-5).abs() < 1e-15, "{}", m.volume);
        assert!((m.com.x - 3.15e-7 / 1.9e-5).abs() < 1e-12, "{}", m.com.x);
        assert!(m.com.y.abs() < 1e-12 && m.com.z.abs() < 1e-12);
    }

    #[test]
    fn curved_parts_are_close_to_their_volume() {
        let s = Solid::new(&[part(Primitive::Sphere { radius: 0.02 }, [0.01, 0.0, 0.0])]).unwrap();
        let m = s.mass_properties();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.02f64.powi(3);
        assert!(
            (m.volume - exact).abs() / exact < 0.02,
            "{} vs {exact}",
            m.volume
        );
        let c = Solid::new(&[part(
            Primitive::Cylinder {
                radius: 0.01,
                height: 0.05,
            },
            [0.0; 3],
        )])
        .unwrap();
        let exact = std::f64::consts::PI * 0.01f64.powi(2) * 0.05;
        assert!((c.mass_properties().volume - exact).abs() / exact < 0.01);
        assert!((m.com - Vector::new(0.01, 0.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn rotated_parts_are_placed_by_their_pose() {
        let p = Part {
            shape: Primitive::Cylinder {
                radius: 0.01,
                height: 0.1,
            },
            pose: PoseSpec {
                position: [0.0; 3],
                rpy_deg: [0.0, 90.0, 0.0],
            },
        };
        let s = Solid::new(&[p]).unwrap();
        // The axis now lies along x.
        let (t, n) = s
            .cast_ray(Vector::new(1.0, 0.0, 0.0), Vector::NEG_X, 2.0)
            .unwrap();
        assert!((t - 0.95).abs() < 1e-12 && (n - Vector::X).length() < 1e-12);
        let (lo, hi) = s.aabb();
        assert!((hi.x - 0.05).abs() < 1e-12 && (lo.z + 0.01).abs() < 1e-12);
    }

    #[test]
    fn rays_meet_the_union_surface_with_outward_normals() {
        let peg = peg();
        // Along the axis from beyond the thin end: the thin end face at x = -0.05.
        let (t, n) = peg
            .cast_ray(Vector::new(-0.2, 0.0, 0.0), Vector::X, 1.0)
            .unwrap();
        assert!((t - 0.15).abs() < 1e-12 && (n - Vector::NEG_X).length() < 1e-12);
        // Down onto the thick part's top, and onto the thin part's top beside it.
        let (t, n) = peg
            .cast_ray(Vector::new(0.03, 0.0, 0.1), Vector::NEG_Z, 1.0)
            .unwrap();
        assert!((t - 0.09).abs() < 1e-12 && (n - Vector::Z).length() < 1e-12);
        let (t, _) = peg
            .cast_ray(Vector::new(0.0, 0.0, 0.1), Vector::NEG_Z, 1.0)
            .unwrap();
        assert!((t - 0.095).abs() < 1e-12);
        assert!(
            peg.cast_ray(Vector::new(0.0, 0.05, 0.1), Vector::NEG_Z, 1.0)
                .is_none()
        );
        // Cylinders stand along z.
        let c = Solid::new(&[part(
            Primitive::Cylinder {
                radius: 0.01,
                height: 0.1,
            },
            [0.0; 3],
        )])
        .unwrap();
        let (t, _) = c
            .cast_ray(Vector::new(0.0, 0.0, 1.0), Vector::NEG_Z, 2.0)
            .unwrap();
        assert!((t - 0.95).abs() < 1e-12);
    }

    #[test]
    fn a_degenerate_primitive_is_reported_where_it_was_written() {
        #[derive(Deserialize, Debug)]
        #[allow(dead_code)]
        struct Doc {
            shape: Primitive,
        }
        let tree = crate::spec::parse_text("shape:\n  box: {size: [0.1, -1, 0.1]}\n", "part.yaml")
            .unwrap();
        let err = crate::spec::from_tree::<Doc>(&tree).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("part.yaml:2:3: shape: degenerate box: size y is -1"),
            "{err}"
        );
    }

    #[test]
    fn degenerate_primitives_are_rejected_by_name() {
        let err = Solid::new(&[part(
            Primitive::Box {
                size: [0.1, 0.0, 0.1],
            },
            [0.0; 3],
        )])
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "part 0: degenerate box: size y is 0, expected a positive length in metres, at most 100"
        );
        let huge = Solid::new(&[part(
            Primitive::Cylinder {
                radius: 0.01,
                height: 150.0,
            },
            [0.0; 3],
        )]);
        assert!(huge.unwrap_err().to_string().contains("height is 150"));
        let err =
            Solid::new(&[part(Primitive::Sphere { radius: f64::NAN }, [0.0; 3])]).unwrap_err();
        assert!(err.to_string().contains("radius is NaN"), "{err}");
        assert!(Solid::new(&[]).is_err());
    }
}
