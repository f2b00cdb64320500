//! The hand's TCP along a straight Cartesian move with a minimum-jerk profile: at rest at both
//! ends, smooth in acceleration, its peak speed 1.875 times its mean, as a position-controlled
//! arm moves between two poses.

use parry3d_f64::math::Pose3;

/// The mean-to-peak speed ratio of the minimum-jerk profile.
const PEAK_OVER_MEAN: f64 = 1.875;
/// The arm's largest turning rate of the hand along a move (rad/s).
const TURN_RATE: f64 = 1.0;
/// No move is shorter (s): a pose reached at once would be a jump.
const SHORTEST_S: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TcpPath {
    from: Pose3,
    to: Pose3,
    duration: f64,
}

impl TcpPath {
    pub fn new(from: Pose3, to: Pose3, duration: f64) -> TcpPath {
        TcpPath {
            from,
            to,
            duration: duration.max(SHORTEST_S),
        }
    }

    /// The move whose peak speed is `speed` (m/s) and whose turn stays within the arm's rate.
    pub fn at_speed(from: Pose3, to: Pose3, speed: f64) -> TcpPath {
        let distance = (to.translation - from.translation).length();
        let angle = from.rotation.angle_between(to.rotation);
        let duration = PEAK_OVER_MEAN * (distance / speed).max(angle / TURN_RATE);
        TcpPath::new(from, to, duration)
    }

    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The pose at `t` seconds from the start (the end after the duration).
    pub fn at(&self, t: f64) -> Pose3 {
        let tau = (t / self.duration).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        self.from.lerp(&self.to, s)
    }
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Vector;

    use super::*;

    #[test]
    fn a_move_starts_and_ends_at_rest_and_peaks_at_its_speed() {
        let to = Pose3::from_translation(Vector::new(0.3, 0.0, 0.0));
        let path = TcpPath::at_speed(Pose3::IDENTITY, to, 0.25);
        assert!((path.duration() - 1.875 * 1.2).abs() < 1e-12);
        let x = |t: f64| path.at(t).translation.x;
        let dt = 1e-4;
        assert!(x(dt) < 1e-9);
        assert!((x(path.duration()) - 0.3).abs() < 1e-12);
        let mid = path.duration() / 2.0;
        let peak = (x(mid + dt) - x(mid - dt)) / (2.0 * dt);
        assert!((peak - 0.25).abs() < 1e-6, "{peak}");
    }
}
