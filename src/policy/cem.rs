//! gqcnn's `CrossEntropyRobustGraspingPolicy`: antipodal seeds, then a few rounds of scoring
//! every candidate in one batch, fitting a Gaussian mixture to the best quarter (in normalised
//! jaw-end-and-depth features) and drawing the next candidates from it; the best grasp of the
//! last round is the plan.
//!
//! One departure from gqcnn: a draw is kept only when its depth lies within the sampler's
//! offsets under the nearest surface on its jaw line. Without it the mixture walks the depth
//! off the range any training grasp had, where the networks extrapolate: on the peg the
//! fine-tuned network rated a TCP at the table's depth (fingertips 9 mm into it) 0.9999.
//!
//! A second one: gqcnn fits its mixtures with scikit-learn, which warns and keeps its last EM
//! iterate when EM does not converge. linfa returns an error and no model instead, so a failed
//! fit steps down a ladder (the covariances regularised harder, then fewer components, then
//! one Gaussian around the elite, which cannot fail) and the plan records each step down.

use anyhow::{Result, bail};
use linfa::DatasetBase;
use linfa::traits::Fit as _;
use linfa_clustering::GaussianMixtureModel;
use linfa_linalg::cholesky::Cholesky;
use ndarray::{Array2, ArrayView1};
use parry3d_f64::math::Vector;
use rand::Rng;
use rand_xoshiro::Xoshiro256Plus;
use rand_xoshiro::rand_core::SeedableRng as _;
use serde::{Deserialize, Serialize};

use super::hand::HandCheck;
use super::sampler::{self, DepthView};
use super::spec::PolicySpec;
use super::{Approach, ImageGrasp};
use crate::random::gaussian;
use crate::render::camera::Intrinsics;

/// The planned grasp with its predicted quality, and what planning it took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub grasp: ImageGrasp,
    pub quality: f32,
    /// Candidates the quality function scored, over all rounds.
    pub scored: usize,
    pub seeds: usize,
    /// The rounds whose mixture could not be fit as asked.
    pub fallbacks: Vec<Fallback>,
    /// Candidates the hand check refused (seeds and draws), with `hand` set.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub refused_by_hand: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// A round whose requested mixture failed to fit, what failed and what was drawn from instead.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fallback {
    /// 0 for the round after the seeds.
    pub round: usize,
    pub elite: usize,
    /// Each failed fit, as `k components, reg_covar r: why`.
    pub failed: Vec<String>,
    pub used: Fit,
}

/// What a round's candidates were drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fit {
    Mixture {
        components: usize,
        reg_covar: f64,
    },
    /// One Gaussian with the elite's per-feature spread: Dex-Net's cross-entropy method with a
    /// single component, which needs no EM.
    AroundElite {
        reg_covar: f64,
    },
}

impl std::fmt::Display for Fit {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Fit::Mixture {
                components,
                reg_covar,
            } => write!(f, "{components} components, reg_covar {reg_covar}"),
            Fit::AroundElite { reg_covar } => {
                write!(f, "one Gaussian around the elite, reg_covar {reg_covar}")
            }
        }
    }
}

