//! Analytic grasp quality of a parallel-jaw grasp: two-contact force closure and the
//! Ferrari-Canny L1 metric with soft-finger contacts.

use parry3d_f64::math::Vector;

use super::hull6::{W6, origin_depth};

/// A contact between a finger pad and the part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    pub point: Vector,
    /// Unit surface normal pointing into the part.
    pub normal_in: Vector,
}

/// The contact model: Coulomb friction discretised into a cone, soft-finger torsion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactModel {
    pub friction: f64,
    pub cone_edges: usize,
    /// Radius of the soft contact patch (m); its torsional friction adds two wrenches.
    pub patch_radius: f64,
    /// Torques are multiplied by this, making them commensurate with forces (1/m).
    pub torque_scale: f64,
}

impl Default for ContactModel {
    /// Dex-Net's values.
    fn default() -> Self {
        ContactModel {
            friction: 0.5,
            cone_edges: 8,
            patch_radius: 0.005,
            torque_scale: 1000.0,
        }
    }
}

/// Nguyen's test: each contact's inward normal within the friction cone about the line
/// joining the contacts.
pub fn force_closure(a: &Contact, b: &Contact, friction: f64) -> bool {
    let ab = b.point - a.point;
    let len = ab.length();
    if len == 0.0 || friction < 0.0 {
        return false;
    }
    let axis = ab / len;
    let cos_limit = friction.atan().cos();
    a.normal_in.dot(axis) >= cos_limit && b.normal_in.dot(-axis) >= cos_limit
}

/// The unit wrenches the contacts can apply about `com`: friction-cone edges and torsion.
pub fn wrenches(contacts: &[Contact], com: Vector, model: &ContactModel) -> Vec<W6> {
    let mut out = Vec::with_capacity(contacts.len() * (model.cone_edges + 2));
    for c in contacts {
        let n = c.normal_in;
        let t1 = n.any_orthonormal_vector();
        let t2 = n.cross(t1);
        let arm = c.point - com;
        for j in 0..model.cone_edges {
            let theta = std::f64::consts::TAU * j as f64 / model.cone_edges as f64;
            let f = n + model.friction * (theta.cos() * t1 + theta.sin() * t2);
            let tau = arm.cross(f) * model.torque_scale;
            out.push([f.x, f.y, f.z, tau.x, tau.y, tau.z]);
        }
        if model.patch_radius > 0.0 {
            let torsion = std::f64::consts::PI
                * model.patch_radius.powi(2)
                * model.friction
                * model.torque_scale;
            for s in [1.0, -1.0] {
                let tau = n * (s * torsion);
                out.push([0.0, 0.0, 0.0, tau.x, tau.y, tau.z]);
            }
        }
    }
    out
}

/// Ferrari-Canny L1: the radius of the largest ball about the origin inside the grasp wrench
/// space; zero when the grasp cannot resist every disturbance.
pub fn ferrari_canny_l1(contacts: &[Contact], com: Vector, model: &ContactModel) -> f64 {
    origin_depth(&wrenches(contacts, com, model))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn antipodal_on_cube(half: f64) -> [Contact; 2] {
        [
            Contact {
                point: Vector::new(-half, 0.0, 0.0),
                normal_in: Vector::X,
            },
            Contact {
                point: Vector::new(half, 0.0, 0.0),
                normal_in: Vector::NEG_X,
            },
        ]
    }

    #[test]
    fn antipodal_contacts_on_a_cube_are_force_closure() {
        let [a, b] = antipodal_on_cube(0.02);
        assert!(force_closure(&a, &b, 0.5));
    }

    #[test]
    fn tangential_contacts_are_not_force_closure() {
        // Both contacts on the same face, pushing along its normal: the line joining them is
        // perpendicular to the normals.
        let a = Contact {
            point: Vector::new(0.02, -0.01, 0.0),
            normal_in: Vector::NEG_X,
        };
        let b = Contact {
            point: Vector::new(0.02, 0.01, 0.0),
            normal_in: Vector::NEG_X,
        };
        assert!(!force_closure(&a, &b, 0.5));
        assert_eq!(
            ferrari_canny_l1(&[a, b], Vector::ZERO, &ContactModel::default()),
            0.0
        );
    }

    #[test]
    fn the_4cm_cube_reference_values() {
        // Two antipodal soft contacts on a 4 cm cube, friction 0.5, 8 cone edges, r = 5 mm.
        let contacts = antipodal_on_cube(0.02);
        // Torque scale 50: about 0.0019 in the reference. Torque about the grasp axis can only
        // come from torsional friction, so the metric is bounded by pi r^2 mu s = 0.00196.
        let model = ContactModel {
            torque_scale: 50.0,
            ..ContactModel::default()
        };
        let q50 = ferrari_canny_l1(&contacts, Vector::ZERO, &model);
        assert!((q50 - 0.0019).abs() < 0.0001, "torque scale 50: {q50}");
        // Torque scale 1000: the same bound is 0.0393; Qhull (scipy's ConvexHull, option QJ)
        // on these 20 wrenches puts the nearest facet at 0.0390985036, and so does this hull.
        // (The reference's "about 0.0076" at scale 1000 does not follow from this definition;
        // it is what pi r^2 mu s gives for r = 1 cm at s = 50.)
        let q1000 = ferrari_canny_l1(&contacts, Vector::ZERO, &ContactModel::default());
        assert!(
            (q1000 - 0.0390985036).abs() < 1e-9,
            "torque scale 1000: {q1000}"
        );
    }

    #[test]
    fn more_friction_gives_a_better_grasp() {
        let contacts = antipodal_on_cube(0.02);
        let q = |friction| {
            ferrari_canny_l1(
                &contacts,
                Vector::ZERO,
                &ContactModel {
                    friction,
                    ..ContactModel::default()
                },
            )
        };
        assert!(q(0.8) > q(0.5) && q(0.5) > q(0.2) && q(0.2) > 0.0);
    }
}
