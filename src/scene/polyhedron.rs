//! Convex polyhedra as face lists: clipping by half-spaces, volume and centroid.
//!
//! Enough to integrate a union of overlapping convex parts exactly by inclusion-exclusion:
//! every intersection of convex polyhedra is a convex polyhedron, found by clipping one by the
//! face planes of the others.

use parry3d_f64::math::Vector;
use parry3d_f64::transformation::try_convex_hull;

/// Lengths below this (m) are treated as zero: far below any part's size, far above rounding.
const EPS: f64 = 1e-12;

/// A convex polyhedron: each face a convex polygon (at least 3 vertices).
#[derive(Clone, Debug, Default)]
pub struct Polyhedron {
    faces: Vec<Vec<Vector>>,
}

/// A plane n . x = d with n the outward unit normal of the polyhedron it bounds.
#[derive(Clone, Copy, Debug)]
struct Plane {
    n: Vector,
    d: f64,
}

impl Polyhedron {
    /// The convex hull of `points` as a polyhedron; `None` when they span no volume.
    pub fn hull(points: &[Vector]) -> Option<Polyhedron> {
        let (vertices, triangles) = try_convex_hull(points).ok()?;
        let faces: Vec<Vec<Vector>> = triangles
            .iter()
            .map(|t| t.iter().map(|&i| vertices[i as usize]).collect())
            .collect();
        let poly = Polyhedron { faces };
        (poly.volume() > EPS.powi(3)).then_some(poly)
    }

    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }

    fn vertices(&self) -> impl Iterator<Item = Vector> + '_ {
        self.faces.iter().flatten().copied()
    }

    fn reference_point(&self) -> Vector {
        let (sum, n) = self
            .vertices()
            .fold((Vector::ZERO, 0usize), |(s, n), v| (s + v, n + 1));
        if n == 0 { Vector::ZERO } else { sum / n as f64 }
    }

    /// The distinct supporting planes of the faces, with outward normals.
    fn planes(&self) -> Vec<Plane> {
        let inside = self.reference_point();
        let mut planes: Vec<Plane> = Vec::new();
        for face in &self.faces {
            let Some(n) = polygon_normal(face) else {
                continue;
            };
            let n = if n.dot(face[0] - inside) < 0.0 { -n } else { n };
            let d = n.dot(face[0]);
            if !planes
                .iter()
                .any(|p| p.n.dot(n) > 1.0 - 1e-12 && (p.d - d).abs() < 1e-12)
            {
                planes.push(Plane { n, d });
            }
        }
        planes
    }

    /// The part of `self` inside `other`.
    pub fn intersect(&self, other: &Polyhedron) -> Polyhedron {
        other
            .planes()
            .into_iter()
            .fold(self.clone(), |poly, plane| {
                if poly.is_empty() {
                    poly
                } else {
                    poly.clip(plane)
                }
            })
    }

    /// The part of `self` with n . x <= d.
    fn clip(&self, plane: Plane) -> Polyhedron {
        let side = |p: Vector| plane.n.dot(p) - plane.d;
        // Nothing beyond the plane: unchanged. (Capping here would duplicate a face that lies
        // in the plane, as when two boxes share a side.)
        if self.vertices().all(|p| side(p) <= EPS) {
            return self.clone();
        }
        let mut faces = Vec::with_capacity(self.faces.len() + 1);
        let mut cap: Vec<Vector> = Vec::new();
        for face in &self.faces {
            let mut out = Vec::with_capacity(face.len() + 1);
            for (i, &p) in face.iter().enumerate() {
                let q = face[(i + 1) % face.len()];
                let (dp, dq) = (side(p), side(q));
                if dp <= EPS {
                    out.push(p);
                    if dp >= -EPS {
                        cap.push(p);
                    }
                }
                if (dp < -EPS && dq > EPS) || (dp > EPS && dq < -EPS) {
                    let x = p + (q - p) * (dp / (dp - dq));
                    out.push(x);
                    cap.push(x);
                }
            }
            if out.len() >= 3 {
                faces.push(out);
            }
        }
        if let Some(cap) = convex_polygon(cap, plane.n) {
            faces.push(cap);
        }
        let poly = Polyhedron { faces };
        if poly.volume() > EPS.powi(3) {
            poly
        } else {
            Polyhedron::default()
        }
    }

    /// Volume and first moment (volume times centroid).
    pub fn volume_and_moment(&self) -> (f64, Vector) {
        let r = self.reference_point();
        let mut volume = 0.0;
        let mut moment = Vector::ZERO;
        for face in &self.faces {
            for i in 1..face.len().saturating_sub(1) {
                let (a, b, c) = (face[0], face[i], face[i + 1]);
                // Every face of a convex polyhedron is seen from an inner point with the same
                // sign; the absolute value frees faces from needing a consistent winding.
                let v = ((a - r).dot((b - r).cross(c - r)) / 6.0).abs();
                volume += v;
                moment += v * (r + a + b + c) / 4.0;
            }
        }
        (volume, moment)
    }

    pub fn volume(&self) -> f64 {
        self.volume_and_moment().0
    }
}

