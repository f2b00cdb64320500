//! The convex hull of a few dozen points in 6D, for wrench spaces.
//!
//! Beneath-beyond: start from a simplex, add points one at a time (farthest first), replace
//! the facets a point sees by cones from the point to their horizon, keeping each facet's
//! neighbours so that the visible region is walked rather than searched. Points are jittered first by a seeded,
//! negligible amount (a millionth of a micro-unit of the largest coordinate) so that every
//! facet is a simplex: a contact's friction-cone wrenches are coplanar by construction, and
//! exact degeneracy is what makes hull codes fragile.

use std::collections::HashMap;

pub type W6 = [f64; 6];

/// A facet: six vertices, the unit outward normal and offset of its hyperplane, and for each
/// vertex the facet across the ridge opposite it.
struct Facet {
    vertices: [usize; 6],
    normal: W6,
    offset: f64,
    neighbours: [usize; 6],
    alive: bool,
    /// The point for which this facet was last found visible (`usize::MAX`: none).
    seen_by: usize,
}

impl Facet {
    fn new(vertices: [usize; 6], normal: W6, offset: f64, neighbours: [usize; 6]) -> Facet {
        Facet {
            vertices,
            normal,
            offset,
            neighbours,
            alive: true,
            seen_by: usize::MAX,
        }
    }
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
    let Some((simplex, mut facets)) = initial_simplex(&pts, eps) else {
        return 0.0;
    };
    let inside: W6 = std::array::from_fn(|k| simplex.iter().map(|&i| pts[i][k]).sum::<f64>() / 7.0);
    // Farthest first: outer points become vertices early, inner ones are then seen by none.
    let mut order: Vec<usize> = (0..pts.len()).filter(|i| !simplex.contains(i)).collect();
    order.sort_by(|&a, &b| dist2(&pts[b], &inside).total_cmp(&dist2(&pts[a], &inside)));
    for p in order {
        if !add_point(&pts, p, &inside, eps, &mut facets) {
            return 0.0;
        }
    }
    let depth = facets
        .iter()
        .filter(|f| f.alive)
        .map(|f| f.offset)
        .fold(f64::INFINITY, f64::min);
    if depth.is_finite() && depth > eps {
        depth
    } else {
        0.0
    }
}

/// Adds point `p`: the facets it sees are replaced by facets from `p` to their horizon.
/// Returns false if a new facet came out degenerate (the jitter makes this practically
/// impossible; the caller then reports no depth rather than a wrong one).
fn add_point(pts: &[W6], p: usize, inside: &W6, eps: f64, facets: &mut Vec<Facet>) -> bool {
    let point = &pts[p];
    let above = |f: &Facet| dot(&f.normal, point) - f.offset > eps;
    let Some(first) = (0..facets.len()).find(|&f| facets[f].alive && above(&facets[f])) else {
        return true;
    };
    // The visible facets form a connected region: walk it from the first one.
    let mut visible = vec![first];
    facets[first].seen_by = p;
    let mut horizon: Vec<(usize, usize)> = Vec::new(); // (visible facet, slot of the ridge)
    let mut k = 0;
    while k < visible.len() {
        let f = visible[k];
        k += 1;
        for slot in 0..6 {
            let g = facets[f].neighbours[slot];
            if facets[g].seen_by == p {
                continue;
            }
            if above(&facets[g]) {
                facets[g].seen_by = p;
                visible.push(g);
            } else {
                horizon.push((f, slot));
            }
        }
    }
    // New facets: horizon ridge + p. A new facet's ridge through p is shared with the new
    // facet built on the neighbouring horizon ridge; they meet at the same four vertices.
    let mut open: HashMap<[usize; 4], (usize, usize)> = HashMap::with_capacity(horizon.len() * 5);
    for (f, slot) in horizon {
        let outside = facets[f].neighbours[slot];
        let mut vertices = [p; 6];
        let mut n = 0;
        for (i, &v) in facets[f].vertices.iter().enumerate() {
            if i != slot {
                vertices[n] = v;
                n += 1;
            }
        }
        let Some((normal, offset)) = hyperplane(pts, &vertices, inside) else {
            return false;
        };
        let id = facets.len();
        let mut neighbours = [usize::MAX; 6];
        neighbours[5] = outside;
        if let Some(back) = facets[outside].neighbours.iter_mut().find(|g| **g == f) {
            *back = id;
        }
        for i in 0..5 {
            let mut key = [0usize; 4];
            let mut m = 0;
            for (j, &v) in vertices[..5].iter().enumerate() {
                if j != i {
                    key[m] = v;
                    m += 1;
                }
            }
            key.sort_unstable();
            match open.remove(&key) {
                Some((other, other_slot)) => {
                    neighbours[i] = other;
                    facets[other].neighbours[other_slot] = id;
                }
                None => {
                    open.insert(key, (id, i));
                }
            }
        }
        facets.push(Facet::new(vertices, normal, offset, neighbours));
    }
    for f in visible {
        facets[f].alive = false;
    }
    open.is_empty()
}

