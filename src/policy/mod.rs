//! Grasp planning on a depth image, as gqcnn's cross-entropy policy does it: planar grasps
//! sampled antipodally on the image's depth edges (`sampler`), refined by the cross-entropy
//! method with Gaussian-mixture refits (`cem`), scored by whatever grasp-quality function the
//! caller brings (the GQCNN in the worker; a known function in tests), and carried to a 3D
//! grasp pose in the camera frame.
//!
//! Knows nothing of networks or stages: the quality function is a closure over a batch.

pub mod cem;
pub mod hand;
pub mod holes;
pub mod sampler;
pub mod spec;
pub mod table;

use parry3d_f64::math::{Mat3, Pose3, Rot3, Vector};
use serde::{Deserialize, Serialize};

use crate::render::camera::Intrinsics;

/// A planar grasp on a depth image (Dex-Net's `Grasp2D`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageGrasp {
    /// Centre pixel (u along image x, v along image y).
    pub u: f64,
    pub v: f64,
    /// Image angle of the jaw axis (rad, from +u towards +v), in [-pi/2, pi/2): a parallel jaw
    /// is the same grasp turned by half a turn.
    pub angle: f64,
    /// Depth of the grasp centre (the TCP) along the optical axis (m).
    pub depth: f64,
}

/// Which way the hand approaches a planar grasp.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Approach {
    /// Along the camera's optical axis (gqcnn's `Grasp2D.pose()`).
    #[default]
    OpticalAxis,
    /// Along the camera ray through the grasp centre, as the paper describes.
    CameraRay,
    /// Down the table's normal, as a cell that knows its table executes a planar grasp: the
    /// jaw axis is the image's projected onto the table plane and the TCP lies the sampled
    /// offset under the nearest surface along the normal, so a tilted camera tilts neither.
    TableNormal,
}

/// What the table-normal approach takes from a frame, in the camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// The table's upward normal.
    pub up: Vector,
    /// The depth (along the optical axis) of the nearest surface on the grasp's jaw line, the
    /// one the sampler's offsets are measured from.
    pub nearest_depth: f64,
}

impl Table {
    /// The table (z up in the world) seen by a camera at `t_world_camera`, for grasp `g` in
    /// `view` with a jaw `width_px` long; a jaw line that shows no surface (never one the
    /// sampler proposed) measures from the grasp itself.
    pub fn under(
        t_world_camera: &Pose3,
        view: &sampler::DepthView,
        g: &ImageGrasp,
        width_px: f64,
    ) -> Table {
        Table::on(
            table::Plane::from_pose(t_world_camera).up,
            view,
            g,
            width_px,
        )
    }

    /// The table whose upward normal (camera frame) is `up`, for grasp `g` as [`Table::under`].
    pub fn on(up: Vector, view: &sampler::DepthView, g: &ImageGrasp, width_px: f64) -> Table {
        Table {
            up,
            nearest_depth: sampler::nearest_depth_on_jaw(view, g, width_px).unwrap_or(g.depth),
        }
    }
}

/// Half a turn folded away: the same jaw axis, angle in [-pi/2, pi/2).
pub fn fold_angle(angle: f64) -> f64 {
    use std::f64::consts::PI;
    (angle + PI / 2.0).rem_euclid(PI) - PI / 2.0
}

impl ImageGrasp {
    pub fn new(u: f64, v: f64, angle: f64, depth: f64) -> Self {
        ImageGrasp {
            u,
            v,
            angle: fold_angle(angle),
            depth,
        }
    }

    /// The pixel `along_m` metres from the centre along the jaw axis, at the grasp's depth
    /// in a camera of focal length `fx` (px).
    pub fn jaw_pixel(&self, fx: f64, along_m: f64) -> (f64, f64) {
        let px = along_m * fx / self.depth;
        (
            self.u + px * self.angle.cos(),
            self.v + px * self.angle.sin(),
        )
    }

    /// T_camera_grasp: the TCP at the back-projected centre (for the table normal: the
    /// centre's ray at the nearest surface, then the offset below it down the normal), z the
    /// approach, y the jaw axis (the image axis made orthogonal to the approach), x = y cross z.
    pub fn t_camera_grasp(&self, k: &Intrinsics, approach: Approach, table: &Table) -> Pose3 {
        let (centre, z) = match approach {
            Approach::OpticalAxis => (k.back_project(self.u, self.v, self.depth), Vector::Z),
            Approach::CameraRay => {
                let centre = k.back_project(self.u, self.v, self.depth);
                (centre, centre.normalize())
            }
            Approach::TableNormal => {
                let down = -table.up.normalize();
                let surface = k.back_project(self.u, self.v, table.nearest_depth);
                (surface + down * (self.depth - table.nearest_depth), down)
            }
        };
        let in_image = Vector::new(self.angle.cos(), self.angle.sin(), 0.0);
        let y = (in_image - z * in_image.dot(z)).normalize();
        let x = y.cross(z);
        Pose3::from_parts(centre, Rot3::from_mat3(&Mat3::from_cols(x, y, z)))
    }

    /// The jaw's two ends `width_px` apart, and the depth: the features the mixture is fit on
    /// (gqcnn's `Grasp2D.feature_vec`).
    pub fn features(&self, width_px: f64) -> [f64; 5] {
        let (s, c) = self.angle.sin_cos();
        let h = width_px / 2.0;
        [
            self.u - h * c,
            self.v - h * s,
            self.u + h * c,
            self.v + h * s,
            self.depth,
        ]
    }

