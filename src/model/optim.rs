//! The optimisers, written out rather than taken from `tch::nn`, because a pretraining that
//! resumes must carry their state (momentum, Adam's moments, the step count) across processes
//! and tch's optimisers do not expose it. The update rules are PyTorch's (`torch.optim.SGD`
//! without dampening, `torch.optim.Adam`), L2 weight decay added to the gradient.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Which update rule trains the network.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Optimizer {
    /// gqcnn's: SGD with momentum (`momentum`).
    #[default]
    Sgd,
    /// Adam with PyTorch's betas (0.9, 0.999) and epsilon 1e-8.
    Adam,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPSILON: f64 = 1e-8;

/// The state an optimiser carries from one step to the next, by parameter name.
#[derive(Debug)]
pub struct OptimizerState {
    pub optimizer: Optimizer,
    momentum: f64,
    weight_decay: f64,
    /// Updates made so far (Adam's bias correction needs it).
    steps: u64,
    /// SGD: `name.momentum`; Adam: `name.exp_avg` and `name.exp_avg_sq`.
    buffers: BTreeMap<String, Tensor>,
}

const STEPS: &str = "steps";

impl OptimizerState {
    pub fn new(optimizer: Optimizer, momentum: f64, weight_decay: f64) -> Self {
        OptimizerState {
            optimizer,
            momentum,
            weight_decay,
            steps: 0,
            buffers: BTreeMap::new(),
        }
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One update of every parameter that has a gradient, at learning rate `lr`; the
    /// gradients are zeroed after.
    pub fn step<'a>(&mut self, params: impl Iterator<Item = (&'a str, &'a Tensor)>, lr: f64) {
        self.steps += 1;
        tch::no_grad(|| {
            for (name, p) in params {
                let mut p = p.shallow_clone();
                let grad = p.grad();
                if !grad.defined() {
                    continue;
                }
                if self.optimizer == Optimizer::Sgd && self.sgd_in_place(name, &p, &grad, lr) {
                    continue;
                }
                let grad = if self.weight_decay != 0.0 {
                    &grad + &p * self.weight_decay
                } else {
                    grad.shallow_clone()
                };
                let update = match self.optimizer {
                    Optimizer::Sgd => self.sgd(name, grad),
                    Optimizer::Adam => self.adam(name, grad),
                };
                let _ = p
                    .f_sub_(&(update * lr))
                    .expect("a parameter and its update agree");
                p.zero_grad();
            }
        });
    }

    fn sgd(&mut self, name: &str, grad: Tensor) -> Tensor {
        if self.momentum == 0.0 {
            return grad;
        }
        let key = format!("{name}.momentum");
        let buf = match self.buffers.remove(&key) {
            // PyTorch starts the buffer at the first gradient, not at zero; a copy, since the
            // gradient's storage is zeroed after the step.
            None => grad.copy(),
            Some(buf) => buf * self.momentum + grad,
        };
        self.buffers.insert(key, buf.shallow_clone());
        buf
    }

