//! The GQCNN itself: parameters in a tch `VarStore`, the forward pass layer by layer (so that a
//! frozen prefix can be computed once and the rest trained on its outputs), and the model on
//! disk (safetensors weights plus `model.json`).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor, nn};

use super::arch::{Architecture, CONVS, LAYERS};
use super::local_response_norm;
use super::numerics::{Mode, Numerics};
use crate::random::gaussian;

pub const WEIGHTS_FILE: &str = "weights.safetensors";
pub const META_FILE: &str = "model.json";
const FORMAT: &str = "orchestrate-gqcnn/1";

/// Input normalisation, computed on the training set: `(image - im_mean) / im_std` and
/// `(depth - pose_mean) / pose_std`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    pub im_mean: f32,
    pub im_std: f32,
    pub pose_mean: f32,
    pub pose_std: f32,
}

impl Default for Normalisation {
    fn default() -> Self {
        Normalisation {
            im_mean: 0.0,
            im_std: 1.0,
            pose_mean: 0.0,
            pose_std: 1.0,
        }
    }
}

/// `model.json`: what a model is and where it came from.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelMeta {
    pub format: String,
    /// "GQCNN-2.0" or the variant's name; informative, `architecture` is what is checked.
    pub name: String,
    pub architecture: Architecture,
    pub normalisation: Normalisation,
    /// How it was trained: the configuration, the dataset's key, the base model, the final
    /// validation metrics. Free-form so that models from other recipes load too.
    #[serde(default)]
    pub provenance: serde_json::Value,
}

/// Activations part-way through the network: the two streams until fc4 merges them.
pub enum Activations {
    Streams { image: Tensor, pose: Tensor },
    Merged(Tensor),
}

impl Activations {
    fn map(&self, f: impl Fn(&Tensor) -> Tensor) -> Activations {
        match self {
            Activations::Streams { image, pose } => Activations::Streams {
                image: f(image),
                pose: f(pose),
            },
            Activations::Merged(t) => Activations::Merged(f(t)),
        }
    }

    /// The rows at `index` (an int64 tensor).
    pub fn select(&self, index: &Tensor) -> Activations {
        self.map(|t| t.index_select(0, index))
    }

    /// Detached copies, so that training the suffix never reaches back into the prefix.
    pub fn detach(&self) -> Activations {
        self.map(Tensor::detach)
    }

    /// Rows of several activations stacked in order.
    pub fn cat(parts: &[Activations]) -> Result<Activations> {
        let mut images = Vec::new();
        let mut poses = Vec::new();
        let mut merged = Vec::new();
        for a in parts {
            match a {
                Activations::Streams { image, pose } => {
                    images.push(image);
                    poses.push(pose);
                }
                Activations::Merged(t) => merged.push(t),
            }
        }
        match (images.len(), merged.len()) {
            (_, 0) => Ok(Activations::Streams {
                image: Tensor::cat(&images, 0),
                pose: Tensor::cat(&poses, 0),
            }),
            (0, _) => Ok(Activations::Merged(Tensor::cat(&merged, 0))),
            _ => bail!("cannot stack activations taken at different layers"),
        }
    }
}

pub struct Gqcnn {
    pub arch: Architecture,
    pub norm: Normalisation,
    /// The element type the convolutions run in (fp32, or bfloat16 under fast numerics);
    /// parameters and every other layer stay fp32.
    pub conv_kind: Kind,
    /// The fully connected layers through oneDNN's inner product rather than MKL's GEMM (exact
    /// numerics): see [`Gqcnn::linear`].
    pub onednn_linear: bool,
    vs: nn::VarStore,
    params: BTreeMap<String, Tensor>,
}

impl Gqcnn {
    /// A network with gqcnn's initialisation: truncated normal (resampled beyond two standard
    /// deviations) with std sqrt(2 / fan_in) for weights and biases, fc5's bias zero. Each layer
    /// draws from its own stream of `seed`, so re-initialising one layer does not move another.
    pub fn new(arch: Architecture, seed: u64) -> Result<Self> {
        let mut net = Gqcnn::from_tensors(arch, Normalisation::default(), BTreeMap::new())?;
        net.reinitialise(&LAYERS, seed);
        Ok(net)
    }

