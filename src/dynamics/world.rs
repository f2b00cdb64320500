//! The rapier world of one trial: fixed obstacles, the part, the hand and its two fingers; and
//! the stepping of it along the hand's path.

use anyhow::Result;
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::SharedShape;
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, FrictionModel, Group, ImpulseJointHandle, InteractionGroups,
    InteractionTestMode, JointAxis, MotorModel, PhysicsWorld, PrismaticJointBuilder,
    RigidBodyBuilder, RigidBodyHandle, SpringCoefficients,
};

use super::path::TcpPath;
use super::{DynamicsSpec, HAND_FORCE_N, Phase, Sample, Trial, pose_error};
use crate::grasp::gripper::{FINGER_THICKNESS, Gripper};

pub const GRAVITY: f64 = 9.81;
/// A finger's mass (kg) as its drive sees it: the 20 g finger and its share of the gear's
/// reflected inertia. At the bare 20 g the 70 N squeeze set part and fingers ringing; a
/// frictionless part squirted out sideways during the close instead of dropping at the lift.
const FINGER_KG: f64 = 0.2;
/// Penetration beyond which the open hand counts as inside a body at the start (m).
const OVERLAP_M: f64 = 0.001;
/// rapier's contacts are springs whose stiffness scales with the bodies' mass, soft by default
/// (30 Hz) so that stacks settle: on a 24 g part the hand's 70 N pushed the fingers through it.
/// Near-rigid contacts hold the squeeze to a fraction of a millimetre.
const CONTACT_HZ: f64 = 1000.0;
const SOLVER_ITERATIONS: usize = 8;
/// A light part squeezed between 0.2 kg fingers creeps: rapier's single pass that pushes
/// penetrations out per iteration moved a 20 g post standing in the fingers 5 mm down at the
/// lift (tests/dynamics.rs). A second pass holds it within 0.2 mm for 1.5x the CPU time; 16
/// iterations held it for 2x, a 480 Hz step for 2.5x.
const STABILIZATION_ITERATIONS: usize = 2;
/// The fingers' drive: each a stiff spring (N/m), critically damped for a finger's mass
/// (N s/m), towards the gear's closure. The gear closes at the hand's speed (m/s) until the
/// springs press with the grip force, then stops: the squeeze is a spring's, never a saturated
/// motor's, which rapier resolves without the part creeping in the fingers; a push sideways
/// meets both springs, as it meets the gear.
const FINGER_STIFFNESS: f64 = 1e5;
const FINGER_DAMPING: f64 = 280.0;
const CLOSE_SPEED: f64 = 0.1;
/// rapier's tolerances are tuned for metre-sized bodies; these parts are centimetres.
const LENGTH_UNIT: f64 = 0.1;

/// The hand and its fingers collide with the part and the scene, never with each other.
fn hand_groups() -> InteractionGroups {
    InteractionGroups::new(Group::GROUP_1, !Group::GROUP_1, InteractionTestMode::And)
}

pub struct World {
    physics: PhysicsWorld,
    part: RigidBodyHandle,
    part_colliders: Vec<ColliderHandle>,
    hand: RigidBodyHandle,
    fingers: [RigidBodyHandle; 2],
    finger_colliders: [ColliderHandle; 2],
    joints: [ImpulseJointHandle; 2],
    /// The gear: how far each finger is driven in from the opening (m), whether it is
    /// closing, and the grip force (N).
    closure: f64,
    closing: bool,
    force: f64,
    opening: f64,
    /// Where each finger starts along the closing axis of the hand (m).
    finger_y0: [f64; 2],
    dt: f64,
    /// The open hand's boxes and the part's and scene's pieces, for the check at the start.
    start: Start,
    tug: Vector,
}