    /// SGD's update of one parameter in a single pass over its memory, where the tensors are
    /// contiguous f32 on the CPU: the tensor expressions of [`Self::step`] and [`Self::sgd`]
    /// take seven passes (a temporary each), which made the optimiser a third of each step of a
    /// frozen fine-tune. Each operation rounds to f32 in the expressions' order and Rust
    /// contracts no multiply-add, so the bytes are the same (a test compares them). Returns
    /// false, changing nothing, where the tensors are of another kind or device.
    fn sgd_in_place(&mut self, name: &str, p: &Tensor, grad: &Tensor, lr: f64) -> bool {
        let fits = |t: &Tensor| {
            t.device() == tch::Device::Cpu && t.kind() == Kind::Float && t.is_contiguous()
        };
        let key = format!("{name}.momentum");
        let buf = match (self.momentum, self.buffers.get(&key)) {
            (0.0, _) => None,
            (_, Some(buf)) => Some(buf.shallow_clone()),
            (_, None) => Some(grad.empty_like()),
        };
        if !fits(p) || !fits(grad) || buf.as_ref().is_some_and(|b| !fits(b)) {
            return false;
        }
        let first = buf.is_some() && !self.buffers.contains_key(&key);
        let n = p.numel();
        // Safety: three tensors of `n` contiguous f32 each, with storages of their own (a
        // parameter, its gradient, the buffer this state owns), touched by nothing else while
        // this runs: the step is under `no_grad` on the caller's thread.
        let slice =
            |t: &Tensor| unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, n) };
        let (p_data, g_data) = (slice(p), slice(grad));
        let (wd, momentum, lr) = (self.weight_decay as f32, self.momentum as f32, lr as f32);
        sgd_pass(
            p_data,
            g_data,
            buf.as_ref().map(slice),
            first,
            wd,
            momentum,
            lr,
        );
        if let Some(buf) = buf {
            self.buffers.insert(key, buf);
        }
        true
    }

    /// The step divided by the learning rate, so that `step` scales every rule alike.
    fn adam(&mut self, name: &str, grad: Tensor) -> Tensor {
        let moment = |buffers: &mut BTreeMap<String, Tensor>, key: String, beta: f64, x: Tensor| {
            let m = match buffers.remove(&key) {
                None => x * (1.0 - beta),
                Some(m) => m * beta + x * (1.0 - beta),
            };
            buffers.insert(key, m.shallow_clone());
            m
        };
        let m = moment(
            &mut self.buffers,
            format!("{name}.exp_avg"),
            BETA1,
            grad.shallow_clone(),
        );
        let v = moment(
            &mut self.buffers,
            format!("{name}.exp_avg_sq"),
            BETA2,
            grad.square(),
        );
        let t = self.steps as i32;
        let bias1 = 1.0 - BETA1.powi(t);
        let bias2 = 1.0 - BETA2.powi(t);
        m / ((v.sqrt() / bias2.sqrt() + EPSILON) * bias1)
    }

    /// Writes the buffers and the step count to one safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut on_cpu: Vec<(&str, Tensor)> = self
            .buffers
            .iter()
            .map(|(n, t)| (n.as_str(), t.to_device(tch::Device::Cpu)))
            .collect();
        on_cpu.push((STEPS, Tensor::from_slice(&[self.steps as i64])));
        let named: Vec<(&str, &Tensor)> = on_cpu.iter().map(|(n, t)| (*n, t)).collect();
        Tensor::write_safetensors(&named, path)
            .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads what [`OptimizerState::save`] wrote, onto `device`; the settings come from the
    /// recipe, which the resumed training shares.
    pub fn load(
        path: &Path,
        optimizer: Optimizer,
        momentum: f64,
        weight_decay: f64,
        device: tch::Device,
    ) -> Result<Self> {
        let mut buffers: BTreeMap<String, Tensor> = Tensor::read_safetensors(path)
            .with_context(|| format!("cannot read the optimiser state {}", path.display()))?
            .into_iter()
            .collect();
        let Some(steps) = buffers.remove(STEPS) else {
            bail!(
                "{}: no `{STEPS}` tensor; not an optimiser state",
                path.display()
            );
        };
        if steps.kind() != Kind::Int64 || steps.numel() != 1 {
            bail!("{}: `{STEPS}` is not one int64", path.display());
        }
        let expected = match optimizer {
            Optimizer::Sgd => ".momentum",
            Optimizer::Adam => ".exp_avg",
        };
        if let Some(odd) = buffers.keys().find(|k| {
            !k.ends_with(expected) && !(optimizer == Optimizer::Adam && k.ends_with(".exp_avg_sq"))
        }) {
            bail!(
                "{}: buffer `{odd}` does not belong to {optimizer:?}; the recipe changed its optimiser",
                path.display()
            );
        }
        Ok(OptimizerState {
            optimizer,
            momentum,
            weight_decay,
            steps: steps.int64_value(&[0]) as u64,
            buffers: buffers
                .into_iter()
                .map(|(n, t)| (n, t.to_device(device)))
                .collect(),
        })
    }
}