    fn from_tensors(
        arch: Architecture,
        norm: Normalisation,
        mut given: BTreeMap<String, Tensor>,
    ) -> Result<Self> {
        let vs = nn::VarStore::new(Device::Cpu);
        let mut params = BTreeMap::new();
        for (name, shape) in arch.parameter_shapes() {
            let (layer, field) = name.split_once('.').expect("layer.field");
            let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
            let value = given
                .remove(&name)
                .unwrap_or_else(|| Tensor::zeros(&dims, (Kind::Float, Device::Cpu)));
            let var = vs.root().sub(layer).var_copy(field, &value);
            params.insert(name, var);
        }
        Ok(Gqcnn {
            arch,
            norm,
            conv_kind: Kind::Float,
            onednn_linear: false,
            vs,
            params,
        })
    }

    /// Draws fresh values for every parameter of `layers`.
    pub fn reinitialise(&mut self, layers: &[&str], seed: u64) {
        for (name, shape) in self.arch.parameter_shapes() {
            let (layer, field) = name.split_once('.').expect("layer.field");
            let Some(stream) = layers
                .iter()
                .find(|l| **l == layer)
                .and_then(|l| LAYERS.iter().position(|x| x == l))
            else {
                continue;
            };
            let fan_in = self.fan_in(layer);
            let std = (2.0 / fan_in as f64).sqrt();
            let count: usize = shape.iter().product();
            let values: Vec<f32> = if layer == "fc5" && field == "bias" {
                vec![0.0; count]
            } else {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                // Weights and biases of a layer take disjoint streams.
                rng.set_stream(2 * stream as u64 + u64::from(field == "bias"));
                (0..count)
                    .map(|_| (std * truncated_gaussian(&mut rng)) as f32)
                    .collect()
            };
            let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
            let fresh = Tensor::from_slice(&values).reshape(&dims);
            let mut param = self.params[&name].shallow_clone();
            tch::no_grad(|| param.copy_(&fresh));
        }
    }

    fn fan_in(&self, layer: &str) -> usize {
        let a = &self.arch;
        match layer {
            "conv1_1" => CONVS[0].filter.pow(2),
            "conv1_2" => CONVS[1].filter.pow(2) * a.filters,
            "conv2_1" => CONVS[2].filter.pow(2) * a.filters,
            "conv2_2" => CONVS[3].filter.pow(2) * a.filters,
            "fc3" => a.filters * a.pooled_size().pow(2),
            "pc1" => 1,
            "fc4" => a.fc + a.pose_units,
            "fc5" => a.fc,
            other => unreachable!("layer {other} is not in LAYERS"),
        }
    }

    pub fn param(&self, name: &str) -> &Tensor {
        &self.params[name]
    }

    /// Every parameter, by name, in a stable order.
    pub fn named_parameters(&self) -> impl Iterator<Item = (&str, &Tensor)> {
        self.params.iter().map(|(n, t)| (n.as_str(), t))
    }

    /// Whether the optimiser updates the parameters of `layer`.
    pub fn set_trainable(&mut self, layer: &str, trainable: bool) {
        for (name, t) in &self.params {
            if name.split('.').next() == Some(layer) {
                let _ = t.set_requires_grad(trainable);
            }
        }
    }

    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// Where the parameters live (the CPU unless moved).
    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// Moves every parameter to `device`; inputs follow them in [`Gqcnn::input`].
    pub fn to_device(&mut self, device: Device) {
        self.vs.set_device(device);
    }

    /// Normalised inputs: `images` is `[N, 1, H, W]` depth (m), `depths` `[N, 1]` (m).
    pub fn input(&self, images: &Tensor, depths: &Tensor) -> Activations {
        let n = &self.norm;
        let device = self.device();
        Activations::Streams {
            image: (images.to_device(device) - n.im_mean as f64) / n.im_std as f64,
            pose: (depths.to_device(device) - n.pose_mean as f64) / n.pose_std as f64,
        }
    }

    /// Runs the layers as `numerics` says: bfloat16 convolutions where its class has them, the
    /// fully connected layers through oneDNN in exact numerics.
    pub fn set_numerics(&mut self, numerics: &Numerics) {
        self.conv_kind = numerics.conv_kind();
        self.onednn_linear = numerics.mode == Mode::Exact;
    }

