//! GQCNN's architecture as data: the layer names and sizes that a model on disk records and a
//! loader checks. The defaults are GQCNN-2.0; narrower widths make the fast variants the
//! reference measures (and that the tests train).

use serde::{Deserialize, Serialize};

/// The layers in the order gqcnn builds them: image stream, pose stream, merge stream. A base
/// layer named in fine-tuning keeps every layer up to and including it.
pub const LAYERS: [&str; 8] = [
    "conv1_1", "conv1_2", "conv2_1", "conv2_2", "fc3", "pc1", "fc4", "fc5",
];

/// One convolution of the image stream: stride 1, SAME padding, ReLU, then optional LRN and
/// max pooling (size = stride, SAME).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv {
    pub name: &'static str,
    pub filter: usize,
    pub pool: usize,
    pub norm: bool,
}

/// GQCNN-2.0's image stream (Mahler et al. 2017, gqcnn's `GQCNN-2.0` config).
pub const CONVS: [Conv; 4] = [
    Conv {
        name: "conv1_1",
        filter: 7,
        pool: 1,
        norm: false,
    },
    Conv {
        name: "conv1_2",
        filter: 5,
        pool: 2,
        norm: true,
    },
    Conv {
        name: "conv2_1",
        filter: 3,
        pool: 1,
        norm: false,
    },
    Conv {
        name: "conv2_2",
        filter: 3,
        pool: 2,
        norm: true,
    },
];

/// TensorFlow's local response normalisation parameters.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Lrn {
    pub radius: i64,
    pub alpha: f64,
    pub beta: f64,
    pub bias: f64,
}

impl Default for Lrn {
    fn default() -> Self {
        Lrn {
            radius: 2,
            alpha: 2e-5,
            beta: 0.75,
            bias: 1.0,
        }
    }
}

/// The widths of a GQCNN; the topology is fixed.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Architecture {
    /// Side of the square input crop (px).
    #[serde(default = "default_image")]
    pub image_size: usize,
    /// Filters of every convolution.
    #[serde(default = "default_filters")]
    pub filters: usize,
    /// Units of fc3 and fc4.
    #[serde(default = "default_fc")]
    pub fc: usize,
    /// Units of the pose stream's pc1.
    #[serde(default = "default_pose")]
    pub pose_units: usize,
    #[serde(default)]
    pub lrn: Lrn,
}

fn default_image() -> usize {
    32
}
fn default_filters() -> usize {
    64
}
fn default_fc() -> usize {
    1024
}
fn default_pose() -> usize {
    16
}

impl Default for Architecture {
    fn default() -> Self {
        Architecture {
            image_size: default_image(),
            filters: default_filters(),
            fc: default_fc(),
            pose_units: default_pose(),
            lrn: Lrn::default(),
        }
    }
}

impl Architecture {
    /// "GQCNN-2.0" for the published widths, a descriptive name otherwise.
    pub fn name(&self) -> String {
        if *self == Architecture::default() {
            "GQCNN-2.0".to_string()
        } else {
            format!(
                "GQCNN-2.0-{}px-f{}-fc{}-p{}",
                self.image_size, self.filters, self.fc, self.pose_units
            )
        }
    }

    /// The side of the image stream's output after both poolings.
    pub fn pooled_size(&self) -> usize {
        CONVS
            .iter()
            .fold(self.image_size, |side, c| side.div_ceil(c.pool))
    }

