//! gqcnn's antipodal depth-image grasp sampler: depth edges of the smoothed, downsampled image,
//! their normals from the image gradient, and pixel pairs whose normals oppose within the
//! friction cone, closer than the gripper's width.

use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::ImageGrasp;
use crate::grasp::gripper::TCP_DEPTH_REACH;
use crate::render::camera::Intrinsics;
use crate::spec::invalid::{Checked, at_least, expect, non_negative, ordered, positive};

/// The sampler's settings; the defaults are Dex-Net 2.0's policy configuration.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerSpec {
    /// Coulomb friction of the antipodality test.
    pub friction: f64,
    /// A pixel is an edge where the smoothed depth changes by more than this per (downsampled)
    /// pixel (m).
    pub depth_grad_threshold: f64,
    /// Gaussian smoothing before the gradient (downsampled pixels).
    pub smoothing_sigma_px: f64,
    /// Edges are found on the image shrunk by this factor.
    pub downsample: usize,
    /// Antipodal pairs tried before giving up on the requested number of grasps.
    pub max_rejection_samples: usize,
    /// Grasp centres keep this far from the image's border (px).
    pub border_px: f64,
    /// The grasp depth: the nearest depth along the jaw line plus a uniform offset in this
    /// range (m).
    pub depth_offsets_m: [f64; 2],
    /// The widest grasp the sampler proposes (m, at the nearest depth in view).
    pub gripper_width_m: f64,
}

impl Default for SamplerSpec {
    fn default() -> Self {
        SamplerSpec {
            friction: 0.8,
            depth_grad_threshold: 0.0025,
            smoothing_sigma_px: 1.0,
            downsample: 2,
            max_rejection_samples: 4000,
            border_px: 45.0,
            depth_offsets_m: [0.005, 0.04],
            gripper_width_m: 0.05,
        }
    }
}

impl SamplerSpec {
    /// Each setting in its range, named by its key under the sampler's section.
    pub fn validate(&self) -> Checked {
        positive("friction", self.friction)?;
        positive("depth_grad_threshold", self.depth_grad_threshold)?;
        non_negative("smoothing_sigma_px", self.smoothing_sigma_px)?;
        at_least("downsample", self.downsample as u64, 1)?;
        non_negative("border_px", self.border_px)?;
        ordered("depth_offsets_m", self.depth_offsets_m)?;
        let [lo, hi] = self.depth_offsets_m;
        let [min, max] = TCP_DEPTH_REACH;
        expect("depth_offsets_m", lo >= min && hi <= max, || {
            format!(
                "must lie within the hand's reach, {min:.4} to {max:.3} m under the nearest surface \
                 (the fingertips end 8.8 mm past the TCP, the fingers are 53.8 mm long), got \
                 {:?}",
                self.depth_offsets_m
            )
        })?;
        positive("gripper_width_m", self.gripper_width_m)
    }
}

/// A depth image with the pixels the part covers, row-major.
pub struct DepthView<'a> {
    pub width: usize,
    pub height: usize,
    pub depth: &'a [f32],
    /// Pixels that see the part; `None` lets grasps fall anywhere.
    pub mask: Option<&'a [bool]>,
}

impl DepthView<'_> {
    pub fn in_mask(&self, u: f64, v: f64) -> bool {
        let (iu, iv) = (u.round(), v.round());
        if iu < 0.0 || iv < 0.0 || iu >= self.width as f64 || iv >= self.height as f64 {
            return false;
        }
        self.mask
            .is_none_or(|m| m[iv as usize * self.width + iu as usize])
    }

    /// Whether a grasp centre is far enough inside the image and on the part.
    pub fn admits(&self, g: &ImageGrasp, border: f64) -> bool {
        g.u >= border
            && g.v >= border
            && g.u < self.width as f64 - border
            && g.v < self.height as f64 - border
            && g.depth.is_finite()
            && g.depth > 0.0
            && self.in_mask(g.u, g.v)
    }

    fn at(&self, x: usize, y: usize) -> f32 {
        self.depth[y * self.width + x]
    }
}