fn dist2(a: &W6, b: &W6) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

fn dedup(points: &[W6]) -> Vec<W6> {
    let mut out: Vec<W6> = Vec::with_capacity(points.len());
    for p in points {
        if !out
            .iter()
            .any(|q| q.iter().zip(p).all(|(a, b)| (a - b).abs() < 1e-15))
        {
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

/// Seven affinely independent points, greedily far apart, and the simplex's seven facets.
fn initial_simplex(pts: &[W6], eps: f64) -> Option<([usize; 7], Vec<Facet>)> {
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
    let simplex: [usize; 7] = chosen.try_into().ok()?;
    let inside: W6 = std::array::from_fn(|k| simplex.iter().map(|&i| pts[i][k]).sum::<f64>() / 7.0);
    // Facet a omits simplex[a]; the ridge opposite its vertex simplex[b] is shared with the
    // facet that omits simplex[b], facet b.
    let facets = (0..7)
        .map(|a| {
            let others: Vec<usize> = (0..7).filter(|&b| b != a).collect();
            let vertices: [usize; 6] = std::array::from_fn(|i| simplex[others[i]]);
            let neighbours: [usize; 6] = std::array::from_fn(|i| others[i]);
            let (normal, offset) = hyperplane(pts, &vertices, &inside)?;
            Some(Facet::new(vertices, normal, offset, neighbours))
        })
        .collect::<Option<Vec<Facet>>>()?;
    Some((simplex, facets))
}

/// The hyperplane through six points: its unit normal, pointing away from `inside`, and offset.
fn hyperplane(pts: &[W6], vertices: &[usize; 6], inside: &W6) -> Option<(W6, f64)> {
    let v0 = pts[vertices[0]];
    let mut m: [W6; 5] = std::array::from_fn(|k| sub(&pts[vertices[k + 1]], &v0));
    // The normal spans the null space of the five edge vectors: eliminate with full pivoting,
    // then back-substitute with the one free column set to 1.
    let mut cols = [0usize, 1, 2, 3, 4, 5];
    for i in 0..5 {
        let (mut pr, mut pc, mut best) = (i, i, 0.0);
        for r in i..5 {
            for c in i..6 {
                let x = m[r][cols[c]].abs();
                if x > best {
                    (pr, pc, best) = (r, c, x);
                }
            }
        }
        if best == 0.0 {
            return None;
        }
        m.swap(i, pr);
        cols.swap(i, pc);
        let pivot = m[i][cols[i]];
        for r in i + 1..5 {
            let factor = m[r][cols[i]] / pivot;
            if factor != 0.0 {
                for c in i..6 {
                    m[r][cols[c]] -= factor * m[i][cols[c]];
                }
            }
        }
    }
    let mut normal = [0.0; 6];
    normal[cols[5]] = 1.0;
    for i in (0..5).rev() {
        let sum: f64 = (i + 1..6).map(|j| m[i][cols[j]] * normal[cols[j]]).sum();
        normal[cols[i]] = -sum / m[i][cols[i]];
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
    Some((normal, offset))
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
        let shift = |dx: f64| -> Vec<W6> {
            corners
                .iter()
                .map(|c| std::array::from_fn(|i| if i == 0 { c[0] + dx } else { c[i] }))
                .collect()
        };
        assert_eq!(origin_depth(&shift(0.5)), 0.0);
        let outside = shift(2.0);
        assert_eq!(origin_depth(&outside), 0.0);
    }

    #[test]
    fn depth_never_exceeds_the_support_in_any_direction() {
        // A ball of radius `depth` inside the hull means max_i u . p_i >= depth for every unit
        // u: a hull that missed a facet would overestimate the depth and break this.
        let mut seed = 12345u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut deepest: f64 = 0.0;
        for _ in 0..20 {
            let pts: Vec<W6> = (0..24).map(|_| std::array::from_fn(|_| rnd())).collect();
            let depth = origin_depth(&pts);
            deepest = deepest.max(depth);
            for _ in 0..2000 {
                let u: W6 = std::array::from_fn(|_| rnd());
                let len = dot(&u, &u).sqrt();
                let support = pts
                    .iter()
                    .map(|p| dot(p, &u) / len)
                    .fold(f64::NEG_INFINITY, f64::max);
                assert!(support >= depth - 1e-9, "support {support} < depth {depth}");
            }
        }
        assert!(
            deepest > 0.05,
            "the sets should mostly contain the origin: {deepest}"
        );
    }

    #[test]
    fn flat_point_sets_have_no_depth() {
        let flat: Vec<W6> = cube_cross_polytope(1.0)
            .into_iter()
            .map(|mut p| {
                p[5] = 0.0;
                p
            })
            .collect();
        assert_eq!(origin_depth(&flat), 0.0);
    }
}