/// Plans one grasp on `view`, scoring candidates with `quality` (one call per round, all of
/// the round's candidates at once); `table_up` is the table's normal in the camera frame,
/// which the hand check needs for the table-normal approach. `None` when the image offers no
/// antipodal grasp (none the hand can execute, with the hand check).
pub fn plan(
    view: &DepthView,
    k: &Intrinsics,
    spec: &PolicySpec,
    table_up: Option<Vector>,
    rng: &mut impl Rng,
    quality: &mut dyn FnMut(&[ImageGrasp]) -> Result<Vec<f32>>,
) -> Result<Option<Plan>> {
    let masked;
    let view = if spec.segmask {
        view
    } else {
        masked = DepthView {
            mask: None,
            ..*view
        };
        &masked
    };
    let width_px = sampler::max_width_px(view, k, spec.sampler.gripper_width_m);
    let hand = match (&spec.hand, table_up, spec.approach) {
        (None, ..) => None,
        (Some(_), None, Approach::TableNormal) => bail!(
            "the hand check with the table-normal approach needs the table's normal (the \
             camera's pose, or a plane fitted to the image), and the frame has neither"
        ),
        (Some(h), up, approach) => Some(HandCheck {
            spec: h,
            intrinsics: k,
            approach,
            table_up: up.unwrap_or(super::table::FACING_THE_CAMERA),
            width_px,
        }),
    };
    let mut refused_by_hand = 0;
    let mut executable = |g: &ImageGrasp| {
        let clear = hand.as_ref().is_none_or(|h| h.clear(view, g));
        refused_by_hand += usize::from(!clear);
        clear
    };
    let mut grasps = sampler::sample_within(
        view,
        width_px,
        &spec.sampler,
        spec.seed_samples,
        rng,
        &mut executable,
    );
    let seeds = grasps.len();
    if grasps.is_empty() {
        return Ok(None);
    }
    let mut scored = 0;
    let mut fallbacks = Vec::new();
    for round in 0..spec.iterations {
        let q = score(quality, &grasps)?;
        scored += q.len();
        let elite = best_first(&q)
            .into_iter()
            .take(((spec.elite_fraction * grasps.len() as f64).ceil() as usize).max(1))
            .map(|i| grasps[i].features(width_px))
            .collect::<Vec<_>>();
        let (mixture, fallback) = Mixture::fit(&elite, spec, rng);
        fallbacks.extend(fallback.map(|(failed, used)| Fallback {
            round,
            elite: elite.len(),
            failed,
            used,
        }));
        let mut next = Vec::with_capacity(spec.samples_per_iteration);
        for _ in 0..spec.max_resamples.max(1) {
            for f in mixture.sample(spec.samples_per_iteration, rng) {
                let g = ImageGrasp::from_features(&f);
                if next.len() < spec.samples_per_iteration
                    && view.admits(&g, 0.0)
                    && sampler::depth_admissible(view, &g, width_px, &spec.sampler)
                    && executable(&g)
                {
                    next.push(g);
                }
            }
            if next.len() >= spec.samples_per_iteration {
                break;
            }
        }
        if next.is_empty() {
            // Every draw left the part: the elite grasps are the best there is.
            break;
        }
        grasps = next;
    }
    let q = score(quality, &grasps)?;
    scored += q.len();
    let best = best_first(&q)[0];
    Ok(Some(Plan {
        grasp: grasps[best],
        quality: q[best],
        scored,
        seeds,
        fallbacks,
        refused_by_hand,
    }))
}

fn score(
    quality: &mut dyn FnMut(&[ImageGrasp]) -> Result<Vec<f32>>,
    grasps: &[ImageGrasp],
) -> Result<Vec<f32>> {
    let q = quality(grasps)?;
    if q.len() != grasps.len() {
        bail!(
            "the quality function scored {} of {} grasps",
            q.len(),
            grasps.len()
        );
    }
    Ok(q)
}

/// Indices by descending quality, ties by index (so that plans are reproducible).
fn best_first(q: &[f32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..q.len()).collect();
    order.sort_by(|&a, &b| q[b].total_cmp(&q[a]).then(a.cmp(&b)));
    order
}

/// A Gaussian mixture over standardised features.
struct Mixture {
    mean: [f64; 5],
    std: [f64; 5],
    c: Components,
}

/// The components in standardised units, each with its Cholesky factor for drawing from it.
struct Components {
    weights: Vec<f64>,
    means: Vec<[f64; 5]>,
    factors: Vec<Array2<f64>>,
}

/// Per-feature mean and standard deviation of the elite.
fn standardisation(features: &[[f64; 5]]) -> ([f64; 5], [f64; 5]) {
    let n = features.len() as f64;
    let mut mean = [0.0; 5];
    let mut std = [0.0; 5];
    for d in 0..5 {
        mean[d] = features.iter().map(|f| f[d]).sum::<f64>() / n;
        let var = features
            .iter()
            .map(|f| (f[d] - mean[d]).powi(2))
            .sum::<f64>()
            / n;
        // gqcnn's guard for a feature all elite grasps share.
        std[d] = if var > 0.0 { var.sqrt() } else { 1e-6 };
    }
    (mean, std)
}

/// How much harder the fallbacks regularise the covariances than the policy asks.
const HARDER: f64 = 10.0;

