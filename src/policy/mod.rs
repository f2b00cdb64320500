//! Grasp planning on a depth image, as gqcnn's cross-entropy policy does it: planar grasps
//! sampled antipodally on the image's depth edges (`sampler`), refined by the cross-entropy
//! method with Gaussian-mixture refits (`cem`), scored by whatever grasp-quality function the
//! caller brings (the GQCNN in the worker; a known function in tests), and carried to a 3D
//! grasp pose in the camera frame.
//!
//! Knows nothing of networks or stages: the quality function is a closure over a batch.

pub mod cem;
pub mod sampler;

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
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Approach {
    /// Along the camera's optical axis (gqcnn's `Grasp2D.pose()`).
    #[default]
    OpticalAxis,
    /// Along the camera ray through the grasp centre, as the paper describes.
    CameraRay,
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

    /// T_camera_grasp: the TCP at the back-projected centre, z the approach, y the jaw axis
    /// (the image axis made orthogonal to the approach), x = y cross z.
    pub fn t_camera_grasp(&self, k: &Intrinsics, approach: Approach) -> Pose3 {
        let centre = k.back_project(self.u, self.v, self.depth);
        let z = match approach {
            Approach::OpticalAxis => Vector::Z,
            Approach::CameraRay => centre.normalize(),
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
        for approach in [Approach::OpticalAxis, Approach::CameraRay] {
            let t = g.t_camera_grasp(&k, approach);
            assert!((t.translation - Vector::new(0.0, 0.0, 0.7)).length() < 1e-12);
            assert!((t.rotation * Vector::Z - Vector::Z).length() < 1e-12);
            assert!((t.rotation * Vector::Y - Vector::X).length() < 1e-12);
        }
    }

    #[test]
    fn off_centre_the_camera_ray_tilts_the_approach_and_keeps_a_right_handed_frame() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let g = ImageGrasp::new(k.cx + 200.0, k.cy - 100.0, 0.7, 0.6);
        let ray = g.t_camera_grasp(&k, Approach::CameraRay);
        let z = ray.rotation * Vector::Z;
        assert!((z - ray.translation.normalize()).length() < 1e-12);
        let (x, y) = (ray.rotation * Vector::X, ray.rotation * Vector::Y);
        assert!(x.dot(y).abs() < 1e-12 && y.dot(z).abs() < 1e-12);
        assert!((x.cross(y) - z).length() < 1e-12);
        // The jaw axis still projects along the grasp's image angle.
        let (u2, v2, _) = k.project(ray.translation + y * 0.01);
        let (u, v, _) = k.project(ray.translation);
        assert!((fold_angle((v2 - v).atan2(u2 - u)) - g.angle).abs() < 1e-3);
        let optical = g.t_camera_grasp(&k, Approach::OpticalAxis);
        assert!((optical.rotation * Vector::Z - Vector::Z).length() < 1e-12);
    }
}