    /// `x W^T + b`. In exact numerics through oneDNN's inner product, whose JIT kernels follow
    /// the pinned ISA on every CPU vendor and whose sums do not depend on the thread count:
    /// MKL's GEMM runs one code path on Intel and AMD only on its `COMPATIBLE` branch, which
    /// made the peg's fine-tune (fully connected layers on frozen features) 1.7x slower.
    fn linear(&self, x: &Tensor, w: &Tensor, b: Option<&Tensor>) -> Tensor {
        if self.onednn_linear {
            x.contiguous()
                .to_mkldnn()
                .mkldnn_linear(w, b)
                .to_dense(None, false)
        } else {
            x.linear(w, b)
        }
    }

    /// Layer `index` of [`LAYERS`] applied to activations that have passed every layer before it.
    pub fn apply(&self, index: usize, acts: Activations) -> Activations {
        let p = |field: &str| &self.params[&format!("{}.{field}", LAYERS[index])];
        match (index, acts) {
            (0..=3, Activations::Streams { image, pose }) => {
                let conv = CONVS[index];
                let pad = (conv.filter as i64 - 1) / 2;
                let k = self.conv_kind;
                let mut y = if k == Kind::Float {
                    image.conv2d(p("weight"), Some(p("bias")), [1, 1], [pad, pad], [1, 1], 1)
                } else {
                    // Only the convolution itself: LRN's small correction to 1 vanishes in
                    // bfloat16's 8 bits.
                    image
                        .to_kind(k)
                        .conv2d(
                            &p("weight").to_kind(k),
                            Some(p("bias").to_kind(k)),
                            [1, 1],
                            [pad, pad],
                            [1, 1],
                            1,
                        )
                        .to_kind(Kind::Float)
                }
                .relu();
                if conv.norm {
                    let l = self.arch.lrn;
                    y = local_response_norm(&y, l.radius, l.alpha, l.beta, l.bias);
                }
                if conv.pool > 1 {
                    let k = conv.pool as i64;
                    // ceil_mode with size = stride is TensorFlow's SAME pooling.
                    y = y.max_pool2d([k, k], [k, k], [0, 0], [1, 1], true);
                }
                Activations::Streams { image: y, pose }
            }
            (4, Activations::Streams { image, pose }) => Activations::Streams {
                image: self
                    .linear(&image.flatten(1, -1), p("weight"), Some(p("bias")))
                    .relu(),
                pose,
            },
            (5, Activations::Streams { image, pose }) => Activations::Streams {
                image,
                pose: self.linear(&pose, p("weight"), Some(p("bias"))).relu(),
            },
            (6, Activations::Streams { image, pose }) => Activations::Merged(
                (self.linear(&image, p("weight_image"), None)
                    + self.linear(&pose, p("weight_pose"), Some(p("bias"))))
                .relu(),
            ),
            (7, Activations::Merged(x)) => {
                Activations::Merged(self.linear(&x, p("weight"), Some(p("bias"))))
            }
            (i, _) => unreachable!("layer {i} applied out of order"),
        }
    }

    /// Layers `from..to` of [`LAYERS`].
    pub fn forward_range(&self, from: usize, to: usize, acts: Activations) -> Activations {
        (from..to).fold(acts, |a, i| self.apply(i, a))
    }

    /// The two logits per datapoint, from raw inputs.
    pub fn logits(&self, images: &Tensor, depths: &Tensor) -> Tensor {
        match self.forward_range(0, LAYERS.len(), self.input(images, depths)) {
            Activations::Merged(t) => t,
            Activations::Streams { .. } => unreachable!("fc4 merges the streams"),
        }
    }

    /// Grasp quality (the softmax's positive column) for `depths.len()` crops stored
    /// row-major in `images`, in batches of `batch`.
    pub fn predict(&self, images: &[f32], depths: &[f32], batch: usize) -> Vec<f32> {
        let side = self.arch.image_size;
        let pixels = side * side;
        let mut out = Vec::with_capacity(depths.len());
        tch::no_grad(|| {
            for (ims, ds) in images.chunks(pixels * batch).zip(depths.chunks(batch)) {
                let n = ds.len() as i64;
                let im = Tensor::from_slice(ims).reshape([n, 1, side as i64, side as i64]);
                let d = Tensor::from_slice(ds).reshape([n, 1]);
                let q = self.logits(&im, &d).softmax(1, Kind::Float).select(1, 1);
                out.extend(Vec::<f32>::try_from(q.to_device(Device::Cpu)).expect("float tensor"));
            }
        });
        out
    }

