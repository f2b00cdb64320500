//! Depth sensor noise: Dex-Net's training noise, and a structured-light sensor's axial noise,
//! shadows, disparity steps and dropout (what a PrimeSense or Kinect v1 image has and a
//! renderer's does not).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::random::gaussian;
use crate::spec::invalid::{Checked, at_least, non_negative, positive, within};

/// Which noise to add; all off by default.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Dex-Net: the whole image times one Gamma(shape, 1 / shape) sample (mean 1; 1000 there).
    #[serde(default)]
    pub gamma_shape: Option<f64>,
    /// Dex-Net: with probability `rate`, Gaussian noise of `sigma` (m) drawn on a grid
    /// `grid_factor` times coarser than the image and interpolated up.
    #[serde(default)]
    pub correlated: Option<Correlated>,
    /// Structured-light axial noise, sigma = a + b (z - c)^2 per pixel (Kinect v1: 0.0012,
    /// 0.0019, 0.4).
    #[serde(default)]
    pub axial: Option<Axial>,
    /// A structured-light sensor's holes and steps: the projector's shadow beside each depth
    /// edge, depth quantised in disparity, and pixels that return nothing (`{}`: a PrimeSense).
    /// Applied after the other noise; left out of the key's text while off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured_light: Option<StructuredLight>,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Correlated {
    pub sigma: f64,
    pub rate: f64,
    pub grid_factor: usize,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Axial {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

/// The sensor's geometry as its depth is computed: a projector `baseline_m` beside the IR
/// camera (towards -u, so shadows fall on the +u side of a near edge), disparities in pixels of
/// a `focal_px` camera.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StructuredLight {
    /// Projector to IR camera (m) [default: the Kinect v1's 0.075].
    pub baseline_m: f64,
    /// The IR camera's focal length (px) [default: gqcnn's PrimeSense 525].
    pub focal_px: f64,
    /// The smallest disparity step (px) [default: 1/8, about 1.5 mm at 0.7 m].
    pub disparity_step_px: f64,
    /// The chance that a pixel returns nothing (dark or specular) [default: 0.005].
    pub dropout: f64,
}

impl Default for StructuredLight {
    fn default() -> Self {
        StructuredLight {
            baseline_m: 0.075,
            focal_px: 525.0,
            disparity_step_px: 0.125,
            dropout: 0.005,
        }
    }
}

impl NoiseSpec {
    pub fn validate(&self) -> Checked {
        if let Some(shape) = self.gamma_shape {
            positive("gamma_shape", shape)?;
        }
        if let Some(c) = &self.correlated {
            c.validate().map_err(|e| e.within("correlated"))?;
        }
        if let Some(a) = &self.axial {
            non_negative("axial.a", a.a)?;
            non_negative("axial.b", a.b)?;
            non_negative("axial.c", a.c)?;
        }
        if let Some(l) = &self.structured_light {
            positive("structured_light.baseline_m", l.baseline_m)?;
            positive("structured_light.focal_px", l.focal_px)?;
            non_negative("structured_light.disparity_step_px", l.disparity_step_px)?;
            within("structured_light.dropout", l.dropout, 0.0, 1.0)?;
        }
        Ok(())
    }
}

impl Correlated {
    pub fn validate(&self) -> Checked {
        non_negative("sigma", self.sigma)?;
        within("rate", self.rate, 0.0, 1.0)?;
        at_least("grid_factor", self.grid_factor as u64, 1)
    }
}

