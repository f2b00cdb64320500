//! Franka Panda forward kinematics from the maker's modified DH table (Craig convention), the
//! hand and TCP frames, and the joint limits.

use std::f64::consts::FRAC_PI_2;

use parry3d_f64::math::{Pose3, Rot3, Vector};

/// Joint angles q1..q7 (rad).
pub type Joints = [f64; 7];

/// (a, d, alpha) of joints 1..7: T_{i-1,i} = RotX(alpha) TransX(a) RotZ(q_i) TransZ(d).
pub const DH: [(f64, f64, f64); 7] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -FRAC_PI_2),
    (0.0, 0.316, FRAC_PI_2),
    (0.0825, 0.0, FRAC_PI_2),
    (-0.0825, 0.384, -FRAC_PI_2),
    (0.0, 0.0, FRAC_PI_2),
    (0.088, 0.0, FRAC_PI_2),
];
/// Link 7 to the flange, along z.
pub const FLANGE_D: f64 = 0.107;
/// The hand is the flange turned by -pi/4 about z; the TCP lies this far along hand z.
pub const HAND_TCP: f64 = 0.1034;

pub const Q_MIN: Joints = [
    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
];
pub const Q_MAX: Joints = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];

/// The maker's `ready` configuration: the TCP 0.487 m above the base plane, pointing down.
pub const READY: Joints = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> Pose3 {
    let r_alpha = Rot3::from_rotation_x(alpha);
    let rotation = r_alpha * Rot3::from_rotation_z(theta);
    let translation = r_alpha * Vector::new(a, 0.0, 0.0) + rotation * Vector::new(0.0, 0.0, d);
    Pose3::from_parts(translation, rotation)
}

/// T_base_link_i for links 1..7 (index 0..6) and the flange (index 7).
pub fn link_frames(q: &Joints) -> [Pose3; 8] {
    let mut frames = [Pose3::identity(); 8];
    let mut t = Pose3::identity();
    for (i, &(a, d, alpha)) in DH.iter().enumerate() {
        t = t * dh(a, d, alpha, q[i]);
        frames[i] = t;
    }
    frames[7] = t * Pose3::from_translation(Vector::new(0.0, 0.0, FLANGE_D));
    frames
}

/// T_flange_hand.
pub fn t_flange_hand() -> Pose3 {
    Pose3::from_rotation(Rot3::from_rotation_z(-std::f64::consts::FRAC_PI_4))
}

/// T_flange_tcp: the hand turned, then 0.1034 m along its z (0.2104 m from link 7 in all).
pub fn t_flange_tcp() -> Pose3 {
    t_flange_hand() * Pose3::from_translation(Vector::new(0.0, 0.0, HAND_TCP))
}

/// T_base_tcp.
pub fn tcp(q: &Joints) -> Pose3 {
    link_frames(q)[7] * t_flange_tcp()
}

pub fn within_limits(q: &Joints) -> bool {
    q.iter()
        .zip(Q_MIN.iter().zip(&Q_MAX))
        .all(|(x, (lo, hi))| (lo..=hi).contains(&x))
}

/// Position (m) and rotation angle (rad) between two poses.
pub fn pose_error(a: &Pose3, b: &Pose3) -> (f64, f64) {
    let position = (a.translation - b.translation).length();
    let angle = (a.rotation.inverse() * b.rotation).to_axis_angle().1;
    let angle = if angle > std::f64::consts::PI {
        std::f64::consts::TAU - angle
    } else {
        angle
    };
    (position, angle)
}

#[cfg(test)]
mod tests {
    use parry3d_f64::math::Mat3;

    use super::*;

    #[test]
    fn zero_puts_the_flange_at_the_published_point() {
        let flange = link_frames(&[0.0; 7])[7].translation;
        assert!(
            (flange - Vector::new(0.088, 0.0, 0.926)).length() < 1e-12,
            "{flange}"
        );
    }

    #[test]
    fn ready_points_the_tcp_straight_down() {
        let q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
        let flange = link_frames(&q)[7].translation;
        assert!(
            (flange - Vector::new(0.307, 0.0, 0.5903)).length() < 1e-3,
            "{flange}"
        );
        let t = tcp(&q);
        assert!(
            (t.translation - Vector::new(0.307, 0.0, 0.4869)).length() < 1e-3,
            "{t:?}"
        );
        let r = Mat3::from_quat(t.rotation);
        let down = Mat3::from_diagonal(Vector::new(1.0, -1.0, -1.0));
        for (got, want) in
            [r.x_axis, r.y_axis, r.z_axis]
                .iter()
                .zip([down.x_axis, down.y_axis, down.z_axis])
        {
            assert!((*got - want).length() < 2e-3, "{r}");
        }
        assert!(within_limits(&READY) && within_limits(&q));
        assert!(!within_limits(&[0.0; 7]), "q4 = 0 is past its limit");
    }

    #[test]
    fn link_7_to_tcp_is_0_2104_along_z() {
        let q = [0.1, -0.5, 0.2, -2.0, 0.3, 1.5, 0.4];
        let t = link_frames(&q)[6].inverse() * tcp(&q);
        assert!((t.translation - Vector::new(0.0, 0.0, 0.2104)).length() < 1e-12);
        let (p, a) = pose_error(
            &Pose3::identity(),
            &Pose3::from_rotation(Rot3::from_rotation_z(0.3)),
        );
        assert!(p == 0.0 && (a - 0.3).abs() < 1e-12);
    }
}
