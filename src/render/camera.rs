//! Pinhole cameras: intrinsics, extrinsics (T_world_camera), projection.
//!
//! The camera frame is OpenCV's: x right, y down, z along the optical axis; pixel (u, v) has u
//! along x and v along y, (0, 0) the top-left pixel's centre.

use anyhow::{Result, bail};
use parry3d_f64::math::{Mat3, Pose3, Rot3, Vector};
use serde::{Deserialize, Serialize};

use crate::scene::PoseSpec;

#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

/// Intrinsics as written: a preset by name, or explicit values.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum IntrinsicsSpec {
    /// gqcnn's PrimeSense calibration: fx = fy = 525, cx = 319.5, cy = 239.5, 640 x 480.
    Primesense,
    Explicit(Intrinsics),
}

impl IntrinsicsSpec {
    pub fn resolve(&self) -> Result<Intrinsics> {
        let k = match self {
            IntrinsicsSpec::Primesense => Intrinsics {
                fx: 525.0,
                fy: 525.0,
                cx: 319.5,
                cy: 239.5,
                width: 640,
                height: 480,
            },
            IntrinsicsSpec::Explicit(k) => *k,
        };
        if !(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite()) {
            bail!(
                "focal lengths must be positive, got fx = {}, fy = {}",
                k.fx,
                k.fy
            );
        }
        if k.width == 0 || k.height == 0 {
            bail!("the image must have pixels, got {} x {}", k.width, k.height);
        }
        Ok(k)
    }
}

/// Where the camera is: a pose, or a position looking at a point.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ExtrinsicsSpec {
    /// T_world_camera.
    Pose(PoseSpec),
    LookAt {
        position: [f64; 3],
        target: [f64; 3],
    },
}

impl ExtrinsicsSpec {
    /// T_world_camera, checked to look down at the table (the plane z = 0).
    pub fn resolve(&self) -> Result<Pose3> {
        let t_world_camera = match self {
            ExtrinsicsSpec::Pose(p) => p.to_pose(),
            ExtrinsicsSpec::LookAt { position, target } => {
                look_at(Vector::from(*position), Vector::from(*target))?
            }
        };
        let axis = t_world_camera.rotation * Vector::Z;
        if t_world_camera.translation.z <= 0.0 || axis.z >= -1e-6 {
            bail!(
                "the camera at {:?} looks along {:?}, away from the table (z = 0): it must be above the table and look down",
                t_world_camera.translation.to_array(),
                axis.to_array()
            );
        }
        Ok(t_world_camera)
    }
}

impl ExtrinsicsSpec {
    /// The same setup moved by up to `position` (and its look-at point by up to `target`) per
    /// axis, uniformly.
    pub fn jittered(&self, position: f64, target: f64, rng: &mut impl rand::Rng) -> ExtrinsicsSpec {
        let mut shake = |p: [f64; 3], r: f64| p.map(|x| x + r * (2.0 * rng.random::<f64>() - 1.0));
        match self {
            ExtrinsicsSpec::Pose(p) => ExtrinsicsSpec::Pose(PoseSpec {
                position: shake(p.position, position),
                ..p.clone()
            }),
            ExtrinsicsSpec::LookAt {
                position: eye,
                target: at,
            } => ExtrinsicsSpec::LookAt {
                position: shake(*eye, position),
                target: shake(*at, target),
            },
        }
    }
}

/// A camera at `eye` whose optical axis passes through `target`, image "up" towards world +z
/// (or +x when looking straight down).
pub fn look_at(eye: Vector, target: Vector) -> Result<Pose3> {
    let z = target - eye;
    if z.length() < 1e-9 {
        bail!("the camera position and its look-at point coincide");
    }
    let z = z.normalize();
    let up = if z.cross(Vector::Z).length() > 1e-6 {
        Vector::Z
    } else {
        Vector::NEG_X
    };
    let x = z.cross(up).normalize();
    let y = z.cross(x);
    Ok(Pose3::from_parts(
        eye,
        Rot3::from_mat3(&Mat3::from_cols(x, y, z)),
    ))
}

impl Intrinsics {
    /// Pixel coordinates and depth of a point in the camera frame (depth along the optical axis).
    pub fn project(&self, p_camera: Vector) -> (f64, f64, f64) {
        (
            self.fx * p_camera.x / p_camera.z + self.cx,
            self.fy * p_camera.y / p_camera.z + self.cy,
            p_camera.z,
        )
    }

    /// The camera-frame point at pixel (u, v) and depth z.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector {
        Vector::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_then_back_project_returns_the_point() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        for p in [
            Vector::new(0.1, -0.05, 0.7),
            Vector::new(-0.3, 0.2, 1.3),
            Vector::new(0.0, 0.0, 0.5),
        ] {
            let (u, v, z) = k.project(p);
            assert!((k.back_project(u, v, z) - p).length() < 1e-6);
        }
        let (u, v, _) = k.project(Vector::new(0.0, 0.0, 1.0));
        assert_eq!((u, v), (319.5, 239.5));
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let t = look_at(Vector::new(0.5, 0.0, 0.7), Vector::new(0.5, 0.1, 0.0)).unwrap();
        let axis = t.rotation * Vector::Z;
        assert!((axis - (Vector::new(0.0, 0.1, -0.7)).normalize()).length() < 1e-12);
        // Image x is horizontal.
        assert!((t.rotation * Vector::X).z.abs() < 1e-12);
        let down = look_at(Vector::new(0.0, 0.0, 1.0), Vector::ZERO).unwrap();
        assert!(((down.rotation * Vector::Z) - Vector::NEG_Z).length() < 1e-12);
    }

    #[test]
    fn bad_cameras_are_rejected() {
        let err = IntrinsicsSpec::Explicit(Intrinsics {
            fx: 0.0,
            fy: 525.0,
            cx: 0.0,
            cy: 0.0,
            width: 10,
            height: 10,
        })
        .resolve()
        .unwrap_err();
        assert!(
            err.to_string().contains("focal lengths must be positive"),
            "{err}"
        );
        let away = ExtrinsicsSpec::LookAt {
            position: [0.0, 0.0, 0.5],
            target: [0.0, 0.0, 1.0],
        };
        assert!(
            away.resolve()
                .unwrap_err()
                .to_string()
                .contains("away from the table")
        );
        let below = ExtrinsicsSpec::LookAt {
            position: [0.0, 0.0, -0.5],
            target: [0.0, 0.0, -1.0],
        };
        assert!(below.resolve().is_err());
    }
}