/// A 640 x 480 view, for tests.
#[cfg(test)]
pub(crate) fn vga_view<'a>(depth: &'a [f32], mask: Option<&'a [bool]>) -> DepthView<'a> {
    DepthView {
        width: 640,
        height: 480,
        depth,
        mask,
    }
}

/// An edge pixel (full-resolution coordinates) and its outward normal in the image.
#[derive(Clone, Copy, Debug)]
struct Edge {
    p: [f64; 2],
    n: [f64; 2],
}

/// The widest jaw in pixels at the nearest depth the part shows.
pub fn max_width_px(view: &DepthView, k: &Intrinsics, width_m: f64) -> f64 {
    let nearest = (0..view.height)
        .flat_map(|y| (0..view.width).map(move |x| (x, y)))
        .filter(|&(x, y)| view.mask.is_none_or(|m| m[y * view.width + x]))
        .map(|(x, y)| view.at(x, y))
        .filter(|d| d.is_finite() && *d > 0.0)
        .fold(f32::INFINITY, f32::min);
    width_m * k.fx / f64::from(nearest)
}

/// Up to `n` antipodal planar grasps, drawn with `rng`.
pub fn sample(
    view: &DepthView,
    k: &Intrinsics,
    spec: &SamplerSpec,
    n: usize,
    rng: &mut impl Rng,
) -> Vec<ImageGrasp> {
    let max_width = max_width_px(view, k, spec.gripper_width_m);
    sample_within(view, max_width, spec, n, rng, &mut |_| true)
}

/// [`sample`] with the widest jaw (px) known (the policy needs it again for its features),
/// keeping only the grasps `keep` admits (the policy's hand check).
pub fn sample_within(
    view: &DepthView,
    max_width: f64,
    spec: &SamplerSpec,
    n: usize,
    rng: &mut impl Rng,
    keep: &mut dyn FnMut(&ImageGrasp) -> bool,
) -> Vec<ImageGrasp> {
    let edges = edges(view, spec);
    let cos_cone = spec.friction.atan().cos();
    let mut pairs = Vec::new();
    for (i, a) in edges.iter().enumerate() {
        for b in &edges[i + 1..] {
            let d = [a.p[0] - b.p[0], a.p[1] - b.p[1]];
            let dist = d[0].hypot(d[1]);
            if dist <= 0.0 || dist >= max_width || dot(a.n, b.n) >= -cos_cone {
                continue;
            }
            // a's normal along a - b and b's along b - a, each inside the friction cone.
            let v = [d[0] / dist, d[1] / dist];
            if dot(a.n, v) > cos_cone && -dot(b.n, v) > cos_cone {
                pairs.push((a.p, b.p));
            }
        }
    }
    pairs.shuffle(rng);
    let mut grasps = Vec::with_capacity(n);
    for (a, b) in pairs.into_iter().take(spec.max_rejection_samples) {
        if grasps.len() >= n {
            break;
        }
        let (u, v) = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0);
        let Some(nearest) = nearest_depth_along(view, a, b) else {
            continue;
        };
        let [lo, hi] = spec.depth_offsets_m;
        let depth = nearest + lo + (hi - lo) * rng.random::<f64>();
        let g = ImageGrasp::new(u, v, (b[1] - a[1]).atan2(b[0] - a[0]), depth);
        if view.admits(&g, spec.border_px) && keep(&g) {
            grasps.push(g);
        }
    }
    grasps
}

/// Whether a grasp's depth lies within the offsets under the nearest surface on its jaw line
/// (`width_px` long): the depths the sampler itself proposes there.
pub fn depth_admissible(
    view: &DepthView,
    g: &ImageGrasp,
    width_px: f64,
    spec: &SamplerSpec,
) -> bool {
    let [lo, hi] = spec.depth_offsets_m;
    nearest_depth_on_jaw(view, g, width_px)
        .is_some_and(|n| g.depth >= n + lo - 1e-9 && g.depth <= n + hi + 1e-9)
}

