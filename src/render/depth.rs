//! Depth, segmentation and a shaded preview by rasterisation with a z-buffer.
//!
//! The table is the plane z = 0, intersected analytically per pixel; parts are triangle
//! surfaces, rasterised with perspective-correct depth. The z-buffer keeps the nearest surface,
//! which is also what makes a union of overlapping primitives come out right: a primitive's
//! surface inside another lies behind the other's.

use parry3d_f64::math::{Pose3, Vector};

use super::camera::Intrinsics;

/// Mask value of pixels that see the table (or nothing).
pub const TABLE_ID: u8 = 0;
/// Mask value of the part, in frames with one part.
pub const PART_ID: u8 = 1;
/// Surfaces nearer than this (m) to the camera are not drawn.
const NEAR: f64 = 0.01;

/// One rendered frame, row-major, `height` rows of `width` pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    /// Depth along the optical axis (m); 0 where the ray meets neither the table nor a part.
    pub depth: Vec<f32>,
    /// The id of the part each pixel sees, `TABLE_ID` for the table.
    pub mask: Vec<u8>,
    /// Lambertian grey level, for people to look at.
    pub shade: Vec<u8>,
}

/// A part to draw: its id in the mask and its surface triangles in the world frame.
pub struct Drawable<'a> {
    pub id: u8,
    pub triangles: &'a [[Vector; 3]],
}

/// One part alone on the table, its pixels marked `PART_ID`: the frames of the render stage,
/// the corpus's images and the analyses all take this view.
pub fn render_part(
    k: &Intrinsics,
    t_world_camera: &Pose3,
    solid: &crate::scene::Solid,
    t_world_object: &Pose3,
) -> Frame {
    let triangles = solid.surface_triangles(t_world_object);
    render(
        k,
        t_world_camera,
        &[Drawable {
            id: PART_ID,
            triangles: &triangles,
        }],
    )
}

pub fn render(k: &Intrinsics, t_world_camera: &Pose3, parts: &[Drawable]) -> Frame {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut frame = Frame {
        width: w,
        height: h,
        depth: vec![0.0; w * h],
        mask: vec![TABLE_ID; w * h],
        shade: vec![0; w * h],
    };
    let mut zbuf = vec![f64::INFINITY; w * h];
    draw_table(k, t_world_camera, &mut frame, &mut zbuf);
    let t_camera_world = t_world_camera.inverse();
    for part in parts {
        for tri in part.triangles {
            let c = tri.map(|p| t_camera_world.transform_point(p));
            draw_triangle(k, &c, part.id, &mut frame, &mut zbuf);
        }
    }
    frame
}

/// Each pixel's ray s (x', y', 1) meets z_world = 0 where s = -t_z / (r3 . (x', y', 1)), r3
/// the world z axis seen in the camera frame.
fn draw_table(k: &Intrinsics, t_world_camera: &Pose3, frame: &mut Frame, zbuf: &mut [f64]) {
    let r3 = t_world_camera.rotation.inverse() * Vector::Z;
    let tz = t_world_camera.translation.z;
    // The table's normal against the view direction gives its (constant-ish) shade.
    for v in 0..frame.height {
        let y = (v as f64 - k.cy) / k.fy;
        for u in 0..frame.width {
            let x = (u as f64 - k.cx) / k.fx;
            let denom = r3.x * x + r3.y * y + r3.z;
            if denom >= 0.0 {
                continue;
            }
            let s = -tz / denom;
            let i = v * frame.width + u;
            zbuf[i] = s;
            frame.depth[i] = s as f32;
            let ray = Vector::new(x, y, 1.0).normalize();
            frame.shade[i] = (60.0 + 100.0 * (-ray.dot(r3)).clamp(0.0, 1.0)) as u8;
        }
    }
}

