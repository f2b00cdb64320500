//! Collision bodies: the arm as the maker's planning capsules (radius plus a safety margin),
//! and static worlds of posed shapes (table, platform, fixtures, the camera's dummy body, the
//! part) queried with parry behind bounding-box tests.

use std::f64::consts::FRAC_PI_4;

use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use parry3d_f64::query::contact;
use parry3d_f64::shape::{Capsule, Shape, SharedShape};

use super::kinematics::{Joints, link_frames};

/// Penetration (m) beyond which two bodies count as colliding rather than touching: resting and
/// inserted parts touch their supports.
pub const TOUCH: f64 = 1e-4;

/// A capsule of the maker's coarse collision model, in its link's frame.
struct LinkCapsule {
    link: usize,
    name: &'static str,
    from: [f64; 3],
    to: [f64; 3],
    radius: f64,
}

const fn capsule(
    link: usize,
    name: &'static str,
    from: [f64; 3],
    to: [f64; 3],
    radius: f64,
) -> LinkCapsule {
    LinkCapsule {
        link,
        name,
        from,
        to,
        radius,
    }
}

/// Links 0 (the base) to 7; the hand is modelled by the gripper's boxes instead of its two
/// capsules, whose lower one would swallow the grasped part.
const LINK_CAPSULES: [LinkCapsule; 10] = [
    capsule(0, "link0", [-0.09, 0.0, 0.06], [-0.06, 0.0, 0.06], 0.06),
    capsule(1, "link1", [0.0, 0.0, -0.333], [0.0, 0.0, -0.05], 0.06),
    capsule(2, "link2", [0.0, 0.0, -0.06], [0.0, 0.0, 0.06], 0.06),
    capsule(3, "link3", [0.0, 0.0, -0.22], [0.0, 0.0, -0.07], 0.06),
    capsule(4, "link4", [0.0, 0.0, -0.06], [0.0, 0.0, 0.06], 0.06),
    capsule(5, "link5", [0.0, 0.0, -0.31], [0.0, 0.0, -0.21], 0.06),
    capsule(5, "link5", [0.0, 0.08, -0.20], [0.0, 0.08, -0.06], 0.025),
    capsule(6, "link6", [0.0, 0.0, -0.07], [0.0, 0.0, 0.01], 0.05),
    capsule(7, "link7", [0.0, 0.0, -0.06], [0.0, 0.0, 0.08], 0.04),
    capsule(7, "link7", [0.055, 0.0, 0.082], [0.065, 0.0, 0.082], 0.03),
];

/// Links fixed to the table: they stand on it, so touching it is no collision.
pub fn mounted(link_name: &str) -> bool {
    matches!(link_name, "link0" | "link1")
}

/// The arm's capsules, ready to be posed at a configuration.
pub struct Arm {
    pub t_world_base: Pose3,
    capsules: Vec<(usize, &'static str, Capsule)>,
}

impl Arm {
    pub fn new(t_world_base: Pose3, margin: f64) -> Arm {
        // link7's capsules are given in link 7 turned by pi/4 about z.
        let link7 = Rot3::from_rotation_z(FRAC_PI_4);
        let capsules = LINK_CAPSULES
            .iter()
            .map(|c| {
                let (mut a, mut b) = (Vector::from(c.from), Vector::from(c.to));
                if c.link == 7 {
                    (a, b) = (link7 * a, link7 * b);
                }
                (c.link, c.name, Capsule::new(a, b, c.radius + margin))
            })
            .collect();
        Arm {
            t_world_base,
            capsules,
        }
    }

    /// Each capsule's link (0 the base, 7 the last), name and shape in the link's frame.
    pub fn capsules(&self) -> &[(usize, &'static str, Capsule)] {
        &self.capsules
    }

    /// Each capsule's link name, world pose and shape at `q`, with T_world_flange.
    pub fn posed(&self, q: &Joints) -> (Vec<(&'static str, Pose3, &Capsule)>, Pose3) {
        let frames = link_frames(q);
        let t_world_link = |link: usize| {
            if link == 0 {
                self.t_world_base
            } else {
                self.t_world_base * frames[link - 1]
            }
        };
        let posed = self
            .capsules
            .iter()
            .map(|(link, name, shape)| (*name, t_world_link(*link), shape))
            .collect();
        (posed, self.t_world_base * frames[7])
    }
}

/// A static body of a world.
pub struct Body {
    pub name: String,
    pub pose: Pose3,
    pub shape: SharedShape,
    aabb: Aabb,
}

/// Static bodies to test moving ones against.
#[derive(Default)]
pub struct World {
    bodies: Vec<Body>,
}

impl World {
    pub fn add(&mut self, name: &str, pose: Pose3, shape: SharedShape) {
        let aabb = shape.compute_aabb(&pose);
        self.bodies.push(Body {
            name: name.to_string(),
            pose,
            shape,
            aabb,
        });
    }

    /// The first body, other than those `skip` names, that `shape` at `pose` penetrates by
    /// more than [`TOUCH`].
    pub fn hit(
        &self,
        pose: &Pose3,
        shape: &dyn Shape,
        skip: impl Fn(&str) -> bool,
    ) -> Option<&str> {
        let aabb = shape.compute_aabb(pose);
        self.bodies
            .iter()
            .filter(|b| b.aabb.intersects(&aabb) && !skip(&b.name))
            .find(|b| {
                matches!(contact(pose, shape, &b.pose, b.shape.as_ref(), 0.0),
                    Ok(Some(c)) if c.dist < -TOUCH)
            })
            .map(|b| b.name.as_str())
    }
}

#[cfg(test)]
mod tests {
    use parry3d_f64::shape::Cuboid;

    use super::*;
    use crate::robot::ik::solve;
    use crate::robot::kinematics::{READY, tcp};

    fn table() -> World {
        let mut w = World::default();
        w.add(
            "table",
            Pose3::from_translation(Vector::new(0.0, 0.0, -0.025)),
            SharedShape::new(Cuboid::new(Vector::new(0.75, 0.75, 0.025))),
        );
        w
    }

    fn first_collision(arm: &Arm, q: &Joints, world: &World) -> Option<(&'static str, String)> {
        let (capsules, _) = arm.posed(q);
        capsules.iter().find_map(|(name, pose, shape)| {
            world
                .hit(pose, *shape, |b| b == "table" && mounted(name))
                .map(|b| (*name, b.to_string()))
        })
    }

    #[test]
    fn the_ready_pose_is_clear_of_the_table_and_a_folded_arm_hits_it() {
        let arm = Arm::new(Pose3::identity(), 0.0);
        assert_eq!(first_collision(&arm, &READY, &table()), None);
        // The TCP 15 cm below the table top, pointing down: the wrist is in the table.
        let mut target = tcp(&READY);
        target.translation = Vector::new(0.5, 0.0, -0.15);
        let q = solve(&target, READY[6], 0.0)[0];
        let hit = first_collision(&arm, &q, &table()).expect("collides");
        assert_eq!(hit.1, "table");
        assert!(["link6", "link7"].contains(&hit.0), "{hit:?}");
    }

    #[test]
    fn the_margin_grows_every_capsule() {
        let arm = Arm::new(Pose3::identity(), 0.03);
        let (capsules, flange) = arm.posed(&READY);
        assert!(capsules.iter().all(|(_, _, c)| c.radius >= 0.055));
        assert!((flange.translation - Vector::new(0.307, 0.0, 0.5903)).length() < 1e-3);
        // link0 stands on the table, and touching is allowed for it.
        assert!(mounted("link0") && !mounted("link2"));
    }
}