/// Each grasp's TCP depth under the nearest surface on its jaw line (the policy's jaw: the
/// gripper's widest opening at the part's nearest depth), as the sampler's offsets measure
/// it; grasps whose jaw line shows no surface are left out.
pub fn depth_offsets(
    view: &DepthView,
    k: &Intrinsics,
    gripper_width_m: f64,
    grasps: &[ImageGrasp],
) -> Vec<f64> {
    let width_px = max_width_px(view, k, gripper_width_m);
    grasps
        .iter()
        .filter_map(|g| nearest_depth_on_jaw(view, g, width_px).map(|n| g.depth - n))
        .collect()
}

/// The lowest and highest of `offsets`, none for none.
pub fn offset_range(offsets: &[f64]) -> Option<[f64; 2]> {
    let lo = offsets.iter().copied().reduce(f64::min)?;
    let hi = offsets.iter().copied().reduce(f64::max)?;
    Some([lo, hi])
}

/// The nearest surface's depth on a grasp's jaw line (`width_px` long): what its depth offset
/// is measured from.
pub fn nearest_depth_on_jaw(view: &DepthView, g: &ImageGrasp, width_px: f64) -> Option<f64> {
    let f = g.features(width_px);
    nearest_depth_along(view, [f[0], f[1]], [f[2], f[3]])
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The smallest valid depth on the segment between two pixels.
fn nearest_depth_along(view: &DepthView, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
    let clamp = |p: [f64; 2]| {
        [
            p[0].clamp(0.0, (view.width - 1) as f64),
            p[1].clamp(0.0, (view.height - 1) as f64),
        ]
    };
    let (a, b) = (clamp(a), clamp(b));
    let steps = (a[0] - b[0]).hypot(a[1] - b[1]).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|s| {
            let t = s as f64 / steps as f64;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            view.at(x.round() as usize, y.round() as usize)
        })
        .filter(|d| d.is_finite() && *d > 0.0)
        .map(f64::from)
        .reduce(f64::min)
}

/// Edge pixels of the downsampled, smoothed image, on the part when there is a mask.
fn edges(view: &DepthView, spec: &SamplerSpec) -> Vec<Edge> {
    let f = spec.downsample.max(1);
    let (w, h) = (view.width / f, view.height / f);
    if w < 3 || h < 3 {
        return Vec::new();
    }
    // Block means; invalid pixels (0, NaN) do not count.
    let mut small = vec![0.0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut sum, mut count) = (0.0, 0);
            for dy in 0..f {
                for dx in 0..f {
                    let d = view.at(x * f + dx, y * f + dy);
                    if d.is_finite() && d > 0.0 {
                        sum += f64::from(d);
                        count += 1;
                    }
                }
            }
            small[y * w + x] = if count > 0 { sum / count as f64 } else { 0.0 };
        }
    }
    let smooth = gaussian_blur(&small, w, h, spec.smoothing_sigma_px);
    let mut out = Vec::new();
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let gx = (smooth[y * w + x + 1] - smooth[y * w + x - 1]) / 2.0;
            let gy = (smooth[(y + 1) * w + x] - smooth[(y - 1) * w + x]) / 2.0;
            let g = gx.hypot(gy);
            if g <= spec.depth_grad_threshold {
                continue;
            }
            let p = [(x * f) as f64, (y * f) as f64];
            if !view.in_mask(p[0], p[1]) {
                continue;
            }
            // Depth grows away from the part: the gradient is the outward normal.
            out.push(Edge {
                p,
                n: [gx / g, gy / g],
            });
        }
    }
    out
}

