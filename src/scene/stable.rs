//! Stable resting poses of a rigid part on a horizontal table, with their probabilities.
//!
//! The quasi-static model of meshpy and Dex-Net: the part lands on a face of its convex hull
//! with probability equal to the solid angle that face subtends at the centre of mass; a face
//! over which the centre of mass does not project topples onto the neighbour across its nearest
//! edge, until a face is reached that holds it.

use std::collections::HashMap;

use anyhow::{Result, bail};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use parry3d_f64::transformation::try_convex_hull;
use serde::{Deserialize, Serialize};

use super::solid::{PoseSpec, Solid};

/// A resting pose: which hull face is down, how likely, and where that puts the part.
#[derive(Clone, Debug)]
pub struct StablePose {
    pub probability: f64,
    /// Outward normal of the face resting on the table, in the object frame.
    pub normal_object: Vector,
    /// T_table_object: the resting face on z = 0, the centre of mass above the table origin.
    pub t_table_object: Pose3,
}

/// How the part lies on the table for picking.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Resting {
    /// The most probable stable pose.
    MostProbable,
    /// The stable pose of this index, most probable first (0 is the most probable).
    Stable(usize),
    /// Rotated by roll, pitch, yaw (degrees) and lowered onto the table.
    Orientation { rpy_deg: [f64; 3] },
    /// The most probable stable pose that admits a valid pick grasp: the label stage tries the
    /// poses in order of probability (at most `FIRST_VALID_TRIES`) and says which it took.
    FirstValid,
}

impl Resting {
    /// How many stable poses `first_valid` tries, the most probable first: the faces a part is
    /// likely to land on, and few enough that a part no pose works for fails in seconds with
    /// each pose's reason.
    pub const FIRST_VALID_TRIES: usize = 8;

    /// The pose a check before any stage runs sees: `first_valid`'s first candidate.
    pub fn first_tried(&self) -> Resting {
        match self {
            Resting::FirstValid => Resting::Stable(0),
            r => r.clone(),
        }
    }
}

/// T_world_object for the part resting on the table (top at z = 0) as `resting` says, its
/// centre of mass above (x, y).
pub fn rest_on_table(solid: &Solid, resting: &Resting, xy: [f64; 2]) -> Result<Pose3> {
    let com = solid.mass_properties().com;
    let points = solid.hull_points();
    let t_table_object = match resting {
        Resting::MostProbable | Resting::Stable(_) => {
            let index = if let Resting::Stable(i) = resting {
                *i
            } else {
                0
            };
            let poses = stable_poses(points, com)?;
            match poses.get(index) {
                Some(p) => p.t_table_object,
                None => bail!(
                    "stable pose {index} does not exist: the part has {} stable poses (0 to {})",
                    poses.len(),
                    poses.len() - 1
                ),
            }
        }
        // Only a stage that reads the label stage's choice may meet it, and it asks for that
        // pose instead.
        Resting::FirstValid => bail!(
            "`resting: first_valid` is decided by the label stage, which tries the stable poses \
             in order; ask its labels for the pose it took"
        ),
        Resting::Orientation { rpy_deg } => {
            let rotation = PoseSpec {
                position: [0.0; 3],
                rpy_deg: *rpy_deg,
            }
            .to_pose()
            .rotation;
            let lowest = points
                .iter()
                .map(|p| (rotation * *p).z)
                .fold(f64::INFINITY, f64::min);
            let c = rotation * com;
            Pose3::from_parts(Vector::new(-c.x, -c.y, -lowest), rotation)
        }
    };
    Ok(Pose3::from_translation(Vector::new(xy[0], xy[1], 0.0)) * t_table_object)
}

/// Tolerance (m, and cosine) for merging coplanar hull triangles into one face.
const COPLANAR: f64 = 1e-9;

struct Face {
    normal: Vector,
    offset: f64,
    triangles: Vec<[usize; 3]>,
    prior: f64,
}

/// The stable poses of the convex hull of `points` (object frame) with centre of mass `com`,
/// most probable first. Probabilities sum to one.
pub fn stable_poses(points: &[Vector], com: Vector) -> Result<Vec<StablePose>> {
    let (vertices, triangles) = match try_convex_hull(points) {
        Ok(hull) => hull,
        Err(e) => bail!("cannot compute the convex hull of the part: {e:?}"),
    };
    let faces = merge_coplanar(&vertices, &triangles, com);
    if faces.is_empty() {
        bail!("the part's convex hull is flat: it has no volume to rest on");
    }
    let topples_to = topple_targets(&vertices, &faces, com);

    let mut probability = vec![0.0; faces.len()];
    for (f, face) in faces.iter().enumerate() {
        probability[final_face(&topples_to, &faces, com, f)] += face.prior;
    }
    let mut poses: Vec<StablePose> = faces
        .iter()
        .zip(&probability)
        .filter(|(_, p)| **p > 0.0)
        .map(|(face, &p)| StablePose {
            probability: p,
            normal_object: face.normal,
            t_table_object: resting_pose(&vertices, face.normal, com),
        })
        .collect();
    // Most probable first; ties broken by the normal so the order never depends on the hull
    // algorithm's face order.
    poses.sort_by(|a, b| {
        b.probability.total_cmp(&a.probability).then(
            a.normal_object
                .to_array()
                .partial_cmp(&b.normal_object.to_array())
                .unwrap_or(std::cmp::Ordering::Equal),
        )
    });
    Ok(poses)
}

