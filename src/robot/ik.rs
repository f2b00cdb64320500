//! Analytic inverse kinematics of the Panda after He & Liu (ICCMA 2021): q7 is the free
//! parameter; given it, the wrist geometry fixes q4 (two elbow folds), two cases give q6, two
//! more give (q1, q2), and q3 and q5 follow: up to 8 solutions. Every solution is checked by forward kinematics: near q2 = 0 the
//! construction degenerates and can return configurations that miss the pose.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

use parry3d_f64::math::{Mat3, Pose3, Vector};

use super::kinematics::{FLANGE_D, HAND_TCP, Joints, Q_MAX, Q_MIN, pose_error, tcp, within_limits};

const D1: f64 = 0.333;
const D3: f64 = 0.316;
const D5: f64 = 0.384;
const A4: f64 = 0.0825;
const A7: f64 = 0.088;
/// Link 7 to the TCP.
const D7E: f64 = FLANGE_D + HAND_TCP;

/// How close a solution's TCP must come to the target.
pub const POSITION_TOLERANCE: f64 = 1e-6;
pub const ANGLE_TOLERANCE: f64 = 1e-6;

/// The TCP's farthest distance from the shoulder (joint 2's origin): the upper arm and forearm
/// straight, the wrist offset and the hand in line (m).
pub fn reach() -> f64 {
    (A4 * A4 + D3 * D3).sqrt() + (A4 * A4 + D5 * D5).sqrt() + A7 + D7E
}

/// The shoulder (joint 2's origin) in the base frame.
pub const SHOULDER_HEIGHT: f64 = D1;

fn rows(r0: Vector, r1: Vector, r2: Vector) -> Mat3 {
    Mat3::from_cols(r0, r1, r2).transpose()
}

/// `angle` moved by whole turns into `[lo, hi]`, if some turn lands there.
fn into_range(angle: f64, lo: f64, hi: f64) -> Option<f64> {
    [angle, angle - TAU, angle + TAU]
        .into_iter()
        .find(|a| (lo..=hi).contains(a))
}

/// Every joint solution for T_base_tcp = `target` with the given q7, within the limits and
/// verified by forward kinematics. `q1_singular` is used for q1 where q2 = 0 leaves it free.
pub fn solve(target: &Pose3, q7: f64, q1_singular: f64) -> Vec<Joints> {
    let ll24 = A4 * A4 + D3 * D3;
    let ll46 = A4 * A4 + D5 * D5;
    let (l24, l46) = (ll24.sqrt(), ll46.sqrt());
    let theta_h46 = (D5 / A4).atan();
    let theta_342 = (D3 / A4).atan();
    let theta_46h = (A4 / D5).atan();

    let r_ee = Mat3::from_quat(target.rotation);
    let z_ee = r_ee.z_axis;
    let p7 = target.translation - D7E * z_ee;
    let x_ee_6 = Vector::new((q7 - FRAC_PI_4).cos(), -(q7 - FRAC_PI_4).sin(), 0.0);
    let x6 = (r_ee * x_ee_6).normalize();
    let p6 = p7 - A7 * x6;

    // q4 from the triangle shoulder (O2), elbow (O4), wrist (O6).
    let p2 = Vector::new(0.0, 0.0, D1);
    let v26 = p6 - p2;
    let ll26 = v26.length_squared();
    let l26 = ll26.sqrt();
    if l24 + l46 < l26 || l24 + l26 < l46 || l26 + l46 < l24 {
        return Vec::new();
    }
    let theta246 = ((ll24 + ll46 - ll26) / (2.0 * l24 * l46))
        .clamp(-1.0, 1.0)
        .acos();
    let theta462 = ((ll26 + ll46 - ll24) / (2.0 * l26 * l46))
        .clamp(-1.0, 1.0)
        .acos();
    let mut solutions = Vec::new();
    for (theta246, theta462) in BRANCHES.iter().map(|f| f(theta246, theta462)) {
        let q4 = theta246 + theta_h46 + theta_342 - TAU;
        if !(Q_MIN[3]..=Q_MAX[3]).contains(&q4) {
            continue;
        }

        // q6: two cases.
        let theta26h = theta_46h + theta462;
        let d26 = -l26 * theta26h.cos();
        let z6 = z_ee.cross(x6);
        let y6 = z6.cross(x6);
        let r6 = Mat3::from_cols(x6, y6.normalize(), z6.normalize());
        let v6_62 = r6.transpose() * (-v26);
        let phi6 = v6_62.y.atan2(v6_62.x);
        let sin_theta6 = d26 / v6_62.x.hypot(v6_62.y);
        if sin_theta6.abs() > 1.0 {
            continue;
        }
        let theta6 = sin_theta6.asin();

        for q6 in [PI - theta6 - phi6, theta6 - phi6] {
            let Some(q6) = into_range(q6, Q_MIN[5], Q_MAX[5]) else {
                continue;
            };
            // q1, q2: the direction from the shoulder to the point P where the axes of joints 3
            // and 5 meet the plane of the arm.
            let theta_p26 = 3.0 * FRAC_PI_2 - theta462 - theta246 - theta_342;
            let theta_p = PI - theta_p26 - theta26h;
            let lp6 = l26 * theta_p26.sin() / theta_p.sin();
            let z5 = r6 * Vector::new(q6.sin(), q6.cos(), 0.0);
            let v2p = p6 - lp6 * z5 - p2;
            let l2p = v2p.length();
            // Only an exactly vertical upper arm leaves q1 free; close to it atan2 still holds and
            // the forward check below rejects what precision loses.
            let shoulders: Vec<(f64, f64)> = if v2p.x.hypot(v2p.y) < 1e-9 * l2p {
                vec![(q1_singular, 0.0)]
            } else {
                let q1 = v2p.y.atan2(v2p.x);
                let q2 = (v2p.z / l2p).acos();
                let q1_flipped = if q1 < 0.0 { q1 + PI } else { q1 - PI };
                vec![(q1, q2), (q1_flipped, -q2)]
            };
            for (q1, q2) in shoulders {
                // q3 from the arm plane, q5 from the forearm.
                let z3 = v2p / l2p;
                let y3 = (-v26.cross(v2p)).normalize();
                let x3 = y3.cross(z3);
                let (s1, c1) = q1.sin_cos();
                let (s2, c2) = q2.sin_cos();
                let r1 = rows(
                    Vector::new(c1, -s1, 0.0),
                    Vector::new(s1, c1, 0.0),
                    Vector::new(0.0, 0.0, 1.0),
                );
                let r1_2 = rows(
                    Vector::new(c2, -s2, 0.0),
                    Vector::new(0.0, 0.0, 1.0),
                    Vector::new(-s2, -c2, 0.0),
                );
                let r2 = r1 * r1_2;
                let x2_3 = r2.transpose() * x3;
                let q3 = x2_3.z.atan2(x2_3.x);
                let vh4 = p2 + D3 * z3 + A4 * x3 - p6 + D5 * z5;
                let (s6, c6) = q6.sin_cos();
                let r5_6 = rows(
                    Vector::new(c6, -s6, 0.0),
                    Vector::new(0.0, 0.0, -1.0),
                    Vector::new(s6, c6, 0.0),
                );
                let r5 = r6 * r5_6.transpose();
                let v5_h4 = r5.transpose() * vh4;
                let q5 = -v5_h4.y.atan2(v5_h4.x);
                let q = [q1, q2, q3, q4, q5, q6, q7];
                if within_limits(&q) && reaches(&q, target) {
                    solutions.push(q);
                }
            }
        }
    }
    solutions
}

