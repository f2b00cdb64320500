//! The convex hull of a few dozen points in 6D, for wrench spaces.
//!
//! Beneath-beyond: start from a simplex, add points one at a time, replace the facets a point
//! sees by cones from the point to their horizon. Points are jittered first by a seeded,
//! negligible amount (a millionth of a micro-unit of the largest coordinate) so that every
//! facet is a simplex: a contact's friction-cone wrenches are coplanar by construction, and
//! exact degeneracy is what makes hull codes fragile.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

pub type W6 = [f64; 6];

/// Ridges are looked up thousands of times per hull: a multiplicative hash of the five small
/// vertex indices is plenty, where SipHash's resistance to hostile keys buys nothing.
#[derive(Default)]
struct RidgeHasher(u64);

impl Hasher for RidgeHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_usize(&mut self, x: usize) {
        self.0 = (self.0.rotate_left(5) ^ x as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

type RidgeMap = HashMap<[usize; 5], Vec<usize>, BuildHasherDefault<RidgeHasher>>;

struct Facet {
    vertices: [usize; 6],
    normal: W6,
    offset: f64,
    alive: bool,
}

/// The distance from the origin to the boundary of the hull of `points` when the origin lies
/// inside it, zero when it does not or when the points span less than 6 dimensions.
pub fn origin_depth(points: &[W6]) -> f64 {
    let scale = points
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    if scale == 0.0 {
        return 0.0;
    }
    let pts = jitter(&dedup(points), scale * 1e-12);
    let eps = scale * 1e-10;
    let Some(mut facets) = initial_simplex(&pts, eps) else {
        return 0.0;
    };
    let inside = centroid(&pts, &facets);
    let mut ridges = RidgeMap::default();
    for (f, facet) in facets.iter().enumerate() {
        for r in ridges_of(&facet.vertices) {
            ridges.entry(r).or_default().push(f);
        }
    }
    let in_simplex: Vec<usize> = facets.iter().flat_map(|f| f.vertices).collect();
    for (p, point) in pts.iter().enumerate() {
        if in_simplex.contains(&p) {
            continue;
        }
        let visible: Vec<usize> = (0..facets.len())
            .filter(|&f| facets[f].alive && dot(&facets[f].normal, point) - facets[f].offset > eps)
            .collect();
        if visible.is_empty() {
            continue;
        }
        let mut horizon: Vec<[usize; 5]> = Vec::new();
        for &f in &visible {
            for r in ridges_of(&facets[f].vertices) {
                let across = ridges[&r].iter().copied().find(|&g| g != f && facets[g].alive);
                if across.is_some_and(|g| !visible.contains(&g)) {
                    horizon.push(r);
                }
            }
        }
        for &f in &visible {
            facets[f].alive = false;
            for r in ridges_of(&facets[f].vertices) {
                if let Some(list) = ridges.get_mut(&r) {
                    list.retain(|&g| g != f);
                }
            }
        }
        for r in horizon {
            let mut vertices = [0usize; 6];
            vertices[..5].copy_from_slice(&r);
            vertices[5] = p;
            vertices.sort_unstable();
            let Some(facet) = facet_through(&pts, vertices, &inside) else {
                continue;
            };
            let id = facets.len();
            for r in ridges_of(&facet.vertices) {
                ridges.entry(r).or_default().push(id);
            }
            facets.push(facet);
        }
    }
    let depth = facets
        .iter()
        .filter(|f| f.alive)
        .map(|f| f.offset)
        .fold(f64::INFINITY, f64::min);
    if depth.is_finite() && depth > eps { depth } else { 0.0 }
}

fn dedup(points: &[W6]) -> Vec<W6> {
    let mut out: Vec<W6> = Vec::with_capacity(points.len());
    for p in points {
        if !out.iter().any(|q| q.iter().zip(p).all(|(a, b)| (a - b).abs() < 1e-15)) {
            out.push(*p);
        }
    }
    out
}

/// Deterministic jitter (a fixed xorshift stream): the same wrenches always give the same hull.
fn jitter(points: &[W6], amount: f64) -> Vec<W6> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    points
        .iter()
        .map(|p| {
            let mut q = *p;
            for x in &mut q {
                *x += amount * next();
            }
            q
        })
        .collect()
}

fn dot(a: &W6, b: &W6) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn sub(a: &W6, b: &W6) -> W6 {
    std::array::from_fn(|i| a[i] - b[i])
}

fn ridges_of(v: &[usize; 6]) -> impl Iterator<Item = [usize; 5]> + '_ {
    (0..6).map(move |skip| {
        let mut r = [0usize; 5];
        let mut k = 0;
        for (i, &x) in v.iter().enumerate() {
            if i != skip {
                r[k] = x;
                k += 1;
            }
        }
        r
    })
}