/// Groups hull triangles by supporting plane, each with its outward normal and prior.
fn merge_coplanar(vertices: &[Vector], triangles: &[[u32; 3]], com: Vector) -> Vec<Face> {
    let mut faces: Vec<Face> = Vec::new();
    for t in triangles {
        let tri = [t[0] as usize, t[1] as usize, t[2] as usize];
        let [a, b, c] = tri.map(|i| vertices[i]);
        let cross = (b - a).cross(c - a);
        if cross.length() < 1e-18 {
            continue;
        }
        let mut normal = cross.normalize();
        if normal.dot(a - com) < 0.0 {
            normal = -normal;
        }
        let offset = normal.dot(a);
        let omega = solid_angle(a - com, b - com, c - com);
        match faces
            .iter_mut()
            .find(|f| f.normal.dot(normal) > 1.0 - COPLANAR && (f.offset - offset).abs() < COPLANAR)
        {
            Some(face) => {
                face.triangles.push(tri);
                face.prior += omega;
            }
            None => faces.push(Face {
                normal,
                offset,
                triangles: vec![tri],
                prior: omega,
            }),
        }
    }
    let total: f64 = faces.iter().map(|f| f.prior).sum();
    for f in &mut faces {
        f.prior /= total;
    }
    faces
}

/// Solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom and Strackee).
pub fn solid_angle(a: Vector, b: Vector, c: Vector) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c)).abs();
    let denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * numerator.atan2(denominator)
}

/// For each face: itself if the centre of mass projects inside it, else the face across its
/// boundary edge nearest to the projection.
fn topple_targets(vertices: &[Vector], faces: &[Face], com: Vector) -> Vec<usize> {
    let mut edge_faces: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
    for (f, face) in faces.iter().enumerate() {
        for t in &face.triangles {
            for k in 0..3 {
                let (i, j) = (t[k], t[(k + 1) % 3]);
                edge_faces.entry((i.min(j), i.max(j))).or_default().push(f);
            }
        }
    }
    faces
        .iter()
        .enumerate()
        .map(|(f, face)| {
            let p = com - (face.normal.dot(com) - face.offset) * face.normal;
            let inside = face
                .triangles
                .iter()
                .any(|t| in_triangle(p, t.map(|i| vertices[i]), face.normal));
            if inside {
                return f;
            }
            // Boundary edges are those another face shares; choose the nearest to p.
            let mut best: Option<(f64, usize)> = None;
            for t in &face.triangles {
                for k in 0..3 {
                    let (i, j) = (t[k], t[(k + 1) % 3]);
                    let Some(other) = edge_faces[&(i.min(j), i.max(j))]
                        .iter()
                        .copied()
                        .find(|&g| g != f)
                    else {
                        continue;
                    };
                    let d = segment_distance(p, vertices[i], vertices[j]);
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, other));
                    }
                }
            }
            best.map_or(f, |(_, g)| g)
        })
        .collect()
}

/// Follows the topple chain from `start`. A cycle (possible only through rounding at a face
/// the centre of mass projects onto an edge of) ends at its lowest face.
fn final_face(topples_to: &[usize], faces: &[Face], com: Vector, start: usize) -> usize {
    let mut seen = vec![start];
    let mut f = start;
    loop {
        let next = topples_to[f];
        if next == f {
            return f;
        }
        if seen.contains(&next) {
            let height = |g: &usize| faces[*g].offset - faces[*g].normal.dot(com);
            return *seen
                .iter()
                .min_by(|a, b| height(a).total_cmp(&height(b)))
                .unwrap();
        }
        seen.push(next);
        f = next;
    }
}

fn in_triangle(p: Vector, [a, b, c]: [Vector; 3], normal: Vector) -> bool {
    let edge = |u: Vector, v: Vector| normal.dot((v - u).cross(p - u));
    let (e0, e1, e2) = (edge(a, b), edge(b, c), edge(c, a));
    let tol = -1e-15;
    (e0 >= tol && e1 >= tol && e2 >= tol) || (e0 <= -tol && e1 <= -tol && e2 <= -tol)
}

fn segment_distance(p: Vector, a: Vector, b: Vector) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