/// The mixtures to try in order, as (components, reg_covar): the requested one, then with the
/// covariances regularised harder, halving the components down to one.
fn mixture_ladder(elite: usize, spec: &PolicySpec) -> Vec<(usize, f64)> {
    let requested = ((spec.gmm_component_fraction * elite as f64).ceil() as usize).clamp(1, elite);
    let harder = spec.gmm_reg_covar * HARDER;
    let mut ladder = vec![(requested, spec.gmm_reg_covar)];
    let mut components = requested;
    loop {
        ladder.push((components, harder));
        if components == 1 {
            return ladder;
        }
        components /= 2;
    }
}

impl Components {
    /// linfa's EM (k-means initialised, as scikit-learn's), seeded.
    fn fit(data: &Array2<f64>, components: usize, reg_covar: f64, seed: u64) -> Result<Self> {
        let gmm =
            GaussianMixtureModel::params_with_rng(components, Xoshiro256Plus::seed_from_u64(seed))
                .reg_covariance(reg_covar)
                .fit(&DatasetBase::from(data.clone()))?;
        let factors = gmm
            .covariances()
            .outer_iter()
            .map(|c| {
                c.cholesky()
                    .map_err(|e| anyhow::anyhow!("a mixture covariance: {e}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let row = |r: ArrayView1<f64>| [r[0], r[1], r[2], r[3], r[4]];
        let c = Components {
            weights: gmm.weights().to_vec(),
            means: gmm.means().outer_iter().map(row).collect(),
            factors,
        };
        if !c.is_finite() {
            bail!("the fit has non-finite parameters");
        }
        Ok(c)
    }

    /// The elite's mean with its per-feature variance plus `reg_covar` (standardised, so the
    /// variance is 1, or 0 for a shared feature).
    fn around_elite(data: &Array2<f64>, reg_covar: f64) -> Self {
        let n = data.nrows() as f64;
        let mean: [f64; 5] = std::array::from_fn(|d| data.column(d).sum() / n);
        let factor = Array2::from_shape_fn((5, 5), |(i, j)| {
            if i == j {
                let var = data
                    .column(i)
                    .iter()
                    .map(|x| (x - mean[i]).powi(2))
                    .sum::<f64>()
                    / n;
                (var + reg_covar).sqrt()
            } else {
                0.0
            }
        });
        Components {
            weights: vec![1.0],
            means: vec![mean],
            factors: vec![factor],
        }
    }

    fn is_finite(&self) -> bool {
        self.weights.iter().all(|w| w.is_finite())
            && self.weights.iter().sum::<f64>() > 0.0
            && self.means.iter().flatten().all(|x| x.is_finite())
            && self.factors.iter().all(|l| l.iter().all(|x| x.is_finite()))
    }
}

impl Mixture {
    /// The requested mixture, or the first rung of the fallback ladder that fits, with the
    /// failures and the fit used when it is not the requested one. Never fails: the last rung
    /// needs no EM.
    fn fit(
        features: &[[f64; 5]],
        spec: &PolicySpec,
        rng: &mut impl Rng,
    ) -> (Mixture, Option<(Vec<String>, Fit)>) {
        let (mean, std) = standardisation(features);
        let data = Array2::from_shape_fn((features.len(), 5), |(i, d)| {
            (features[i][d] - mean[d]) / std[d]
        });
        // One draw whatever the ladder does, so that a fallback moves no later random choice.
        let seed: u64 = rng.random();
        let mut failed = Vec::new();
        for (components, reg_covar) in mixture_ladder(features.len(), spec) {
            let fit = Fit::Mixture {
                components,
                reg_covar,
            };
            match Components::fit(&data, components, reg_covar, seed) {
                Ok(c) => {
                    let fallback = (!failed.is_empty()).then_some((failed, fit));
                    return (Mixture { mean, std, c }, fallback);
                }
                Err(e) => failed.push(format!("{fit}: {e}")),
            }
        }
        let reg_covar = spec.gmm_reg_covar * HARDER;
        let c = Components::around_elite(&data, reg_covar);
        let used = Fit::AroundElite { reg_covar };
        (Mixture { mean, std, c }, Some((failed, used)))
    }

    /// `n` draws, in the original feature units.
    fn sample(&self, n: usize, rng: &mut impl Rng) -> Vec<[f64; 5]> {
        let c = &self.c;
        let total: f64 = c.weights.iter().sum();
        (0..n)
            .map(|_| {
                let mut pick = rng.random::<f64>() * total;
                let k = c
                    .weights
                    .iter()
                    .position(|w| {
                        pick -= w;
                        pick <= 0.0
                    })
                    .unwrap_or(c.weights.len() - 1);
                let z: [f64; 5] = std::array::from_fn(|_| gaussian(rng));
                let l = &c.factors[k];
                std::array::from_fn(|d| {
                    let x = c.means[k][d] + (0..=d).map(|j| l[[d, j]] * z[j]).sum::<f64>();
                    self.mean[d] + self.std[d] * x
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::hand::HandSpec;
    use crate::policy::sampler::vga_view;
    use crate::render::camera::IntrinsicsSpec;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A table at 0.7 m with two bars 0.02 m high, both graspable across: one at u = 220, one
    /// at u = 420.
    fn two_bars() -> (Vec<f32>, Vec<bool>) {
        let (w, h) = (640, 480);
        let mut depth = vec![0.7f32; w * h];
        let mut mask = vec![false; w * h];
        for y in 180..300 {
            for x in (210..230).chain(410..430) {
                depth[y * w + x] = 0.68;
                mask[y * w + x] = true;
            }
        }
        (depth, mask)
    }

    /// Peaks at the right bar's centre, across it, 1 cm under its top.
    fn known_quality(g: &ImageGrasp) -> f32 {
        let d = ((g.u - 420.0) / 20.0).powi(2)
            + ((g.v - 240.0) / 20.0).powi(2)
            + (g.angle / 0.3).powi(2)
            + ((g.depth - 0.69) / 0.01).powi(2);
        (-d).exp() as f32
    }

    /// A plan seeded by `seed`, without a table.
    fn planned(
        view: &DepthView,
        k: &Intrinsics,
        spec: &PolicySpec,
        seed: u64,
        quality: &mut dyn FnMut(&[ImageGrasp]) -> Result<Vec<f32>>,
    ) -> Result<Option<Plan>> {
        plan(
            view,
            k,
            spec,
            None,
            &mut ChaCha8Rng::seed_from_u64(seed),
            quality,
        )
    }

    #[test]
    fn the_policy_finds_the_one_clearly_best_grasp() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = two_bars();
        let view = vga_view(&depth, Some(&mask));
        let spec = PolicySpec::default();
        let mut batches = Vec::new();
        let mut quality = |gs: &[ImageGrasp]| -> Result<Vec<f32>> {
            batches.push(gs.len());
            Ok(gs.iter().map(known_quality).collect())
        };
        let plan = planned(&view, &k, &spec, 5, &mut quality)
            .unwrap()
            .expect("the bars have antipodal grasps");
        // One batch per round: the seeds, then each round's draws.
        assert_eq!(batches.len(), spec.iterations + 1, "{batches:?}");
        assert_eq!(batches[0], 250);
        assert_eq!(plan.scored, batches.iter().sum::<usize>());
        let g = plan.grasp;
        assert!(
            (g.u - 420.0).abs() < 6.0 && (g.v - 240.0).abs() < 15.0,
            "{g:?}"
        );
        assert!(
            g.angle.abs() < 0.25 && (g.depth - 0.69).abs() < 0.006,
            "{g:?}"
        );
        assert!(plan.quality > 0.5, "{}", plan.quality);
    }

    #[test]
    fn the_same_seed_plans_the_same_grasp_and_a_flat_image_none() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = two_bars();
        let view = vga_view(&depth, Some(&mask));
        let spec = PolicySpec::default();
        let mut quality = |gs: &[ImageGrasp]| Ok(gs.iter().map(known_quality).collect());
        let a = planned(&view, &k, &spec, 2, &mut quality).unwrap();
        let b = planned(&view, &k, &spec, 2, &mut quality).unwrap();
        assert_eq!(a, b);
        let flat = vec![0.7f32; 640 * 480];
        let view = vga_view(&flat, None);
        let none = planned(&view, &k, &spec, 2, &mut quality);
        assert_eq!(none.unwrap(), None);
    }

    #[test]
    fn with_the_hand_check_the_fingertips_stay_out_of_the_table() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = two_bars();
        let view = vga_view(&depth, Some(&mask));
        // A network that likes grasps deep, the TCP 20 mm under the bars' tops: at the
        // table, so the fingertips would end 8.8 mm in it.
        let mut deep = |gs: &[ImageGrasp]| -> Result<Vec<f32>> {
            Ok(gs.iter().map(|g| (g.depth - 0.68) as f32).collect())
        };
        let mut spec = PolicySpec::default();
        let unchecked = planned(&view, &k, &spec, 3, &mut deep).unwrap().unwrap();
        let table = 0.70;
        let tip = |p: &Plan| p.grasp.depth + 0.0088;
        assert!(tip(&unchecked) > table + 0.005, "{unchecked:?}");
        assert_eq!(unchecked.refused_by_hand, 0);
        spec.hand = Some(HandSpec::default());
        let checked = planned(&view, &k, &spec, 3, &mut deep).unwrap().unwrap();
        assert!(tip(&checked) <= table + 0.002 + 1e-9, "{checked:?}");
        assert!(
            checked.refused_by_hand > 0 && checked.seeds > 0,
            "{checked:?}"
        );
        // The table-normal approach needs the table.
        spec.approach = Approach::TableNormal;
        let err = planned(&view, &k, &spec, 3, &mut deep);
        assert!(
            err.unwrap_err()
                .to_string()
                .contains("needs the table's normal")
        );
    }

    #[test]
    fn a_quality_function_that_drops_grasps_is_an_error() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let (depth, mask) = two_bars();
        let view = vga_view(&depth, Some(&mask));
        let mut short = |gs: &[ImageGrasp]| Ok(vec![0.5; gs.len() - 1]);
        let err = plan(
            &view,
            &k,
            &PolicySpec::default(),
            None,
            &mut ChaCha8Rng::seed_from_u64(2),
            &mut short,
        )
        .unwrap_err();
        assert!(err.to_string().contains("scored 249 of 250"), "{err}");
    }

    #[test]
    fn the_ladder_regularises_then_halves_the_components_down_to_one() {
        let spec = PolicySpec::default();
        assert_eq!(
            mixture_ladder(59, &spec),
            [
                (24, 0.01),
                (24, 0.1),
                (12, 0.1),
                (6, 0.1),
                (3, 0.1),
                (1, 0.1)
            ]
        );
        assert_eq!(mixture_ladder(1, &spec), [(1, 0.01), (1, 0.1)]);
    }

    #[test]
    fn a_degenerate_elite_falls_back_and_is_still_drawn_around() {
        // Two grasps repeated: 24 components cannot each get a point.
        let a = [300.0, 200.0, 340.0, 200.0, 0.69];
        let b = [310.0, 205.0, 350.0, 205.0, 0.68];
        let elite: Vec<[f64; 5]> = (0..59).map(|i| if i % 2 == 0 { a } else { b }).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mixture, fallback) = Mixture::fit(&elite, &PolicySpec::default(), &mut rng);
        let (failed, used) = fallback.expect("24 components on two distinct points cannot fit");
        assert!(
            failed[0].starts_with("24 components, reg_covar 0.01: "),
            "{failed:?}"
        );
        assert_ne!(
            used,
            Fit::Mixture {
                components: 24,
                reg_covar: 0.01
            }
        );
        for draw in mixture.sample(200, &mut rng) {
            for d in 0..5 {
                let (lo, hi) = (a[d].min(b[d]), a[d].max(b[d]));
                let margin = 4.0 * (hi - lo).max(1e-5);
                assert!(draw[d] > lo - margin && draw[d] < hi + margin, "{draw:?}");
            }
        }
    }

    #[test]
    fn the_gaussian_around_the_elite_has_its_mean_and_spread() {
        let data =
            Array2::from_shape_fn((4, 5), |(i, d)| if d == 4 { 0.0 } else { i as f64 - 1.5 });
        let c = Components::around_elite(&data, 0.1);
        assert_eq!(c.means, [[0.0; 5]]);
        let l = &c.factors[0];
        assert!((l[[0, 0]] - (1.25f64 + 0.1).sqrt()).abs() < 1e-12);
        assert!((l[[4, 4]] - 0.1f64.sqrt()).abs() < 1e-12 && l[[1, 0]] == 0.0);
        assert!(c.is_finite());
    }
}
