//! Success rates with their confidence intervals: what every evaluation, label comparison and
//! sweep reports, below the modules that count the successes.

use serde::{Deserialize, Serialize};

/// A success rate with its 95% Wilson score interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    pub successes: usize,
    pub trials: usize,
    pub rate: f64,
    pub ci95: [f64; 2],
}

impl Rate {
    pub fn new(successes: usize, trials: usize) -> Rate {
        Rate {
            successes,
            trials,
            rate: if trials == 0 {
                0.0
            } else {
                successes as f64 / trials as f64
            },
            ci95: wilson(successes, trials, 1.959_963_984_540_054),
        }
    }
}

/// Wilson's score interval for `k` successes in `n` trials at `z` standard deviations; no
/// trials say nothing: [0, 1].
pub fn wilson(k: usize, n: usize, z: f64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_the_closed_form() {
        // 18 of 20: the textbook interval [0.699, 0.972].
        let [lo, hi] = wilson(18, 20, 1.959_963_984_540_054);
        assert!(
            (lo - 0.6990).abs() < 5e-4 && (hi - 0.9721).abs() < 5e-4,
            "{lo} {hi}"
        );
        // All or nothing stays inside [0, 1] and leaves room on the open side.
        let [lo, hi] = wilson(20, 20, 1.96);
        assert!(
            lo > 0.8 && lo < 0.85 && (hi - 1.0).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0, 1.96), [0.0, 1.0]);
    }
}
