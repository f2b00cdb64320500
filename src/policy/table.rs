//! The table in a depth image: its plane, from the camera's pose or fitted to the image, and
//! the pixels that stand on it. A request without a mask lets a grasp fall anywhere, and a
//! real image holds more than the part (something near the camera at its edge, a bin's rim);
//! what stands on the table clear of the image's border is what a cell means to pick.

use std::collections::VecDeque;

use parry3d_f64::math::{Pose3, Vector};
use rand::Rng as _;
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::sampler::DepthView;
use crate::render::camera::Intrinsics;
use crate::spec::invalid::{Checked, at_least, positive};

/// `policy.objects`: without a mask, grasp only what stands on the table.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectsSpec {
    /// How far above the table a pixel's surface must be to belong to an object (m): above
    /// the sensor's noise on the table.
    pub min_height_m: f64,
    /// The fewest pixels a region above the table needs to count as an object.
    pub min_pixels: usize,
}

impl Default for ObjectsSpec {
    fn default() -> Self {
        ObjectsSpec {
            min_height_m: 0.005,
            min_pixels: 50,
        }
    }
}

impl ObjectsSpec {
    pub fn validate(&self) -> Checked {
        positive("min_height_m", self.min_height_m)?;
        at_least("min_pixels", self.min_pixels as u64, 1)
    }
}

/// The table's upward normal (camera frame) taken where none is known: facing a camera that
/// looks straight down. Only what does not depend on the table reads it.
pub const FACING_THE_CAMERA: Vector = Vector::new(0.0, 0.0, -1.0);

/// A plane in the camera frame: the points p with `up . p = offset`, `up` towards the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub up: Vector,
    pub offset: f64,
}

impl Plane {
    /// The table z = 0 seen by a camera at `t_world_camera`.
    pub fn from_pose(t_world_camera: &Pose3) -> Plane {
        let t_camera_world = t_world_camera.inverse();
        let up = t_camera_world.rotation * Vector::Z;
        Plane {
            up,
            offset: up.dot(t_camera_world * Vector::ZERO),
        }
    }

    /// How far `p` (camera frame) is above the plane.
    pub fn height(&self, p: Vector) -> f64 {
        self.up.dot(p) - self.offset
    }
}

/// Points closer to a candidate plane than this count for it (m): a structured-light
/// sensor's noise at a table's distance, with room.
const INLIER_M: f64 = 0.005;
const TRIES: usize = 200;
/// Every this many pixels in each direction are tried as table points.
const STRIDE: usize = 4;

/// The table fitted to `view`'s pixels outside its mask: the plane most of them lie on
/// (RANSAC, seeded, so the same image gives the same plane), refined by least squares over its
/// inliers. `None` when too few pixels have depth.
pub fn fit(view: &DepthView, k: &Intrinsics) -> Option<Plane> {
    let points: Vec<Vector> = (0..view.height)
        .step_by(STRIDE)
        .flat_map(|v| (0..view.width).step_by(STRIDE).map(move |u| (u, v)))
        .filter(|&(u, v)| !view.mask.is_some_and(|m| m[v * view.width + u]))
        .filter_map(|(u, v)| {
            let z = f64::from(view.depth[v * view.width + u]);
            (z.is_finite() && z > 0.0).then(|| k.back_project(u as f64, v as f64, z))
        })
        .collect();
    if points.len() < 3 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..TRIES {
        let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..points.len())]);
        let normal = (b - a).cross(c - a);
        if normal.length() < 1e-9 {
            continue;
        }
        let plane = towards_camera(normal.normalize(), a);
        let inliers = points
            .iter()
            .filter(|&&p| plane.height(p).abs() < INLIER_M)
            .count();
        if best.is_none_or(|(n, _)| inliers > n) {
            best = Some((inliers, plane));
        }
    }
    let (_, plane) = best?;
    let inliers: Vec<Vector> = (points.iter().copied())
        .filter(|&p| plane.height(p).abs() < INLIER_M)
        .collect();
    Some(least_squares(&inliers).unwrap_or(plane))
}

/// The plane through `on` with normal `n` or `-n`, whichever faces the camera (the origin).
fn towards_camera(n: Vector, on: Vector) -> Plane {
    let up = if n.dot(-on) > 0.0 { n } else { -n };
    Plane {
        up,
        offset: up.dot(on),
    }
}