    /// Every parameter tensor as (name, shape), weights as PyTorch lays them out
    /// (convolutions `[out, in, h, w]`, fully connected `[out, in]`).
    pub fn parameter_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let f = self.filters;
        let mut shapes = Vec::new();
        let mut channels = 1;
        for c in CONVS {
            shapes.push((
                format!("{}.weight", c.name),
                vec![f, channels, c.filter, c.filter],
            ));
            shapes.push((format!("{}.bias", c.name), vec![f]));
            channels = f;
        }
        let flat = f * self.pooled_size().pow(2);
        shapes.push(("fc3.weight".into(), vec![self.fc, flat]));
        shapes.push(("fc3.bias".into(), vec![self.fc]));
        shapes.push(("pc1.weight".into(), vec![self.pose_units, 1]));
        shapes.push(("pc1.bias".into(), vec![self.pose_units]));
        shapes.push(("fc4.weight_image".into(), vec![self.fc, self.fc]));
        shapes.push(("fc4.weight_pose".into(), vec![self.fc, self.pose_units]));
        shapes.push(("fc4.bias".into(), vec![self.fc]));
        shapes.push(("fc5.weight".into(), vec![2, self.fc]));
        shapes.push(("fc5.bias".into(), vec![2]));
        shapes
    }

    pub fn parameter_count(&self) -> usize {
        self.parameter_shapes()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }

    /// Each layer's output shape for one datapoint (channels, height, width for convolutions).
    pub fn output_shapes(&self) -> Vec<(&'static str, Vec<usize>)> {
        let mut side = self.image_size;
        let mut out: Vec<(&'static str, Vec<usize>)> = CONVS
            .iter()
            .map(|c| {
                side = side.div_ceil(c.pool);
                (c.name, vec![self.filters, side, side])
            })
            .collect();
        out.push(("fc3", vec![self.fc]));
        out.push(("pc1", vec![self.pose_units]));
        out.push(("fc4", vec![self.fc]));
        out.push(("fc5", vec![2]));
        out
    }
}

/// A layer's position in [`LAYERS`], or an error naming the layers there are.
pub fn layer_index(name: &str) -> anyhow::Result<usize> {
    LAYERS.iter().position(|l| *l == name).ok_or_else(|| {
        let hint = crate::spec::did_you_mean(name, LAYERS.iter().copied())
            .map(|n| format!(" (did you mean `{n}`?)"))
            .unwrap_or_default();
        anyhow::anyhow!(
            "`{name}` is not a GQCNN layer; the layers are {}{hint}",
            LAYERS.join(", ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gqcnn_2_0_has_the_published_layer_sizes() {
        let arch = Architecture::default();
        assert_eq!(arch.name(), "GQCNN-2.0");
        let count = |name: &str| -> usize {
            arch.parameter_shapes()
                .iter()
                .filter(|(n, _)| n.split('.').next() == Some(name))
                .map(|(_, s)| s.iter().product::<usize>())
                .sum()
        };
        // (7*7*1 + 1) * 64, (5*5*64 + 1) * 64, (3*3*64 + 1) * 64 twice, (8*8*64 + 1) * 1024,
        // (1 + 1) * 16, (1024 + 16 + 1) * 1024, (1024 + 1) * 2.
        let want = [
            ("conv1_1", 3_200),
            ("conv1_2", 102_464),
            ("conv2_1", 36_928),
            ("conv2_2", 36_928),
            ("fc3", 4_195_328),
            ("pc1", 32),
            ("fc4", 1_065_984),
            ("fc5", 2_050),
        ];
        for (name, n) in want {
            assert_eq!(count(name), n, "{name}");
        }
        assert_eq!(arch.parameter_count(), 5_442_914);
        assert_eq!(
            arch.output_shapes(),
            vec![
                ("conv1_1", vec![64, 32, 32]),
                ("conv1_2", vec![64, 16, 16]),
                ("conv2_1", vec![64, 16, 16]),
                ("conv2_2", vec![64, 8, 8]),
                ("fc3", vec![1024]),
                ("pc1", vec![16]),
                ("fc4", vec![1024]),
                ("fc5", vec![2]),
            ]
        );
    }

    #[test]
    fn narrower_variants_are_named_by_their_widths() {
        let arch = Architecture {
            filters: 16,
            fc: 256,
            ..Architecture::default()
        };
        assert_eq!(arch.name(), "GQCNN-2.0-32px-f16-fc256-p16");
        assert_eq!(arch.pooled_size(), 8);
    }

    #[test]
    fn unknown_layers_get_a_suggestion() {
        assert_eq!(layer_index("fc4").unwrap(), 6);
        let err = layer_index("conv2_3").unwrap_err().to_string();
        assert!(err.contains("did you mean `conv2_"), "{err}");
    }
}