    pub fn meta(&self, provenance: serde_json::Value) -> ModelMeta {
        ModelMeta {
            format: FORMAT.to_string(),
            name: self.arch.name(),
            architecture: self.arch.clone(),
            normalisation: self.norm,
            provenance,
        }
    }

    /// Writes `dir/weights.safetensors` and `dir/model.json`.
    pub fn save(&self, dir: &Path, provenance: serde_json::Value) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let on_cpu: Vec<(&str, Tensor)> = self
            .named_parameters()
            .map(|(n, t)| (n, t.to_device(Device::Cpu)))
            .collect();
        let named: Vec<(&str, &Tensor)> = on_cpu.iter().map(|(n, t)| (*n, t)).collect();
        Tensor::write_safetensors(&named, dir.join(WEIGHTS_FILE))
            .with_context(|| format!("cannot write {}", dir.join(WEIGHTS_FILE).display()))?;
        let meta = serde_json::to_vec_pretty(&self.meta(provenance))?;
        std::fs::write(dir.join(META_FILE), meta)
            .with_context(|| format!("cannot write {}", dir.join(META_FILE).display()))?;
        Ok(())
    }

    /// Reads a model saved by [`Gqcnn::save`], checking every tensor against the architecture
    /// that `model.json` declares.
    pub fn load(dir: &Path) -> Result<(Self, ModelMeta)> {
        let meta_path = dir.join(META_FILE);
        let text = std::fs::read(&meta_path).with_context(|| {
            format!(
                "cannot read {} (expected a model folder with {META_FILE} and {WEIGHTS_FILE})",
                meta_path.display()
            )
        })?;
        let meta: ModelMeta = serde_json::from_slice(&text)
            .with_context(|| format!("{}: not a GQCNN model description", meta_path.display()))?;
        if meta.format != FORMAT {
            bail!(
                "{}: format `{}`, expected `{FORMAT}`",
                meta_path.display(),
                meta.format
            );
        }
        let weights_path = dir.join(WEIGHTS_FILE);
        let mut tensors: BTreeMap<String, Tensor> = Tensor::read_safetensors(&weights_path)
            .with_context(|| format!("cannot read the weights {}", weights_path.display()))?
            .into_iter()
            .collect();
        let mut checked = BTreeMap::new();
        for (name, shape) in meta.architecture.parameter_shapes() {
            let t = tensors.remove(&name).ok_or_else(|| {
                anyhow!(
                    "{}: no tensor `{name}`, which {} has",
                    weights_path.display(),
                    meta.architecture.name()
                )
            })?;
            let got: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
            if got != shape || t.kind() != Kind::Float {
                bail!(
                    "{}: `{name}` is {:?} {got:?}, {} expects float {shape:?}",
                    weights_path.display(),
                    t.kind(),
                    meta.architecture.name()
                );
            }
            checked.insert(name, t);
        }
        if let Some(extra) = tensors.keys().next() {
            bail!(
                "{}: tensor `{extra}` is not part of {}",
                weights_path.display(),
                meta.architecture.name()
            );
        }
        let net = Gqcnn::from_tensors(meta.architecture.clone(), meta.normalisation, checked)?;
        Ok((net, meta))
    }
}