fn draw_triangle(k: &Intrinsics, c: &[Vector; 3], id: u8, frame: &mut Frame, zbuf: &mut [f64]) {
    if c.iter().any(|p| p.z < NEAR) {
        return;
    }
    let normal = (c[1] - c[0]).cross(c[2] - c[0]);
    if normal.length() < 1e-18 {
        return;
    }
    let p = c.map(|q| k.project(q));
    let area = edge(p[0], p[1], p[2].0, p[2].1);
    if area.abs() < 1e-12 {
        return;
    }
    let (w, h) = (frame.width as i64, frame.height as i64);
    let lo_u = p
        .iter()
        .map(|q| q.0)
        .fold(f64::INFINITY, f64::min)
        .ceil()
        .max(0.0) as i64;
    let hi_u = (p
        .iter()
        .map(|q| q.0)
        .fold(f64::NEG_INFINITY, f64::max)
        .floor() as i64)
        .min(w - 1);
    let lo_v = p
        .iter()
        .map(|q| q.1)
        .fold(f64::INFINITY, f64::min)
        .ceil()
        .max(0.0) as i64;
    let hi_v = (p
        .iter()
        .map(|q| q.1)
        .fold(f64::NEG_INFINITY, f64::max)
        .floor() as i64)
        .min(h - 1);
    let centroid = (c[0] + c[1] + c[2]) / 3.0;
    let lambert = normal.normalize().dot(-centroid.normalize()).abs();
    let shade = (40.0 + 215.0 * lambert) as u8;
    for v in lo_v..=hi_v {
        for u in lo_u..=hi_u {
            let (x, y) = (u as f64, v as f64);
            let l0 = edge(p[1], p[2], x, y) / area;
            let l1 = edge(p[2], p[0], x, y) / area;
            let l2 = 1.0 - l0 - l1;
            if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                continue;
            }
            // 1/z is linear in the image.
            let z = 1.0 / (l0 / p[0].2 + l1 / p[1].2 + l2 / p[2].2);
            let i = (v * w + u) as usize;
            if z < zbuf[i] {
                zbuf[i] = z;
                frame.depth[i] = z as f32;
                frame.mask[i] = id;
                frame.shade[i] = shade;
            }
        }
    }
}

fn edge(a: (f64, f64, f64), b: (f64, f64, f64), x: f64, y: f64) -> f64 {
    (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::{IntrinsicsSpec, look_at};
    use crate::scene::{Part, PoseSpec, Primitive, Solid};

    fn primesense() -> Intrinsics {
        IntrinsicsSpec::Primesense.resolve().unwrap()
    }

    #[test]
    fn a_plane_at_a_known_distance_has_that_depth_at_every_pixel() {
        let k = primesense();
        let camera = look_at(Vector::new(0.3, -0.2, 0.7), Vector::new(0.3, -0.2, 0.0)).unwrap();
        let frame = render(&k, &camera, &[]);
        assert!(frame.depth.iter().all(|d| (*d as f64 - 0.7).abs() < 1e-5));
        // Tilted: each pixel's depth is where its ray meets the plane.
        let tilted = look_at(Vector::new(0.0, -0.3, 0.7), Vector::new(0.0, 0.1, 0.0)).unwrap();
        let frame = render(&k, &tilted, &[]);
        for (u, v) in [(0usize, 0usize), (639, 0), (320, 240), (10, 470)] {
            let ray_c = k.back_project(u as f64, v as f64, 1.0);
            let ray_w = tilted.rotation * ray_c;
            let s = -tilted.translation.z / ray_w.z;
            let got = frame.depth[v * 640 + u] as f64;
            assert!((got - s).abs() < 1e-5, "pixel ({u}, {v}): {got} vs {s}");
        }
    }

    #[test]
    fn a_box_covers_its_projected_area_and_stands_above_the_table() {
        let k = primesense();
        let camera = look_at(Vector::new(0.0, 0.0, 0.7), Vector::ZERO).unwrap();
        let solid = Solid::new(&[Part {
            shape: Primitive::Box {
                size: [0.06, 0.04, 0.1],
            },
            pose: PoseSpec::default(),
        }])
        .unwrap();
        let t_world_object = Pose3::from_translation(Vector::new(0.0, 0.0, 0.05));
        let triangles: Vec<[Vector; 3]> = solid.surface_triangles(&t_world_object);
        let frame = render(
            &k,
            &camera,
            &[Drawable {
                id: 1,
                triangles: &triangles,
            }],
        );
        // Only the top face (0.1 m up, 0.6 m from the camera) is seen from straight above.
        let expected = (0.06 * 525.0 / 0.6) * (0.04 * 525.0 / 0.6);
        let count = frame.mask.iter().filter(|m| **m == 1).count() as f64;
        assert!(
            (count - expected).abs() / expected < 0.03,
            "{count} vs {expected}"
        );
        let centre = 240 * 640 + 320;
        assert!((frame.depth[centre] as f64 - 0.6).abs() < 1e-5);
        assert!((frame.depth[0] as f64 - 0.7).abs() < 0.2 && frame.mask[0] == TABLE_ID);
    }
}
