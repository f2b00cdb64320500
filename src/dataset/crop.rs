//! Grasp-centred, grasp-aligned depth crops (Dex-Net 2.0's `depth_ims_tf_table`).

use anyhow::{Result, bail};

/// The output side of every crop.
pub const CROP_OUT: usize = 32;

/// A depth image, row-major.
pub struct DepthImage<'a> {
    pub width: usize,
    pub height: usize,
    pub depth: &'a [f32],
}

impl DepthImage<'_> {
    /// Bilinear depth at (u, v), clamped to the image.
    fn sample(&self, u: f64, v: f64) -> f32 {
        let u = u.clamp(0.0, (self.width - 1) as f64);
        let v = v.clamp(0.0, (self.height - 1) as f64);
        let (u0, v0) = (u.floor() as usize, v.floor() as usize);
        let (u1, v1) = ((u0 + 1).min(self.width - 1), (v0 + 1).min(self.height - 1));
        let (fu, fv) = ((u - u0 as f64) as f32, (v - v0 as f64) as f32);
        let at = |x: usize, y: usize| self.depth[y * self.width + x];
        let top = at(u0, v0) * (1.0 - fu) + at(u1, v0) * fu;
        let bottom = at(u0, v1) * (1.0 - fu) + at(u1, v1) * fu;
        top * (1.0 - fv) + bottom * fv
    }
}

/// Checks that a `crop` px square fits the image.
pub fn check_crop(crop: usize, width: usize, height: usize) -> Result<()> {
    if crop < CROP_OUT || crop > width.min(height) {
        bail!(
            "crop size {crop} px must be between {CROP_OUT} and the image's smaller side ({} px)",
            width.min(height)
        );
    }
    Ok(())
}

/// The `crop` px square around (u, v), turned so that image angle `angle` (the grasp axis)
/// becomes the crop's +x, resampled to 32 x 32: translation, rotation, crop and resize in one
/// bilinear pass.
pub fn grasp_crop(image: &DepthImage, u: f64, v: f64, angle: f64, crop: usize) -> Vec<f32> {
    let scale = crop as f64 / CROP_OUT as f64;
    let (s, c) = angle.sin_cos();
    let half = CROP_OUT as f64 / 2.0;
    let mut out = Vec::with_capacity(CROP_OUT * CROP_OUT);
    for i in 0..CROP_OUT {
        for j in 0..CROP_OUT {
            let (x, y) = (
                (j as f64 + 0.5 - half) * scale,
                (i as f64 + 0.5 - half) * scale,
            );
            out.push(image.sample(u + c * x - s * y, v + s * x + c * y));
        }
    }
    out
}

/// The 12 negatives beside each grasp: the same centre turned by +-15, +-30, ..., +-90 degrees.
pub fn negative_offsets_deg() -> [f64; 12] {
    let mut out = [0.0; 12];
    for k in 0..6 {
        out[2 * k] = 15.0 * (k + 1) as f64;
        out[2 * k + 1] = -15.0 * (k + 1) as f64;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Depth 0.6 on one side of a line through (320, 240) along image angle `theta`, 0.7 beyond.
    fn edge_image(theta: f64) -> Vec<f32> {
        let (s, c) = theta.sin_cos();
        (0..480 * 640)
            .map(|i| {
                let (u, v) = ((i % 640) as f64 - 320.0, (i / 640) as f64 - 240.0);
                if -s * u + c * v < 0.0 { 0.6 } else { 0.7 }
            })
            .collect()
    }

    #[test]
    fn an_edge_along_the_grasp_axis_comes_out_horizontal() {
        for theta_deg in [0.0f64, 23.0, 90.0, 137.0, -60.0] {
            let theta = theta_deg.to_radians();
            let depth = edge_image(theta);
            let image = DepthImage {
                width: 640,
                height: 480,
                depth: &depth,
            };
            let crop = grasp_crop(&image, 320.0, 240.0, theta, 128);
            for i in 0..CROP_OUT {
                for j in 0..CROP_OUT {
                    let want = if i < 15 {
                        0.6
                    } else if i > 16 {
                        0.7
                    } else {
                        continue;
                    };
                    assert!(
                        (crop[i * CROP_OUT + j] - want).abs() < 1e-6,
                        "theta {theta_deg}: row {i} col {j}: {}",
                        crop[i * CROP_OUT + j]
                    );
                }
            }
        }
    }

    #[test]
    fn twelve_negatives_at_fifteen_degree_steps() {
        let n = negative_offsets_deg();
        assert_eq!(n.len(), 12);
        let mut sorted = n.to_vec();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(
            sorted,
            [
                -90.0, -75.0, -60.0, -45.0, -30.0, -15.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0
            ]
        );
    }

    #[test]
    fn a_crop_larger_than_the_image_is_rejected() {
        assert!(check_crop(128, 640, 480).is_ok());
        let err = check_crop(600, 640, 480).unwrap_err();
        assert!(err.to_string().contains("smaller side (480 px)"), "{err}");
    }
}