/// A standard normal draw conditioned on |x| <= 2, as TensorFlow's `truncated_normal`.
fn truncated_gaussian(rng: &mut ChaCha8Rng) -> f64 {
    loop {
        let x = gaussian(rng);
        if x.abs() <= 2.0 {
            return x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Architecture {
        Architecture {
            filters: 8,
            fc: 32,
            pose_units: 4,
            ..Architecture::default()
        }
    }

    #[test]
    fn every_layer_has_the_published_output_shape() {
        let arch = Architecture::default();
        let net = Gqcnn::new(arch.clone(), 1).unwrap();
        let total: i64 = net.named_parameters().map(|(_, t)| t.numel() as i64).sum();
        assert_eq!(total as usize, arch.parameter_count());
        let images = Tensor::rand([2, 1, 32, 32], (Kind::Float, Device::Cpu));
        let depths = Tensor::rand([2, 1], (Kind::Float, Device::Cpu));
        let mut acts = net.input(&images, &depths);
        tch::no_grad(|| {
            for (i, (name, shape)) in arch.output_shapes().into_iter().enumerate() {
                acts = net.apply(i, acts);
                let t = match &acts {
                    Activations::Streams { image, pose } => {
                        if name == "pc1" {
                            pose
                        } else {
                            image
                        }
                    }
                    Activations::Merged(t) => t,
                };
                let mut want = vec![2i64];
                want.extend(shape.iter().map(|&d| d as i64));
                assert_eq!(t.size(), want, "{name}");
            }
        });
    }

    #[test]
    fn initialisation_follows_gqcnn_and_the_seed() {
        let a = Gqcnn::new(Architecture::default(), 7).unwrap();
        let w = Vec::<f32>::try_from(a.param("fc3.weight").flatten(0, -1)).unwrap();
        let std = (2.0f64 / 4096.0).sqrt();
        let mean = w.iter().map(|&x| x as f64).sum::<f64>() / w.len() as f64;
        let sd =
            (w.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / w.len() as f64).sqrt();
        // A normal truncated at 2 sigma has 0.8796 sigma.
        assert!(
            mean.abs() < 1e-4 && (sd / std - 0.8796).abs() < 0.003,
            "{mean} {sd}"
        );
        assert!(w.iter().all(|&x| (x as f64).abs() <= 2.0 * std + 1e-7));
        assert_eq!(
            a.param("fc5.bias").abs().sum(Kind::Float).double_value(&[]),
            0.0
        );
        let b = Gqcnn::new(Architecture::default(), 7).unwrap();
        let c = Gqcnn::new(Architecture::default(), 8).unwrap();
        assert!(a.param("conv1_2.weight").equal(b.param("conv1_2.weight")));
        assert!(!a.param("conv1_2.weight").equal(c.param("conv1_2.weight")));
    }

    #[test]
    fn reinitialising_a_layer_leaves_the_others() {
        let mut net = Gqcnn::new(small(), 1).unwrap();
        let conv = net.param("conv1_1.weight").copy();
        let fc = net.param("fc3.weight").copy();
        net.reinitialise(&["fc3"], 2);
        assert!(net.param("conv1_1.weight").equal(&conv));
        assert!(!net.param("fc3.weight").equal(&fc));
    }

    #[test]
    fn save_then_load_predicts_bit_identically() {
        let dir = std::env::temp_dir().join(format!("orchestrate-model-{}", std::process::id()));
        let mut net = Gqcnn::new(small(), 3).unwrap();
        net.norm = Normalisation {
            im_mean: 0.6,
            im_std: 0.02,
            pose_mean: 0.62,
            pose_std: 0.03,
        };
        net.save(&dir, serde_json::json!({"note": "test"})).unwrap();
        let (loaded, meta) = Gqcnn::load(&dir).unwrap();
        assert_eq!(meta.normalisation, net.norm);
        assert_eq!(meta.provenance["note"], "test");
        let images: Vec<f32> = (0..5 * 1024)
            .map(|i| 0.6 + (i % 37) as f32 * 1e-3)
            .collect();
        let depths = [0.6, 0.61, 0.62, 0.63, 0.64];
        let a = net.predict(&images, &depths, 2);
        let b = loaded.predict(&images, &depths, 2);
        assert_eq!(a.len(), 5);
        assert_eq!(
            a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_model_of_another_architecture_is_refused_naming_the_tensor() {
        let dir =
            std::env::temp_dir().join(format!("orchestrate-model-arch-{}", std::process::id()));
        Gqcnn::new(small(), 3)
            .unwrap()
            .save(&dir, serde_json::Value::Null)
            .unwrap();
        // Claim the full widths while the weights are the small ones.
        let meta_path = dir.join(META_FILE);
        let mut meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
        meta["architecture"]["filters"] = 64.into();
        std::fs::write(&meta_path, meta.to_string()).unwrap();
        let err = format!("{:#}", Gqcnn::load(&dir).err().unwrap());
        assert!(
            err.contains("conv1_1.weight") && err.contains("expects float [64, 1, 7, 7]"),
            "{err}"
        );
        std::fs::write(&meta_path, b"{}").unwrap();
        let err = format!("{:#}", Gqcnn::load(&dir).err().unwrap());
        assert!(err.contains("model.json: not a GQCNN model"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