/// Newell's normal of a polygon, normalised; `None` for a degenerate one.
fn polygon_normal(face: &[Vector]) -> Option<Vector> {
    let mut n = Vector::ZERO;
    for (i, &p) in face.iter().enumerate() {
        let q = face[(i + 1) % face.len()];
        n += Vector::new(
            (p.y - q.y) * (p.z + q.z),
            (p.z - q.z) * (p.x + q.x),
            (p.x - q.x) * (p.y + q.y),
        );
    }
    let len = n.length();
    (len > EPS * EPS).then(|| n / len)
}

/// Orders points lying in a plane with normal `n` around their centroid, dropping duplicates.
fn convex_polygon(mut points: Vec<Vector>, n: Vector) -> Option<Vec<Vector>> {
    let mut unique: Vec<Vector> = Vec::with_capacity(points.len());
    for p in points.drain(..) {
        if !unique.iter().any(|u| (*u - p).length_squared() < 1e-20) {
            unique.push(p);
        }
    }
    if unique.len() < 3 {
        return None;
    }
    let centre = unique.iter().copied().sum::<Vector>() / unique.len() as f64;
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    unique.sort_by(|a, b| {
        let angle = |p: &Vector| (*p - centre).dot(v).atan2((*p - centre).dot(u));
        angle(a).total_cmp(&angle(b))
    });
    Some(unique)
}

/// Volume and centre of mass of the union of convex polyhedra, by inclusion-exclusion over
/// their intersections; a branch stops at the first empty intersection, so parts that do not
/// touch cost nothing.
pub fn union_volume_and_centroid(parts: &[Polyhedron]) -> (f64, Vector) {
    fn descend(
        current: &Polyhedron,
        next: usize,
        sign: f64,
        parts: &[Polyhedron],
        acc: &mut (f64, Vector),
    ) {
        for j in next..parts.len() {
            let inter = current.intersect(&parts[j]);
            if inter.is_empty() {
                continue;
            }
            let (v, m) = inter.volume_and_moment();
            acc.0 += sign * v;
            acc.1 += sign * m;
            descend(&inter, j + 1, -sign, parts, acc);
        }
    }
    let mut acc = (0.0, Vector::ZERO);
    for (i, part) in parts.iter().enumerate() {
        let (v, m) = part.volume_and_moment();
        acc.0 += v;
        acc.1 += m;
        descend(part, i + 1, -1.0, parts, &mut acc);
    }
    let centroid = if acc.0 > 0.0 {
        acc.1 / acc.0
    } else {
        Vector::ZERO
    };
    (acc.0, centroid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> Polyhedron {
        let pts: Vec<Vector> = (0..8)
            .map(|i| {
                Vector::new(
                    if i & 1 == 0 { lo[0] } else { hi[0] },
                    if i & 2 == 0 { lo[1] } else { hi[1] },
                    if i & 4 == 0 { lo[2] } else { hi[2] },
                )
            })
            .collect();
        Polyhedron::hull(&pts).unwrap()
    }

    #[test]
    fn a_box_has_its_volume_and_centre() {
        let (v, m) = cuboid([0.0, 0.0, 0.0], [1.0, 2.0, 3.0]).volume_and_moment();
        assert!((v - 6.0).abs() < 1e-12);
        assert!((m / v - Vector::new(0.5, 1.0, 1.5)).length() < 1e-12);
    }

    #[test]
    fn overlapping_boxes_intersect_exactly() {
        let a = cuboid([0.0; 3], [2.0, 1.0, 1.0]);
        let b = cuboid([1.0, 0.0, 0.0], [3.0, 1.0, 1.0]);
        let i = a.intersect(&b);
        let (v, m) = i.volume_and_moment();
        assert!((v - 1.0).abs() < 1e-12, "{v}");
        assert!((m / v - Vector::new(1.5, 0.5, 0.5)).length() < 1e-12);
        let (uv, c) = union_volume_and_centroid(&[a, b]);
        assert!((uv - 3.0).abs() < 1e-12);
        assert!((c - Vector::new(1.5, 0.5, 0.5)).length() < 1e-12);
    }

    #[test]
    fn disjoint_and_nested_parts() {
        let a = cuboid([0.0; 3], [1.0; 3]);
        let far = cuboid([5.0; 3], [6.0; 3]);
        assert!(a.intersect(&far).is_empty());
        let inner = cuboid([0.25; 3], [0.75; 3]);
        let (v, _) = union_volume_and_centroid(&[a.clone(), inner, far]);
        assert!((v - 2.0).abs() < 1e-12, "{v}");
    }
}