/// Adds the noise to a `width` x `height` depth image in place; pixels without depth stay 0.
pub fn apply(
    depth: &mut [f32],
    width: usize,
    height: usize,
    spec: &NoiseSpec,
    rng: &mut ChaCha8Rng,
) {
    if let Some(shape) = spec.gamma_shape {
        let factor = gamma(rng, shape) / shape;
        depth.iter_mut().for_each(|d| *d *= factor as f32);
    }
    if let Some(c) = &spec.correlated {
        if rng.random::<f64>() < c.rate {
            let f = c.grid_factor.max(1);
            let (gw, gh) = (width / f + 2, height / f + 2);
            let grid: Vec<f64> = (0..gw * gh).map(|_| c.sigma * gaussian(rng)).collect();
            for v in 0..height {
                for u in 0..width {
                    let (x, y) = (u as f64 / f as f64, v as f64 / f as f64);
                    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
                    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
                    let g = |i: usize, j: usize| grid[j * gw + i];
                    let n = (g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx) * (1.0 - fy)
                        + (g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx) * fy;
                    let d = &mut depth[v * width + u];
                    if *d > 0.0 {
                        *d += n as f32;
                    }
                }
            }
        }
    }
    if let Some(a) = &spec.axial {
        for d in depth.iter_mut().filter(|d| **d > 0.0) {
            let z = *d as f64;
            *d += ((a.a + a.b * (z - a.c).powi(2)) * gaussian(rng)) as f32;
        }
    }
    if let Some(l) = &spec.structured_light {
        l.apply(depth, width, rng);
    }
}

impl StructuredLight {
    /// f b: a depth of z (m) is a disparity of `fb / z` px.
    fn fb(&self) -> f64 {
        self.focal_px * self.baseline_m
    }

    fn apply(&self, depth: &mut [f32], width: usize, rng: &mut ChaCha8Rng) {
        for row in depth.chunks_mut(width) {
            self.shadow(row);
        }
        for d in depth.iter_mut() {
            // One draw per pixel, hole or not, so the stream does not depend on the image.
            let lost = rng.random::<f64>() < self.dropout;
            *d = if lost || *d <= 0.0 {
                0.0
            } else {
                self.quantised(*d as f64) as f32
            };
        }
    }

    /// Holes where the projector's light cannot reach: a pixel whose projector column
    /// (u + its disparity) lies left of one a nearer pixel on its left already took is in that
    /// pixel's shadow. The band is f b (1/z_near - 1/z_far) px wide.
    fn shadow(&self, row: &mut [f32]) {
        let mut reach = f64::NEG_INFINITY;
        for (u, d) in row.iter_mut().enumerate() {
            if *d <= 0.0 {
                continue;
            }
            let column = u as f64 + self.fb() / *d as f64;
            if column < reach {
                *d = 0.0;
            } else {
                reach = column;
            }
        }
    }

    /// The depth whose disparity is `z`'s rounded to the sensor's step.
    fn quantised(&self, z: f64) -> f64 {
        if self.disparity_step_px == 0.0 {
            return z;
        }
        let steps = (self.fb() / z / self.disparity_step_px).round().max(1.0);
        self.fb() / (steps * self.disparity_step_px)
    }
}

