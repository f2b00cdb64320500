//! The policy's settings (`evaluate.policy`): gqcnn's cross-entropy policy's with Dex-Net
//! 2.0's defaults, what the sampler, the hand check and the table fit take, and their checks.

use serde::{Deserialize, Serialize};

use super::Approach;
use super::hand::HandSpec;
use super::sampler::SamplerSpec;
use super::table::ObjectsSpec;
use crate::grasp::gripper::{MAX_OPENING, TCP_DEPTH_REACH};
use crate::numerics::Mode;
use crate::spec::invalid::{Checked, at_least, expect, positive};

/// The policy's settings; the defaults are Dex-Net 2.0's.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PolicySpec {
    /// Antipodal grasps the first round scores.
    pub seed_samples: usize,
    /// Rounds of fitting and resampling.
    pub iterations: usize,
    /// Candidates drawn from the mixture per round.
    pub samples_per_iteration: usize,
    /// The share of a round's candidates the mixture is fit on.
    pub elite_fraction: f64,
    /// Mixture components per elite grasp.
    pub gmm_component_fraction: f64,
    /// Added to the diagonal of every component's covariance (normalised features).
    pub gmm_reg_covar: f64,
    /// Draws per round before giving up on filling it with admissible grasps.
    pub max_resamples: usize,
    /// Keep grasp centres on the part's pixels (the rendered mask).
    pub segmask: bool,
    /// How the hand approaches the planar grasp in 3D.
    pub approach: Approach,
    pub sampler: SamplerSpec,
    /// Where the TCP depths the search proposes come from; left out of the key's text at its
    /// default, so that keys made before it stay.
    #[serde(default, skip_serializing_if = "DepthRange::is_sampler")]
    pub depth_range: DepthRange,
    /// How the network's qualities are computed: exact (the same plans on any machine) or
    /// fast (the machine's best, bfloat16 where the CPU has it); left out of the key's text
    /// while exact, the stage's numerics class covers it.
    #[serde(skip_serializing_if = "is_exact")]
    pub numerics: Mode,
    /// Keep only the candidates whose open fingers, at the grasp and on the approach, pass
    /// through no surface the depth image shows (`policy::hand`); off by default (Dex-Net 2.0's
    /// policy has no such check), left out of the key's text while off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<HandSpec>,
    /// Without a mask, grasp only what stands on the table (`policy::table`): the table from
    /// the camera's pose, or fitted to the image without one. Off by default; the service's
    /// own search without an experiment has it on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objects: Option<ObjectsSpec>,
}

/// The TCP depths under the nearest surface on the jaw line that the search proposes.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum DepthRange {
    /// The sampler's `depth_offsets_m`.
    #[default]
    Sampler,
    /// The offsets of the training frames' valid grasps, lowest to highest: the depths the
    /// fine-tuned network was shown as good, instead of a range set by hand.
    Training,
}

impl DepthRange {
    fn is_sampler(&self) -> bool {
        *self == DepthRange::Sampler
    }
}

fn is_exact(mode: &Mode) -> bool {
    *mode == Mode::Exact
}

impl Default for PolicySpec {
    fn default() -> Self {
        PolicySpec {
            seed_samples: 250,
            iterations: 3,
            samples_per_iteration: 50,
            elite_fraction: 0.25,
            gmm_component_fraction: 0.4,
            gmm_reg_covar: 0.01,
            max_resamples: 20,
            segmask: true,
            approach: Approach::OpticalAxis,
            sampler: SamplerSpec::default(),
            depth_range: DepthRange::Sampler,
            numerics: Mode::Exact,
            hand: None,
            objects: None,
        }
    }
}

impl PolicySpec {
    /// Dex-Net 2.0's search for the Franka hand, what `grasp` and `serve` plan with without an
    /// experiment: jaws up to its opening, TCP depths within its fingers' reach under the
    /// nearest surface (Dex-Net's 5-40 mm are a longer hand's), the hand check, and without a
    /// mask only what stands on the table.
    pub fn franka() -> PolicySpec {
        PolicySpec {
            sampler: SamplerSpec {
                gripper_width_m: MAX_OPENING,
                depth_offsets_m: TCP_DEPTH_REACH,
                ..SamplerSpec::default()
            },
            hand: Some(HandSpec::default()),
            objects: Some(ObjectsSpec::default()),
            ..PolicySpec::default()
        }
    }

    /// Each setting in its range, named by its key under `evaluate.policy`.
    pub fn validate(&self) -> Checked {
        at_least("seed_samples", self.seed_samples as u64, 1)?;
        at_least(
            "samples_per_iteration",
            self.samples_per_iteration as u64,
            1,
        )?;
        let fraction = |key: &str, x: f64| {
            expect(key, x > 0.0 && x <= 1.0, || {
                format!("must be in (0, 1], got {x}")
            })
        };
        fraction("elite_fraction", self.elite_fraction)?;
        fraction("gmm_component_fraction", self.gmm_component_fraction)?;
        positive("gmm_reg_covar", self.gmm_reg_covar)?;
        if let Some(h) = &self.hand {
            h.validate().map_err(|e| e.within("hand"))?;
        }
        if let Some(o) = &self.objects {
            o.validate().map_err(|e| e.within("objects"))?;
        }
        self.sampler.validate().map_err(|e| e.within("sampler"))
    }
}