struct Start {
    hand: Vec<(&'static str, Pose3, SharedShape)>,
    bodies: Vec<(String, Pose3, SharedShape)>,
}

impl World {
    pub fn new(spec: &DynamicsSpec, trial: &Trial, opening: f64) -> Result<World> {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -GRAVITY);
        let p = &mut physics.integration_parameters;
        p.dt = 1.0 / spec.rate_hz;
        p.length_unit = LENGTH_UNIT;
        p.friction_model = FrictionModel::Coulomb;
        p.contact_softness = SpringCoefficients::new(CONTACT_HZ, 1.0);
        p.static_contact_softness = p.contact_softness;
        p.num_solver_iterations = SOLVER_ITERATIONS;
        // Recycled contacts kept a held part's friction anchored to points that the turning
        // hand carried away: it crept 2 mm in the fingers over the carry, enough to miss a
        // hole with a millimetre of clearance.
        p.contact_recycling = false;
        p.num_internal_stabilization_iterations = STABILIZATION_ITERATIONS;
        let mu = spec.friction();
        let mut bodies = Vec::new();
        for o in trial.obstacles {
            for (t, shape) in o.pieces() {
                physics.insert_collider(
                    ColliderBuilder::new(shape.clone())
                        .position(t)
                        .friction(mu)
                        .build(),
                    None,
                );
                bodies.push((o.name.clone(), t, shape));
            }
        }
        let shapes = &trial.part.shapes;
        let density = spec.density_kg_m3 * trial.part.density_scale;
        let part = physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(trial.t_world_object_pick)
                .can_sleep(false),
        );
        let part_colliders = shapes
            .iter()
            .map(|(t, shape)| {
                physics.insert_collider(
                    ColliderBuilder::new(shape.clone())
                        .position(*t)
                        .density(density)
                        .friction(mu)
                        .build(),
                    Some(part),
                )
            })
            .collect();
        let t_world_object = trial.t_world_object_pick;
        let part_bodies = shapes
            .iter()
            .map(|(t, s)| ("the part".to_string(), t_world_object * *t, s.clone()));
        bodies.extend(part_bodies);
        // The hand follows the TCP; its fingers slide along its y on prismatic joints.
        let boxes = Gripper { opening }.boxes(opening);
        let hand = physics
            .insert_body(RigidBodyBuilder::kinematic_position_based().pose(trial.t_world_tcp));
        let mut start_hand = Vec::new();
        let mut fingers = Vec::new();
        let mut finger_colliders = Vec::new();
        let mut joints = Vec::new();
        for b in &boxes {
            let shape = SharedShape::new(b.shape);
            start_hand.push((b.name, trial.t_world_tcp * b.t_grasp_box, shape.clone()));
            let collider = ColliderBuilder::new(shape)
                .friction(mu)
                .collision_groups(hand_groups());
            if b.name == "hand" {
                physics.insert_collider(collider.position(b.t_grasp_box).build(), Some(hand));
                continue;
            }
            let finger = physics.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(trial.t_world_tcp * b.t_grasp_box)
                    .can_sleep(false),
            );
            finger_colliders
                .push(physics.insert_collider(collider.mass(FINGER_KG).build(), Some(finger)));
            // Along +y of the grasp frame: the left finger (at +y) closes towards -y, the right
            // towards +y, each by at most half the opening.
            let half = opening / 2.0;
            let limits = if b.t_grasp_box.translation.y > 0.0 {
                [-half, 0.0]
            } else {
                [0.0, half]
            };
            let joint = PrismaticJointBuilder::new(Vector::Y)
                .local_anchor1(b.t_grasp_box.translation)
                .local_anchor2(Vector::ZERO)
                .limits(limits)
                .motor_model(MotorModel::ForceBased)
                .contacts_enabled(false)
                .build();
            joints.push(physics.insert_impulse_joint(hand, finger, joint));
            fingers.push(finger);
        }
        Ok(World {
            physics,
            part,
            part_colliders,
            hand,
            fingers: pair(fingers),
            finger_colliders: pair(finger_colliders),
            joints: pair(joints),
            closure: 0.0,
            closing: false,
            force: 0.0,
            opening,
            finger_y0: [1.0, -1.0].map(|side| side * (opening + FINGER_THICKNESS) / 2.0),
            dt: 1.0 / spec.rate_hz,
            start: Start {
                hand: start_hand,
                bodies,
            },
            tug: Vector::ZERO,
        })
    }

    /// What the open hand is inside of before it closes (the part, or an obstacle by name).
    pub fn overlaps_at_start(&self) -> Option<String> {
        self.start.hand.iter().find_map(|(hand, th, hs)| {
            self.start.bodies.iter().find_map(|(name, tb, bs)| {
                let c = query::contact(th, hs.as_ref(), tb, bs.as_ref(), 0.0).ok()??;
                (c.dist < -OVERLAP_M)
                    .then(|| format!("{name} (the {hand}, {:.1} mm)", -c.dist * 1e3))
            })
        })
    }

    /// The fingers closed at the hand's speed until they squeeze with `force` (N).
    pub fn close(&mut self, force: f64) {
        self.closing = true;
        self.force = force;
    }

    /// The fingers opened at the hand's speed.
    pub fn open(&mut self) {
        self.closing = false;
    }

    /// How far each finger has moved in from where it started (m).
    fn finger_closure(&self) -> [f64; 2] {
        let tcp = self.t_world_tcp();
        let y = |f: RigidBodyHandle| tcp.inverse_transform_point(self.pose(f).translation).y;
        [0, 1].map(|i| (self.finger_y0[i] - y(self.fingers[i])).abs())
    }

    /// The Franka hand drives both fingers from one motor through a gear, at its speed
    /// whatever the load until both touch the part; then the gear's closure advances only
    /// while the fingers' springs press with less than the grip force, which caps them.
    fn drive_gear(&mut self) {
        let step = CLOSE_SPEED * self.dt;
        let held = self.both_fingers_touch();
        let (closure, speed) = if !self.closing {
            ((self.closure - step).max(0.0), -CLOSE_SPEED)
        } else {
            let [l, r] = self.finger_closure();
            let lag = self.closure - (l + r) / 2.0;
            if !held || lag * FINGER_STIFFNESS < self.force {
                (self.closure + step, CLOSE_SPEED)
            } else {
                (self.closure, 0.0)
            }
        };
        self.closure = closure.min(self.opening / 2.0);
        let force = if held { self.force } else { HAND_FORCE_N };
        // The left finger's joint closes towards -y, the right's towards +y.
        for (joint, side) in self.joints.into_iter().zip([-1.0, 1.0]) {
            if let Some(j) = self.physics.impulse_joints.get_mut(joint, true) {
                j.data
                    .set_motor(
                        JointAxis::LinX,
                        side * self.closure,
                        side * speed,
                        FINGER_STIFFNESS,
                        FINGER_DAMPING,
                    )
                    .set_motor_max_force(JointAxis::LinX, force);
            }
        }
    }

    pub fn set_tug(&mut self, force: Vector) {
        self.tug = force;
    }

    fn step(&mut self) {
        let part = &mut self.physics.bodies[self.part];
        part.reset_forces(false);
        part.add_force(self.tug, true);
        self.drive_gear();
        self.physics.step();
    }

    fn pose(&self, body: RigidBodyHandle) -> Pose3 {
        *self.physics.bodies[body].position()
    }

    pub fn t_world_tcp(&self) -> Pose3 {
        self.pose(self.hand)
    }

    pub fn t_world_object(&self) -> Pose3 {
        self.pose(self.part)
    }

    pub fn t_tcp_object(&self) -> Pose3 {
        self.t_world_tcp().inverse() * self.t_world_object()
    }

    pub fn part_mass(&self) -> f64 {
        self.physics.bodies[self.part].mass()
    }

    /// Whether each finger has a contact with the part.
    pub fn both_fingers_touch(&self) -> bool {
        self.finger_colliders.iter().all(|f| {
            self.part_colliders.iter().any(|p| {
                self.physics
                    .narrow_phase
                    .contact_pair(*f, *p)
                    .is_some_and(|c| c.has_any_active_contact())
            })
        })
    }

    /// The distance between the fingers' centres along the closing axis, less a finger's
    /// thickness: the gap between the pads.
    pub fn finger_gap(&self) -> f64 {
        let tcp = self.t_world_tcp();
        let y = |f: RigidBodyHandle| tcp.inverse_transform_point(self.pose(f).translation).y;
        y(self.fingers[0]) - y(self.fingers[1]) - FINGER_THICKNESS
    }

    /// How far the part is from `t_world_object` (m, degrees).
    pub fn place_error(&self, t_world_object: &Pose3) -> (f64, f64) {
        pose_error(&self.t_world_object(), t_world_object)
    }

    fn sample(&self, t: f64, phase: Phase) -> Sample {
        Sample {
            t,
            phase,
            t_world_object: self.t_world_object(),
            t_world_tcp: self.t_world_tcp(),
            t_world_fingers: self.fingers.map(|f| self.pose(f)),
        }
    }
}