/// SGD's rule over one parameter's memory: L2 decay added to the gradient, the momentum buffer
/// (`first`: it starts as the gradient), the step, and the gradient zeroed (`zero_grad`: the
/// next backward accumulates into that storage). Four lanes at a time with SSE on x86_64,
/// whatever the optimiser makes of the scalar loop (at opt-level "s" it vectorised none): this
/// pass is memory-bound work over every trainable weight each step. `mulps`, `addps` and `subps` round
/// each lane as their scalar forms do, in the same order, so the bits are the scalar rule's.
fn sgd_pass(
    p: &mut [f32],
    g: &mut [f32],
    mut b: Option<&mut [f32]>,
    first: bool,
    wd: f32,
    momentum: f32,
    lr: f32,
) {
    let n = p.len();
    assert!(g.len() == n && b.as_ref().is_none_or(|b| b.len() == n));
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // Safety: SSE is part of x86_64, and each four lanes at `done` lie inside the three
        // slices, which have `n` elements each (asserted above).
        unsafe {
            let (wd4, momentum4, lr4) = (_mm_set1_ps(wd), _mm_set1_ps(momentum), _mm_set1_ps(lr));
            while done + 4 <= n {
                let p4 = _mm_loadu_ps(p.as_ptr().add(done));
                let mut g4 = _mm_loadu_ps(g.as_ptr().add(done));
                if wd != 0.0 {
                    g4 = _mm_add_ps(g4, _mm_mul_ps(p4, wd4));
                }
                if let Some(b) = b.as_deref_mut() {
                    if !first {
                        let b4 = _mm_loadu_ps(b.as_ptr().add(done));
                        g4 = _mm_add_ps(_mm_mul_ps(b4, momentum4), g4);
                    }
                    _mm_storeu_ps(b.as_mut_ptr().add(done), g4);
                }
                _mm_storeu_ps(
                    p.as_mut_ptr().add(done),
                    _mm_sub_ps(p4, _mm_mul_ps(g4, lr4)),
                );
                _mm_storeu_ps(g.as_mut_ptr().add(done), _mm_setzero_ps());
                done += 4;
            }
        }
    }
    for i in done..n {
        let mut gi = g[i];
        if wd != 0.0 {
            gi += p[i] * wd;
        }
        if let Some(b) = b.as_deref_mut() {
            b[i] = if first { gi } else { b[i] * momentum + gi };
            gi = b[i];
        }
        p[i] -= gi * lr;
        g[i] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    /// Minimises `sum((p - 3)^2)` from p = 0 and returns p after `steps` updates.
    fn descend(optimizer: Optimizer, lr: f64, steps: usize) -> f64 {
        let p = Tensor::zeros([1], (Kind::Double, Device::Cpu)).set_requires_grad(true);
        let mut state = OptimizerState::new(optimizer, 0.9, 0.0);
        for _ in 0..steps {
            let loss = (&p - 3.0).square().sum(Kind::Double);
            loss.backward();
            state.step(std::iter::once(("p", &p)), lr);
        }
        p.double_value(&[0])
    }

    #[test]
    fn sgd_with_momentum_follows_pytorchs_rule_by_hand() {
        // g = 2 (p - 3); buf_1 = g_1, buf_k = 0.9 buf + g; p -= 0.1 buf.
        let (mut p, mut buf) = (0.0f64, None::<f64>);
        for _ in 0..3 {
            let g = 2.0 * (p - 3.0);
            let b = buf.map_or(g, |b| 0.9 * b + g);
            buf = Some(b);
            p -= 0.1 * b;
        }
        assert!((descend(Optimizer::Sgd, 0.1, 3) - p).abs() < 1e-12);
    }

    #[test]
    fn the_single_pass_sgd_gives_the_tensor_expressions_bits() {
        let (rows, cols) = (37i64, 53i64);
        let start = Tensor::randn([rows, cols], (Kind::Float, Device::Cpu)) * 100.0;
        let weights = Tensor::randn([rows, cols], (Kind::Float, Device::Cpu));
        let contiguous = start.copy().set_requires_grad(true);
        // The same values in column-major order: not contiguous, so the tensor expressions.
        let strided = Tensor::empty_strided([rows, cols], [1, rows], (Kind::Float, Device::Cpu));
        let strided = {
            let mut s = strided;
            s.copy_(&start);
            s.set_requires_grad(true)
        };
        assert!(!strided.is_contiguous());
        let run = |p: &Tensor| {
            let mut state = OptimizerState::new(Optimizer::Sgd, 0.9, 0.0005);
            for step in 0..5 {
                let loss = (p * &weights).sum(Kind::Float) + p.square().sum(Kind::Float) * 1e-3;
                loss.backward();
                state.step(std::iter::once(("p", p)), 0.01 / (1.0 + step as f64));
            }
            // The buffer too: a last-bit difference in it can vanish in the parameter's
            // rounding.
            [p.detach(), state.buffers["p.momentum"].shallow_clone()].map(|t| {
                let v = Vec::<f32>::try_from(t.contiguous().view([-1])).unwrap();
                v.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            })
        };
        let (fast, general) = (run(&contiguous), run(&strided));
        assert_eq!(fast, general);
        let start: Vec<u32> = Vec::<f32>::try_from(start.view([-1]))
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect();
        assert_ne!(fast[0], start);
    }

    #[test]
    fn the_four_lane_pass_rounds_as_the_scalar_rule() {
        // Lengths around the lane width, each branch of the rule, the scalar rule written out.
        for n in [1usize, 3, 4, 5, 11] {
            for (wd, momentum, first) in [(0.0, 0.0, false), (5e-4, 0.0, false), (5e-4, 0.9, true)]
                .into_iter()
                .chain([(0.0, 0.9, false), (5e-4, 0.9, false)])
            {
                let wave = |k: f32| (0..n).map(|i| (i as f32 * k).sin()).collect::<Vec<f32>>();
                let (p0, g0, b0) = (wave(0.37), wave(1.3), wave(2.1));
                let (mut p, mut g, mut b) = (p0.clone(), g0.clone(), b0.clone());
                let buffer = (momentum != 0.0).then_some(&mut b[..]);
                sgd_pass(&mut p, &mut g, buffer, first, wd, momentum, 0.01);
                for i in 0..n {
                    let decayed = if wd != 0.0 { g0[i] + p0[i] * wd } else { g0[i] };
                    let step = match (momentum != 0.0, first) {
                        (false, _) => decayed,
                        (true, true) => decayed,
                        (true, false) => b0[i] * momentum + decayed,
                    };
                    assert_eq!(
                        p[i].to_bits(),
                        (p0[i] - step * 0.01).to_bits(),
                        "n {n} i {i}"
                    );
                    if momentum != 0.0 {
                        assert_eq!(b[i].to_bits(), step.to_bits());
                    }
                    assert_eq!(g[i], 0.0);
                }
            }
        }
    }

    #[test]
    fn adams_first_step_is_the_learning_rate_against_the_gradient() {
        // Bias-corrected m / sqrt(v) is sign(g) on the first step.
        assert!((descend(Optimizer::Adam, 0.01, 1) - 0.01).abs() < 1e-9);
        assert!((descend(Optimizer::Adam, 0.1, 200) - 3.0).abs() < 0.05);
    }

    #[test]
    fn a_saved_state_resumes_where_it_stopped() {
        let dir = std::env::temp_dir().join(format!("orchestrate-optim-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("state.safetensors");
        for optimizer in [Optimizer::Sgd, Optimizer::Adam] {
            let run = |split: Option<usize>| {
                let p = Tensor::zeros([2], (Kind::Float, Device::Cpu)).set_requires_grad(true);
                let mut state = OptimizerState::new(optimizer, 0.9, 0.01);
                for i in 0..6 {
                    if split == Some(i) {
                        state.save(&path).unwrap();
                        state =
                            OptimizerState::load(&path, optimizer, 0.9, 0.01, Device::Cpu).unwrap();
                    }
                    let loss = (&p - 3.0).square().sum(Kind::Float);
                    loss.backward();
                    state.step(std::iter::once(("p", &p)), 0.05);
                }
                (Vec::<f32>::try_from(p.detach()).unwrap(), state.steps())
            };
            assert_eq!(run(None), run(Some(3)), "{optimizer:?}");
        }
        let wrong = OptimizerState::load(&path, Optimizer::Sgd, 0.9, 0.0, Device::Cpu)
            .err()
            .unwrap();
        assert!(
            format!("{wrong:#}").contains("changed its optimiser"),
            "{wrong:#}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