/// The pose that puts the face with outward `normal` down on z = 0, centre of mass above the
/// origin.
fn resting_pose(vertices: &[Vector], normal: Vector, com: Vector) -> Pose3 {
    let rotation = Rot3::from_rotation_arc(normal, Vector::NEG_Z);
    let lowest = vertices
        .iter()
        .map(|v| (rotation * *v).z)
        .fold(f64::INFINITY, f64::min);
    let c = rotation * com;
    Pose3::from_parts(Vector::new(-c.x, -c.y, -lowest), rotation)
}

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::scene::solid::{Part, Primitive};

    fn solid(parts: &[(Primitive, [f64; 3])]) -> Solid {
        let parts: Vec<Part> = parts
            .iter()
            .map(|(shape, position)| Part {
                shape: shape.clone(),
                pose: PoseSpec {
                    position: *position,
                    rpy_deg: [0.0; 3],
                },
            })
            .collect();
        Solid::new(&parts).unwrap()
    }

    fn poses_of(s: &Solid) -> Vec<StablePose> {
        stable_poses(s.hull_points(), s.mass_properties().com).unwrap()
    }

    #[test]
    fn a_cube_rests_on_each_face_with_probability_one_sixth() {
        let poses = poses_of(&solid(&[(Primitive::Box { size: [0.04; 3] }, [0.0; 3])]));
        assert_eq!(poses.len(), 6);
        for p in &poses {
            assert!(
                (p.probability - 1.0 / 6.0).abs() < 1e-12,
                "{}",
                p.probability
            );
            // The resting face is on the table, the cube above it.
            assert!((p.t_table_object.translation.z - 0.02).abs() < 1e-12);
        }
    }

    #[test]
    fn a_box_rests_on_its_faces_by_their_solid_angles() {
        let (a, b, c) = (0.02, 0.04, 0.08);
        let poses = poses_of(&solid(&[(Primitive::Box { size: [a, b, c] }, [0.0; 3])]));
        assert_eq!(poses.len(), 6);
        // A w x l rectangle at distance h from the centre subtends 4 asin(w l / sqrt((w^2 +
        // 4 h^2)(l^2 + 4 h^2))).
        let rect = |w: f64, l: f64, h: f64| {
            4.0 * (w * l / ((w * w + 4.0 * h * h) * (l * l + 4.0 * h * h)).sqrt()).asin()
                / (4.0 * PI)
        };
        let on_ab = rect(a, b, c / 2.0);
        let on_bc = rect(b, c, a / 2.0);
        let on_ac = rect(a, c, b / 2.0);
        let mut want = [on_ab, on_ab, on_bc, on_bc, on_ac, on_ac];
        want.sort_by(|x, y| y.total_cmp(x));
        for (p, w) in poses.iter().zip(want) {
            assert!(
                (p.probability - w).abs() < 1e-12,
                "{} vs {w}",
                p.probability
            );
        }
        // Most probable: on the largest face (b x c), whose normal is x.
        assert!(poses[0].normal_object.x.abs() > 0.999);
        assert!((poses.iter().map(|p| p.probability).sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn resting_choices_put_the_part_on_the_table() {
        let brick = solid(&[(
            Primitive::Box {
                size: [0.02, 0.04, 0.08],
            },
            [0.0; 3],
        )]);
        let lying = rest_on_table(&brick, &Resting::MostProbable, [0.5, 0.1]).unwrap();
        assert!((lying.translation - Vector::new(0.5, 0.1, 0.01)).length() < 1e-12);
        let standing = rest_on_table(
            &brick,
            &Resting::Orientation { rpy_deg: [0.0; 3] },
            [0.0, 0.0],
        )
        .unwrap();
        assert!((standing.translation.z - 0.04).abs() < 1e-12);
        let err = rest_on_table(&brick, &Resting::Stable(6), [0.0, 0.0]).unwrap_err();
        assert!(
            err.to_string().contains("has 6 stable poses (0 to 5)"),
            "{err}"
        );
    }

    #[test]
    fn the_peg_lies_on_its_side_or_stands_on_an_end() {
        let peg = solid(&[
            (
                Primitive::Box {
                    size: [0.10, 0.01, 0.01],
                },
                [0.0; 3],
            ),
            (
                Primitive::Box {
                    size: [0.03, 0.02, 0.02],
                },
                [0.035, 0.0, 0.0],
            ),
        ]);
        let poses = poses_of(&peg);
        // Four sides (the slanted hull faces from the thin end to the thick part, which also
        // collect the thick part's side faces toppling onto them) and two ends.
        assert_eq!(poses.len(), 6, "{poses:?}");
        let total: f64 = poses.iter().map(|p| p.probability).sum();
        assert!((total - 1.0).abs() < 1e-12);
        for side in &poses[..4] {
            assert!((side.probability - poses[0].probability).abs() < 1e-12);
            // Lying on its side: the long axis is within a few degrees of horizontal, tilted
            // by the thick part (atan(0.005 / 0.07) = 4.1 degrees).
            let axis = side.t_table_object.rotation * Vector::X;
            let tilt = axis.z.abs().asin().to_degrees();
            assert!(
                (tilt - (0.005f64 / 0.07).atan().to_degrees()).abs() < 1e-6,
                "{tilt}"
            );
        }
        for end in &poses[4..] {
            assert!(end.normal_object.x.abs() > 0.999);
            assert!(end.probability < poses[0].probability / 4.0);
        }
    }
}