/// The world stepped at the spec's rate, sampled every `every` steps.
pub struct Sim {
    pub world: World,
    rate_hz: f64,
    steps: u64,
    every: usize,
    pub samples: Vec<Sample>,
}

impl Sim {
    pub fn new(world: World, spec: &DynamicsSpec, every: usize) -> Sim {
        let first = world.sample(0.0, Phase::Close);
        Sim {
            world,
            rate_hz: spec.rate_hz,
            steps: 0,
            every,
            samples: vec![first],
        }
    }

    fn step(&mut self, phase: Phase) {
        self.world.step();
        self.steps += 1;
        if self.steps.is_multiple_of(self.every as u64) {
            let t = self.steps as f64 / self.rate_hz;
            self.samples.push(self.world.sample(t, phase));
        }
    }

    fn steps_for(&self, seconds: f64) -> u64 {
        (seconds * self.rate_hz).ceil() as u64
    }

    /// The hand held where it is for `seconds`.
    pub fn hold(&mut self, phase: Phase, seconds: f64) {
        let here = self.world.t_world_tcp();
        for _ in 0..self.steps_for(seconds) {
            self.world.physics.bodies[self.world.hand].set_next_kinematic_position(here);
            self.step(phase);
        }
    }

    /// The hand moved along `path`.
    pub fn follow(&mut self, phase: Phase, path: &TcpPath) {
        let n = self.steps_for(path.duration());
        for i in 1..=n {
            let pose = path.at(i as f64 / self.rate_hz);
            self.world.physics.bodies[self.world.hand].set_next_kinematic_position(pose);
            self.step(phase);
        }
    }
}

fn pair<T: std::fmt::Debug>(v: Vec<T>) -> [T; 2] {
    v.try_into().expect("the hand has two fingers")
}