/// The elbow's two folds: the triangle shoulder-elbow-wrist folded one way or the other (the
/// interior angles at the elbow and the wrist mirrored). He & Liu keep only the first; the
/// second is the one within the limits for a nearly straight elbow (q4 in about -0.93..-0.07),
/// and without it 15% of random configurations were not recovered.
type Branch = fn(f64, f64) -> (f64, f64);
const BRANCHES: [Branch; 2] = [|a, b| (a, b), |a, b| (TAU - a, -b)];

/// Whether forward kinematics of `q` puts the TCP on `target`.
pub fn reaches(q: &Joints, target: &Pose3) -> bool {
    let (position, angle) = pose_error(&tcp(q), target);
    position <= POSITION_TOLERANCE && angle <= ANGLE_TOLERANCE
}

/// `n` values of q7 spread evenly over its range, ends included.
pub fn q7_samples(n: usize) -> Vec<f64> {
    let (lo, hi) = (Q_MIN[6], Q_MAX[6]);
    match n {
        0 => Vec::new(),
        1 => vec![(lo + hi) / 2.0],
        _ => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::robot::kinematics::READY;

    #[test]
    fn the_ready_pose_is_recovered() {
        let target = tcp(&READY);
        let solutions = solve(&target, READY[6], 0.0);
        assert!(!solutions.is_empty());
        assert!(
            solutions
                .iter()
                .any(|q| q.iter().zip(&READY).all(|(a, b)| (a - b).abs() < 1e-6))
        );
    }

    #[test]
    fn random_configurations_are_recovered_within_a_micrometre() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let trials = 2000;
        let mut recovered = 0;
        for _ in 0..trials {
            let q: Joints = std::array::from_fn(|i| rng.random_range(Q_MIN[i]..=Q_MAX[i]));
            let target = tcp(&q);
            let solutions = solve(&target, q[6], q[0]);
            for s in &solutions {
                assert!(within_limits(s) && reaches(s, &target), "{s:?} for {q:?}");
            }
            if solutions
                .iter()
                .any(|s| s.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-5))
            {
                recovered += 1;
            }
        }
        let rate = recovered as f64 / trials as f64;
        eprintln!("IK recovered {recovered} of {trials} random configurations ({rate:.4})");
        assert!(rate > 0.99, "{rate}");
    }

    #[test]
    fn an_unreachable_pose_has_no_solution() {
        let far = Pose3::from_translation(Vector::new(1.5, 0.0, 0.5));
        assert!(
            q7_samples(15)
                .iter()
                .all(|&q7| solve(&far, q7, 0.0).is_empty())
        );
        assert_eq!(q7_samples(3), vec![Q_MIN[6], 0.0, Q_MAX[6]]);
    }
}