    pub fn from_features(f: &[f64; 5]) -> Self {
        ImageGrasp::new(
            (f[0] + f[2]) / 2.0,
            (f[1] + f[3]) / 2.0,
            (f[3] - f[1]).atan2(f[2] - f[0]),
            f[4],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::IntrinsicsSpec;

    #[test]
    fn angles_fold_into_half_a_turn() {
        use std::f64::consts::PI;
        for (a, want) in [
            (0.0, 0.0),
            (PI / 2.0, -PI / 2.0),
            (PI, 0.0),
            (-3.0 * PI / 4.0, PI / 4.0),
            (0.3, 0.3),
        ] {
            assert!(
                (fold_angle(a) - want).abs() < 1e-12,
                "{a}: {}",
                fold_angle(a)
            );
        }
    }

    #[test]
    fn features_round_trip() {
        let g = ImageGrasp::new(300.0, 200.0, 0.4, 0.68);
        let back = ImageGrasp::from_features(&g.features(40.0));
        assert!((back.u - g.u).abs() < 1e-9 && (back.v - g.v).abs() < 1e-9);
        assert!((back.angle - g.angle).abs() < 1e-12 && back.depth == g.depth);
    }

    #[test]
    fn a_centred_grasp_approaches_along_the_optical_axis_either_way() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let g = ImageGrasp::new(k.cx, k.cy, 0.0, 0.7);
        for approach in [
            Approach::OpticalAxis,
            Approach::CameraRay,
            Approach::TableNormal,
        ] {
            let t = g.t_camera_grasp(&k, approach, &looking_down(0.7));
            assert!((t.translation - Vector::new(0.0, 0.0, 0.7)).length() < 1e-12);
            assert!((t.rotation * Vector::Z - Vector::Z).length() < 1e-12);
            assert!((t.rotation * Vector::Y - Vector::X).length() < 1e-12);
        }
    }

    #[test]
    fn off_centre_the_camera_ray_tilts_the_approach_and_keeps_a_right_handed_frame() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let g = ImageGrasp::new(k.cx + 200.0, k.cy - 100.0, 0.7, 0.6);
        let ray = g.t_camera_grasp(&k, Approach::CameraRay, &looking_down(0.59));
        let z = ray.rotation * Vector::Z;
        assert!((z - ray.translation.normalize()).length() < 1e-12);
        let (x, y) = (ray.rotation * Vector::X, ray.rotation * Vector::Y);
        assert!(x.dot(y).abs() < 1e-12 && y.dot(z).abs() < 1e-12);
        assert!((x.cross(y) - z).length() < 1e-12);
        // The jaw axis still projects along the grasp's image angle.
        let (u2, v2, _) = k.project(ray.translation + y * 0.01);
        let (u, v, _) = k.project(ray.translation);
        assert!((fold_angle((v2 - v).atan2(u2 - u)) - g.angle).abs() < 1e-3);
        let optical = g.t_camera_grasp(&k, Approach::OpticalAxis, &looking_down(0.59));
        assert!((optical.rotation * Vector::Z - Vector::Z).length() < 1e-12);
    }

    /// A camera looking straight down at a surface `nearest_depth` away.
    fn looking_down(nearest_depth: f64) -> Table {
        Table {
            up: Vector::new(0.0, 0.0, -1.0),
            nearest_depth,
        }
    }

    #[test]
    fn under_a_tilted_camera_the_table_normal_approach_is_vertical_with_the_jaw_in_the_table_plane()
    {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        // The peg's other camera: 16 cm off, 13 degrees off vertical.
        let t_world_camera = crate::render::camera::look_at(
            Vector::new(0.66, 0.0, 0.68),
            Vector::new(0.5, 0.0, 0.0),
        )
        .unwrap();
        let up = t_world_camera.rotation.inverse() * Vector::Z;
        let (nearest, offset) = (0.66, 0.002);
        let g = ImageGrasp::new(k.cx + 60.0, k.cy - 30.0, 0.5, nearest + offset);
        let table = Table {
            up,
            nearest_depth: nearest,
        };
        let t_world_tcp = t_world_camera * g.t_camera_grasp(&k, Approach::TableNormal, &table);
        let (x, y, z) = (
            t_world_tcp.rotation * Vector::X,
            t_world_tcp.rotation * Vector::Y,
            t_world_tcp.rotation * Vector::Z,
        );
        assert!((z - Vector::new(0.0, 0.0, -1.0)).length() < 1e-12, "{z}");
        assert!(
            y.z.abs() < 1e-12,
            "the jaw axis lies in the table plane: {y}"
        );
        assert!((x.cross(y) - z).length() < 1e-12);
        // The TCP: the offset straight down from where the centre's ray meets the surface.
        let surface = t_world_camera * k.back_project(g.u, g.v, nearest);
        assert!((t_world_tcp.translation - (surface - Vector::Z * offset)).length() < 1e-12);
        // The camera ray would have tilted it by the camera's angle.
        let ray = t_world_camera * g.t_camera_grasp(&k, Approach::CameraRay, &table);
        assert!((ray.rotation * Vector::Z).z > -0.99);
        // The jaw still runs along the image angle, seen from the camera.
        let t_camera = g.t_camera_grasp(&k, Approach::TableNormal, &table);
        let (u, v, _) = k.project(t_camera.translation);
        let (u2, v2, _) = k.project(t_camera.translation + t_camera.rotation * Vector::Y * 0.01);
        assert!((fold_angle((v2 - v).atan2(u2 - u)) - g.angle).abs() < 0.05);
    }
}