/// A separable Gaussian blur with clamped borders; sigma 0 leaves the image as it is.
fn gaussian_blur(image: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return image.to_vec();
    }
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut dst = vec![0.0; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut acc = 0.0;
                for (i, kv) in (-radius..=radius).zip(&kernel) {
                    let (sx, sy) = if horizontal {
                        ((x + i).clamp(0, w as isize - 1), y)
                    } else {
                        (x, (y + i).clamp(0, h as isize - 1))
                    };
                    acc += kv * src[sy as usize * w + sx as usize];
                }
                dst[y as usize * w + x as usize] = acc / total;
            }
        }
        dst
    };
    pass(&pass(image, true), false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::IntrinsicsSpec;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A 640 x 480 table at 0.7 m with a box top at 0.68 m: `half` px either side of the centre
    /// along u, 40 px along v.
    fn bar_image(half_u: usize) -> (Vec<f32>, Vec<bool>) {
        let (w, h) = (640, 480);
        let mut depth = vec![0.7f32; w * h];
        let mut mask = vec![false; w * h];
        for y in 200..280 {
            for x in 320 - half_u..320 + half_u {
                depth[y * w + x] = 0.68;
                mask[y * w + x] = true;
            }
        }
        (depth, mask)
    }

    #[test]
    fn grasps_on_a_bar_close_across_it_on_top_of_it() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = bar_image(10);
        let view = vga_view(&depth, Some(&mask));
        let spec = SamplerSpec::default();
        let grasps = sample(&view, &k, &spec, 100, &mut ChaCha8Rng::seed_from_u64(1));
        assert!(grasps.len() >= 50, "{}", grasps.len());
        for g in &grasps {
            // 20 px across, 80 px along: a 0.05 m jaw spans at most ~39 px, so only across.
            assert!(g.angle.abs() < 0.8f64.atan() + 0.05, "{g:?}");
            assert!((308.0..=332.0).contains(&g.u) && (200.0..280.0).contains(&g.v));
            assert!(g.depth >= 0.68 + 0.005 - 1e-6 && g.depth <= 0.68 + 0.04 + 1e-6);
        }
        let again = sample(&view, &k, &spec, 100, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(grasps, again);
    }

    #[test]
    fn a_bar_wider_than_the_gripper_has_no_grasps_across() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        // 100 px wide and 80 px long at 0.68 m: 0.13 m by 0.10 m, wider than a 0.05 m jaw.
        let (depth, mask) = bar_image(50);
        let view = vga_view(&depth, Some(&mask));
        let grasps = sample(
            &view,
            &k,
            &SamplerSpec::default(),
            100,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert!(grasps.is_empty(), "{grasps:?}");
    }

    #[test]
    fn depths_are_admissible_only_within_the_offsets_under_the_jaw_line() {
        let (depth, mask) = bar_image(10);
        let view = vga_view(&depth, Some(&mask));
        let spec = SamplerSpec::default();
        let at = |d: f64| ImageGrasp::new(320.0, 240.0, 0.0, d);
        assert!(depth_admissible(&view, &at(0.69), 38.0, &spec));
        assert!(!depth_admissible(&view, &at(0.68), 38.0, &spec));
        assert!(!depth_admissible(&view, &at(0.73), 38.0, &spec));
    }

    #[test]
    fn training_offsets_are_measured_as_the_sampler_measures_them() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = bar_image(10);
        let view = vga_view(&depth, Some(&mask));
        // Across the bar top (0.68 m), 1 and 3 mm under it.
        let grasps = [
            ImageGrasp::new(320.0, 240.0, 0.0, 0.681),
            ImageGrasp::new(320.0, 220.0, 0.1, 0.683),
        ];
        let offsets = depth_offsets(&view, &k, 0.05, &grasps);
        assert_eq!(offsets.len(), 2);
        assert!((offsets[0] - 0.001).abs() < 1e-6 && (offsets[1] - 0.003).abs() < 1e-6);
        let range = offset_range(&offsets).unwrap();
        assert!((range[0] - 0.001).abs() < 1e-6 && (range[1] - 0.003).abs() < 1e-6);
        // The sampler then proposes exactly these depths.
        let spec = SamplerSpec {
            depth_offsets_m: range,
            ..SamplerSpec::default()
        };
        let width_px = max_width_px(&view, &k, 0.05);
        for g in &grasps {
            assert!(depth_admissible(&view, g, width_px, &spec));
        }
        assert_eq!(offset_range(&[]), None);
    }

    #[test]
    fn a_flat_image_has_no_edges() {
        let depth = vec![0.7f32; 64 * 48];
        let view = DepthView {
            width: 64,
            height: 48,
            depth: &depth,
            mask: None,
        };
        assert!(edges(&view, &SamplerSpec::default()).is_empty());
    }

    #[test]
    fn bad_settings_are_named() {
        let spec = SamplerSpec {
            depth_offsets_m: [0.04, 0.005],
            ..SamplerSpec::default()
        };
        assert_eq!(spec.validate().unwrap_err().path, "depth_offsets_m");
    }
}