/// Gamma(shape, 1) by Marsaglia and Tsang (shape >= 1; smaller shapes use the boost
/// Gamma(k) = Gamma(k + 1) U^(1/k)).
fn gamma(rng: &mut ChaCha8Rng, shape: f64) -> f64 {
    if shape < 1.0 {
        return gamma(rng, shape + 1.0) * rng.random::<f64>().powf(1.0 / shape);
    }
    let d = shape - 1.0 / 3.0;
    let c = 1.0 / (9.0 * d).sqrt();
    loop {
        let x = gaussian(rng);
        let v = (1.0 + c * x).powi(3);
        if v <= 0.0 {
            continue;
        }
        let u: f64 = 1.0 - rng.random::<f64>();
        if u.ln() < 0.5 * x * x + d - d * v + d * v.ln() {
            return d * v;
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn gamma_samples_have_the_right_mean_and_spread() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let xs: Vec<f64> = (0..20_000)
            .map(|_| gamma(&mut rng, 1000.0) / 1000.0)
            .collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!((mean - 1.0).abs() < 1e-3, "{mean}");
        assert!(
            (var.sqrt() - 1000f64.sqrt() / 1000.0).abs() < 2e-3,
            "{}",
            var.sqrt()
        );
    }

    #[test]
    fn axial_noise_grows_with_depth_and_empty_pixels_stay_empty() {
        let spec = NoiseSpec {
            axial: Some(Axial {
                a: 0.0012,
                b: 0.0019,
                c: 0.4,
            }),
            ..NoiseSpec::default()
        };
        let spread = |z: f32| {
            let mut d = vec![z; 20_000];
            apply(&mut d, 200, 100, &spec, &mut ChaCha8Rng::seed_from_u64(2));
            let m = d.iter().map(|x| *x as f64).sum::<f64>() / d.len() as f64;
            (d.iter().map(|x| (*x as f64 - m).powi(2)).sum::<f64>() / d.len() as f64).sqrt()
        };
        assert!((spread(0.4) - 0.0012).abs() < 1e-4, "{}", spread(0.4));
        assert!((spread(1.4) - 0.0031).abs() < 2e-4, "{}", spread(1.4));
        let mut empty = vec![0.0f32; 100];
        apply(&mut empty, 10, 10, &spec, &mut ChaCha8Rng::seed_from_u64(3));
        assert!(empty.iter().all(|d| *d == 0.0));
    }

    #[test]
    fn structured_light_shadows_the_far_side_of_an_edge_by_the_parallax() {
        let light = StructuredLight {
            dropout: 0.0,
            disparity_step_px: 0.0,
            ..StructuredLight::default()
        };
        // A block at 0.6 m over a table at 0.7 m: f b (1/0.6 - 1/0.7) = 9.4 px of shadow
        // behind its last pixel, 49.
        let mut row: Vec<f32> = (0..100)
            .map(|u| if (30..50).contains(&u) { 0.6 } else { 0.7 })
            .collect();
        light.shadow(&mut row);
        let holes: Vec<usize> = (0..100).filter(|&u| row[u] == 0.0).collect();
        assert_eq!(holes, (50..59).collect::<Vec<_>>());
        // Nothing left of the block or on it is lost.
        assert!(row[..50].iter().all(|&d| d > 0.0));
    }

    #[test]
    fn structured_light_steps_grow_with_the_square_of_depth() {
        let light = StructuredLight::default();
        let step = |z: f64| {
            let d = light.fb() / z;
            light.fb() / (d - light.disparity_step_px) - light.fb() / d
        };
        // About 1.6 mm at 0.7 m, four times that at 1.4 m.
        assert!((step(0.7) - 0.00157).abs() < 5e-5, "{}", step(0.7));
        assert!((step(1.4) / step(0.7) - 4.0).abs() < 0.05);
        let q = light.quantised(0.7013);
        assert_eq!(light.quantised(q), q);
        assert!((q - 0.7013).abs() <= step(0.7) / 2.0 + 1e-9);
    }

    #[test]
    fn structured_light_drops_about_its_rate_of_pixels() {
        let spec = NoiseSpec {
            structured_light: Some(StructuredLight {
                dropout: 0.05,
                ..StructuredLight::default()
            }),
            ..NoiseSpec::default()
        };
        let mut d = vec![0.7f32; 640 * 480];
        apply(&mut d, 640, 480, &spec, &mut ChaCha8Rng::seed_from_u64(5));
        let lost = d.iter().filter(|&&z| z == 0.0).count() as f64 / d.len() as f64;
        assert!((lost - 0.05).abs() < 0.003, "{lost}");
    }

    #[test]
    fn correlated_noise_is_smooth() {
        let spec = NoiseSpec {
            correlated: Some(Correlated {
                sigma: 0.005,
                rate: 1.0,
                grid_factor: 4,
            }),
            ..NoiseSpec::default()
        };
        let mut d = vec![0.7f32; 640 * 480];
        apply(&mut d, 640, 480, &spec, &mut ChaCha8Rng::seed_from_u64(4));
        // Neighbouring pixels differ far less than the noise itself (white noise: about 1.1x).
        let step = d
            .windows(2)
            .map(|w| (w[1] - w[0]).abs() as f64)
            .sum::<f64>()
            / d.len() as f64;
        let spread =
            (d.iter().map(|x| (*x as f64 - 0.7).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
        assert!(spread > 0.002 && step < spread / 2.0, "{spread} {step}");
    }
}
