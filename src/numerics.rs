//! The `numerics` setting: whether a computation that can round more than one way must give
//! the same bits on every machine. Its own module, under both the policy (whose spec holds
//! it) and the model (which pins libtorch to it, `model::numerics`).

use serde::{Deserialize, Serialize};

/// The `numerics` setting of a training (`train.numerics`) or a policy (`policy.numerics`).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Bit for bit the same bytes on every x86-64 machine with AVX2 and at any `-j`.
    #[default]
    Exact,
    /// Whatever this machine does fastest; the key names the machine's class.
    Fast,
}
