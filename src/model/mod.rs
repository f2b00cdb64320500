//! The grasp-quality network (GQCNN-2.0) in libtorch through tch: the architecture as data,
//! the network and its file format, training and fine-tuning, and the metrics they report.
//!
//! Only worker processes call into this module (see `src/bin/orchestrate-torch.rs`): loading
//! libtorch costs a process about 0.3 s, which the orchestrator's no-op runs cannot afford.

pub mod arch;
pub mod curves;
pub mod device;
pub mod job;
pub mod metrics;
pub mod net;
pub mod numerics;
pub mod optim;
pub mod planner;
pub mod recipe;
pub mod train;

pub use arch::Architecture;
pub use net::{Gqcnn, ModelMeta, Normalisation};
pub use train::{Curves, TrainConfig};

use tch::{Kind, Tensor};

/// Makes glibc keep what libtorch frees for its next allocation instead of returning it to the
/// kernel; a process that runs libtorch work calls it first. A batch's activations (67 MB for
/// 256 crops at conv1) are above glibc's largest mmap threshold, so each was mapped, faulted in
/// page by page, zeroed and unmapped again: a quarter of the frozen prefix's time, in the
/// kernel. Where memory comes from changes no value.
pub fn keep_freed_memory() {
    // Safety: mallopt only sets the allocator's parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}

/// TensorFlow's `local_response_normalization` on an NCHW tensor:
/// `x / (bias + alpha * sum_{|c'-c| <= radius} x[c']^2) ^ beta`.
///
/// Unlike `torch.nn.LocalResponseNorm`, alpha is *not* divided by the window size; GQCNN-2.0's
/// weights were trained with this definition (radius 2, alpha 2e-5, beta 0.75, bias 1).
pub fn local_response_norm(x: &Tensor, radius: i64, alpha: f64, beta: f64, bias: f64) -> Tensor {
    // The window sum is a 1 x 1 convolution with a banded channel matrix (1 where the channels
    // are at most `radius` apart): one GEMM, four times faster on 2 cores than the running
    // average pool over a padded channel axis that PyTorch's own LRN uses, which took as long
    // as the 5 x 5 convolution before it.
    let channels = x.size()[1];
    let band: Vec<f32> = (0..channels * channels)
        .map(|i| f32::from(u8::from((i / channels - i % channels).abs() <= radius)))
        .collect();
    let band = Tensor::from_slice(&band)
        .reshape([channels, channels, 1, 1])
        .to_kind(x.kind())
        .to_device(x.device());
    let sum = x
        .square()
        .conv2d(&band, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
    x / (sum * alpha + bias).pow_tensor_scalar(beta)
}

/// The tensor element type every model uses.
pub const KIND: Kind = Kind::Float;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lrn_matches_tensorflows_definition_by_hand() {
        // One pixel, five channels 1..5; radius 1, alpha 0.5, beta 0.5, bias 1.
        let x = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0, 5.0]).reshape([1, 5, 1, 1]);
        let y = local_response_norm(&x, 1, 0.5, 0.5, 1.0);
        let got: Vec<f32> = y.flatten(0, -1).try_into().unwrap();
        // channel c: x_c / sqrt(1 + 0.5 * (x_{c-1}^2 + x_c^2 + x_{c+1}^2))
        let sums: [f32; 5] = [
            1.0 + 4.0,
            1.0 + 4.0 + 9.0,
            4.0 + 9.0 + 16.0,
            9.0 + 16.0 + 25.0,
            16.0 + 25.0,
        ];
        for (c, s) in sums.iter().enumerate() {
            let want = (c as f32 + 1.0) / (1.0 + 0.5 * s).sqrt();
            assert!(
                (got[c] - want).abs() < 1e-6,
                "channel {c}: {} vs {want}",
                got[c]
            );
        }
    }

    /// The running-average form (PyTorch's `local_response_norm`, scaled to TensorFlow's alpha).
    fn lrn_by_pooling(x: &Tensor, radius: i64, alpha: f64, beta: f64, bias: f64) -> Tensor {
        let window = 2 * radius + 1;
        let sum = x
            .square()
            .unsqueeze(1)
            .constant_pad_nd([0, 0, 0, 0, radius, radius])
            .avg_pool3d(
                [window, 1, 1],
                [1, 1, 1],
                [0, 0, 0],
                false,
                true,
                None::<i64>,
            )
            .squeeze_dim(1)
            * window as f64;
        x / (sum * alpha + bias).pow_tensor_scalar(beta)
    }

    #[test]
    fn lrn_by_convolution_equals_the_pooled_form() {
        tch::manual_seed(4);
        let x = Tensor::randn([8, 64, 16, 16], (KIND, tch::Device::Cpu)).relu() * 30.0;
        let a = local_response_norm(&x, 2, 2e-5, 0.75, 1.0);
        let b = lrn_by_pooling(&x, 2, 2e-5, 0.75, 1.0);
        // Equal to float rounding: the sums are the same, accumulated in another order.
        let worst = f64::try_from((&a - &b).abs().max()).unwrap();
        let scale = f64::try_from(b.abs().max()).unwrap();
        assert!(scale > 10.0 && worst <= 1e-6 * scale, "{worst} of {scale}");
    }

    #[test]
    fn lrn_keeps_the_shape_and_the_kind() {
        let x = Tensor::randn([2, 64, 16, 16], (KIND, tch::Device::Cpu));
        let y = local_response_norm(&x, 2, 2e-5, 0.75, 1.0);
        assert_eq!(y.size(), vec![2, 64, 16, 16]);
        assert_eq!(y.kind(), KIND);
    }
}