/// Seven affinely independent points, greedily far apart, as the first seven facets.
fn initial_simplex(pts: &[W6], eps: f64) -> Option<Vec<Facet>> {
    if pts.len() < 7 {
        return None;
    }
    let mut chosen = vec![0usize];
    let mut basis: Vec<W6> = Vec::new();
    while chosen.len() < 7 {
        let origin = pts[chosen[0]];
        let (best, residual) = (0..pts.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| {
                let mut r = sub(&pts[i], &origin);
                for b in &basis {
                    let c = dot(&r, b);
                    for k in 0..6 {
                        r[k] -= c * b[k];
                    }
                }
                (i, r)
            })
            .max_by(|a, b| dot(&a.1, &a.1).total_cmp(&dot(&b.1, &b.1)))?;
        let norm = dot(&residual, &residual).sqrt();
        if norm <= eps {
            return None;
        }
        basis.push(residual.map(|x| x / norm));
        chosen.push(best);
    }
    let inside: W6 = std::array::from_fn(|k| chosen.iter().map(|&i| pts[i][k]).sum::<f64>() / 7.0);
    (0..7)
        .map(|skip| {
            let mut vertices = [0usize; 6];
            let mut j = 0;
            for (i, &c) in chosen.iter().enumerate() {
                if i != skip {
                    vertices[j] = c;
                    j += 1;
                }
            }
            vertices.sort_unstable();
            facet_through(pts, vertices, &inside)
        })
        .collect()
}

fn centroid(pts: &[W6], facets: &[Facet]) -> W6 {
    let mut ids: Vec<usize> = facets.iter().flat_map(|f| f.vertices).collect();
    ids.sort_unstable();
    ids.dedup();
    std::array::from_fn(|k| ids.iter().map(|&i| pts[i][k]).sum::<f64>() / ids.len() as f64)
}

/// The hyperplane through six points, its unit normal pointing away from `inside`.
fn facet_through(pts: &[W6], vertices: [usize; 6], inside: &W6) -> Option<Facet> {
    let v0 = pts[vertices[0]];
    let rows: Vec<W6> = vertices[1..].iter().map(|&i| sub(&pts[i], &v0)).collect();
    // Generalised cross product: n_i = (-1)^i det(rows without column i).
    let mut normal = [0.0; 6];
    for (i, n) in normal.iter_mut().enumerate() {
        let mut m = [[0.0; 5]; 5];
        for (r, row) in rows.iter().enumerate() {
            let mut c = 0;
            for (k, &x) in row.iter().enumerate() {
                if k != i {
                    m[r][c] = x;
                    c += 1;
                }
            }
        }
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        *n = sign * det5(m);
    }
    let len = dot(&normal, &normal).sqrt();
    if !(len > 0.0 && len.is_finite()) {
        return None;
    }
    let mut normal = normal.map(|x| x / len);
    let mut offset = dot(&normal, &v0);
    if dot(&normal, inside) > offset {
        normal = normal.map(|x| -x);
        offset = -offset;
    }
    Some(Facet {
        vertices,
        normal,
        offset,
        alive: true,
    })
}

fn det5(mut m: [[f64; 5]; 5]) -> f64 {
    let mut det = 1.0;
    for col in 0..5 {
        let pivot = (col..5).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs())).unwrap();
        if m[pivot][col] == 0.0 {
            return 0.0;
        }
        if pivot != col {
            m.swap(pivot, col);
            det = -det;
        }
        det *= m[col][col];
        for r in col + 1..5 {
            let f = m[r][col] / m[col][col];
            for c in col..5 {
                m[r][c] -= f * m[col][c];
            }
        }
    }
    det
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube_cross_polytope(r: f64) -> Vec<W6> {
        (0..6)
            .flat_map(|i| {
                [1.0, -1.0].map(|s| {
                    let mut p = [0.0; 6];
                    p[i] = s * r;
                    p
                })
            })
            .collect()
    }

    #[test]
    fn depth_of_the_cross_polytope_is_r_over_sqrt6() {
        // The facets of conv{+-r e_i} are the 2^6 hyperplanes sum |x_i| = r, at r / sqrt(6).
        let d = origin_depth(&cube_cross_polytope(2.0));
        assert!((d - 2.0 / 6f64.sqrt()).abs() < 1e-9, "{d}");
    }

    #[test]
    fn depth_of_a_hypercube_is_its_half_side() {
        let corners: Vec<W6> = (0..64)
            .map(|m: usize| std::array::from_fn(|i| if m >> i & 1 == 1 { 0.5 } else { -0.5 }))
            .collect();
        let d = origin_depth(&corners);
        assert!((d - 0.5).abs() < 1e-9, "{d}");
        // Shifted so the origin is on a face, then outside: no depth.
        let shifted: Vec<W6> = corners.iter().map(|c| { let mut c = *c; c[0] += 0.5; c }).collect();
        assert_eq!(origin_depth(&shifted), 0.0);
        let outside: Vec<W6> = corners.iter().map(|c| { let mut c = *c; c[0] += 2.0; c }).collect();
        assert_eq!(origin_depth(&outside), 0.0);
    }

    #[test]
    fn flat_point_sets_have_no_depth() {
        let flat: Vec<W6> = cube_cross_polytope(1.0).into_iter().map(|mut p| { p[5] = 0.0; p }).collect();
        assert_eq!(origin_depth(&flat), 0.0);
    }
}