/// z = a x + b y + c through `points` (a table faces the camera, so depth is a function of the
/// image position on it); `None` when they do not fix a plane.
fn least_squares(points: &[Vector]) -> Option<Plane> {
    let (mut m, mut r) = ([[0.0f64; 3]; 3], [0.0f64; 3]);
    for p in points {
        let row = [p.x, p.y, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            r[i] += row[i] * p.z;
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-12 {
        return None;
    }
    // Cramer's rule for the three coefficients.
    let [a, b, c] = [0, 1, 2].map(|col| {
        let mut mc = m;
        (0..3).for_each(|row| mc[row][col] = r[row]);
        det(&mc) / d
    });
    Some(towards_camera(
        Vector::new(a, b, -1.0).normalize(),
        Vector::new(0.0, 0.0, c),
    ))
}

/// The pixels of `view` that stand on `table`: at least `spec.min_height_m` above it, in
/// regions of at least `spec.min_pixels` (8-connected) that do not touch the image's border.
pub fn standing_on(
    view: &DepthView,
    k: &Intrinsics,
    table: &Plane,
    spec: &ObjectsSpec,
) -> Vec<bool> {
    let (w, h) = (view.width, view.height);
    let above: Vec<bool> = (0..w * h)
        .map(|i| {
            let z = f64::from(view.depth[i]);
            z.is_finite()
                && z > 0.0
                && table.height(k.back_project((i % w) as f64, (i / w) as f64, z))
                    >= spec.min_height_m
        })
        .collect();
    let mut objects = vec![false; w * h];
    let mut seen = vec![false; w * h];
    for start in 0..w * h {
        if !above[start] || seen[start] {
            continue;
        }
        let (mut region, mut border) = (Vec::new(), false);
        let mut queue = VecDeque::from([start]);
        seen[start] = true;
        while let Some(i) = queue.pop_front() {
            region.push(i);
            let (u, v) = (i % w, i / w);
            border |= u == 0 || v == 0 || u == w - 1 || v == h - 1;
            for (du, dv) in [
                (-1i64, -1i64),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let (x, y) = (u as i64 + du, v as i64 + dv);
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let j = y as usize * w + x as usize;
                if above[j] && !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
        if !border && region.len() >= spec.min_pixels {
            region.into_iter().for_each(|i| objects[i] = true);
        }
    }
    objects
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::sampler::vga_view;
    use crate::render::camera::IntrinsicsSpec;

    /// A table tilted 20 degrees about the camera's x axis, 0.7 m away on the optical axis,
    /// with a 30 mm block on it at the centre and a near blob cut by the bottom border.
    fn scene() -> (Vec<f32>, Intrinsics, Plane) {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let tilt = 20f64.to_radians();
        let up = Vector::new(0.0, -tilt.sin(), -tilt.cos());
        let table = Plane {
            up,
            offset: up.dot(Vector::new(0.0, 0.0, 0.7)),
        };
        let (w, h) = (k.width as usize, k.height as usize);
        let mut depth = vec![0.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let ray = k.back_project(u as f64, v as f64, 1.0);
                // Where the ray meets the plane raised by `lift`.
                let at = |lift: f64| (table.offset + lift) / up.dot(ray);
                let block = (300..340).contains(&u) && (220..260).contains(&v);
                let near = v >= 440 && (100..200).contains(&u);
                let z = if near {
                    0.55
                } else if block {
                    at(0.03)
                } else {
                    at(0.0)
                };
                depth[v * w + u] = z as f32;
            }
        }
        (depth, k, table)
    }

    #[test]
    fn the_fitted_table_is_the_tables_plane() {
        let (depth, k, table) = scene();
        let view = vga_view(&depth, None);
        let fitted = fit(&view, &k).unwrap();
        assert!((fitted.up - table.up).length() < 1e-3, "{fitted:?}");
        assert!((fitted.offset - table.offset).abs() < 1e-3, "{fitted:?}");
    }

    #[test]
    fn the_known_table_is_z_0() {
        let t_world_camera =
            crate::render::camera::look_at(Vector::new(0.3, 0.1, 0.8), Vector::new(0.5, 0.0, 0.0))
                .unwrap();
        let plane = Plane::from_pose(&t_world_camera);
        let t_camera_world = t_world_camera.inverse();
        for p in [Vector::new(0.5, 0.0, 0.0), Vector::new(0.2, -0.3, 0.0)] {
            assert!(plane.height(t_camera_world * p).abs() < 1e-12);
        }
        assert!((plane.height(t_camera_world * Vector::new(0.4, 0.0, 0.05)) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn what_stands_on_the_table_is_the_block_not_the_border_blob() {
        let (depth, k, table) = scene();
        let view = vga_view(&depth, None);
        let objects = standing_on(&view, &k, &table, &ObjectsSpec::default());
        let count = objects.iter().filter(|&&o| o).count();
        assert_eq!(count, 40 * 40);
        assert!(objects[240 * 640 + 320]);
        assert!(!objects[460 * 640 + 150]);
    }
}
