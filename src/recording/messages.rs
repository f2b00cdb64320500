//! Foxglove messages from the evaluation's types: pure functions, one per message.

use foxglove::messages::{
    CameraCalibration, CircleAnnotation, Color, CubePrimitive, CylinderPrimitive, FrameTransform,
    FrameTransforms, ImageAnnotations, Log, PackedElementField, Point2, Point3, PointCloud,
    PointsAnnotation, Pose, Quaternion, RawImage, SceneEntity, SceneEntityDeletion, SceneUpdate,
    SpherePrimitive, TextAnnotation, Timestamp, TriangleListPrimitive, Vector3, log,
    packed_element_field, points_annotation, scene_entity_deletion,
};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use parry3d_f64::shape::{Capsule, Cuboid};

use super::{SECOND_NS, Setup};
use crate::dynamics::Sample;
use crate::evaluate::{Criterion, Standing, Trial};
use crate::grasp::gripper::Gripper;
use crate::render::camera::Intrinsics;
use crate::robot::collision::Arm;
use crate::robot::kinematics::{Joints, READY, link_frames, t_flange_tcp};
use crate::robot::pick_place::{RobotBody, Waypoint};
use crate::scene::Solid;
use crate::scene::world::Body;

pub const WORLD: &str = "world";
pub const CAMERA: &str = "camera";
pub const OBJECT: &str = "object";
/// The planned grasp, T_object_grasp: the TCP where the policy put it.
pub const GRASP: &str = "grasp";
/// The robot's TCP, where the arm's forward kinematics put it.
pub const TCP: &str = "tcp";
/// The frames the arm moves, each a child of `world`: the links (0 the base, 8 the flange)
/// and the TCP.
pub const LINK_FRAMES: [&str; 10] = [
    "panda_link0",
    "panda_link1",
    "panda_link2",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
    "panda_link8",
    TCP,
];
/// The point cloud keeps every `POINT_STRIDE_PX`-th pixel of every such row: a quarter of
/// a 640 x 480 image's points, enough to see the part, at a sixteenth of the bytes.
pub const POINT_STRIDE_PX: usize = 2;

const PART: &str = "part";
/// The simulated bodies' frames and entities: the part, the hand at its TCP, the fingers.
const SIM_PART: &str = "sim/part";
const SIM_TCP: &str = "sim/tcp";
const SIM_FINGERS: [&str; 2] = ["sim/left finger", "sim/right finger"];
const SIM_PART_COLOUR: Color = rgba(0.55, 0.3, 0.85, 1.0);
const HAND: &str = "hand/";
const GHOST: &str = "grasp/";

const TABLE_COLOUR: Color = rgba(0.55, 0.45, 0.35, 1.0);
const BOX_COLOUR: Color = rgba(0.62, 0.62, 0.68, 1.0);
const PART_COLOUR: Color = rgba(0.2, 0.5, 0.9, 1.0);
const LINK_COLOUR: Color = rgba(0.92, 0.92, 0.92, 0.55);
const HAND_COLOUR: Color = rgba(0.3, 0.3, 0.32, 1.0);
const COLLISION_COLOUR: Color = rgba(0.92, 0.12, 0.12, 1.0);

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// The colours of the trial tiles: every criterion passes, some, none.
fn standing_colour(standing: Standing, alpha: f64) -> Color {
    match standing {
        Standing::Placed => rgba(0.16, 0.78, 0.24, alpha),
        Standing::Partly => rgba(0.94, 0.67, 0.12, alpha),
        Standing::Failed => rgba(0.9, 0.16, 0.16, alpha),
    }
}

pub fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / SECOND_NS).expect("recordings last less than 136 years");
    Timestamp::new(sec, (ns % SECOND_NS) as u32)
}

/// Each waypoint's log time: one second per step from `first_ns`, its poses evenly spread
/// over it; and the time after the last step.
pub fn waypoint_times(waypoints: &[Waypoint], first_ns: u64) -> (Vec<u64>, u64) {
    let mut times = Vec::with_capacity(waypoints.len());
    let mut step_start = first_ns;
    let mut i = 0;
    while i < waypoints.len() {
        let step = waypoints[i].step;
        let n = waypoints[i..].iter().take_while(|w| w.step == step).count();
        times.extend((0..n as u64).map(|k| step_start + k * SECOND_NS / n as u64));
        step_start += SECOND_NS;
        i += n;
    }
    (times, step_start)
}

fn vector3(v: Vector) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quaternion(r: Rot3) -> Quaternion {
    Quaternion {
        x: r.x,
        y: r.y,
        z: r.z,
        w: r.w,
    }
}

fn pose(p: &Pose3) -> Pose {
    Pose {
        position: Some(vector3(p.translation)),
        orientation: Some(quaternion(p.rotation)),
    }
}

fn transform(
    parent: &str,
    child: &str,
    t_parent_child: &Pose3,
    stamp: Timestamp,
) -> FrameTransform {
    FrameTransform {
        timestamp: Some(stamp),
        parent_frame_id: parent.to_string(),
        child_frame_id: child.to_string(),
        translation: Some(vector3(t_parent_child.translation)),
        rotation: Some(quaternion(t_parent_child.rotation)),
    }
}

/// The depth image as the policy saw it: 32-bit float metres, row-major, little-endian.
pub fn raw_image(depth: &[f32], [rows, cols]: [usize; 2], stamp: Timestamp) -> RawImage {
    RawImage {
        timestamp: Some(stamp),
        frame_id: CAMERA.to_string(),
        width: cols as u32,
        height: rows as u32,
        encoding: "32FC1".to_string(),
        step: (cols * 4) as u32,
        data: depth.iter().flat_map(|d| d.to_le_bytes()).collect(),
    }
}

/// A pinhole camera without distortion; the camera frame is OpenCV's, as Foxglove's is.
pub fn calibration(k: &Intrinsics, stamp: Timestamp) -> CameraCalibration {
    CameraCalibration {
        timestamp: Some(stamp),
        frame_id: CAMERA.to_string(),
        width: k.width,
        height: k.height,
        distortion_model: "plumb_bob".to_string(),
        d: vec![0.0; 5],
        k: vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// The depth back-projected into the camera frame (x, y, z as 32-bit floats), every
/// `POINT_STRIDE_PX`-th pixel of every such row, pixels without depth left out.
pub fn point_cloud(
    depth: &[f32],
    [rows, cols]: [usize; 2],
    k: &Intrinsics,
    stamp: Timestamp,
) -> PointCloud {
    let mut data = Vec::with_capacity(depth.len() / POINT_STRIDE_PX.pow(2) * 12);
    for v in (0..rows).step_by(POINT_STRIDE_PX) {
        for u in (0..cols).step_by(POINT_STRIDE_PX) {
            let z = depth[v * cols + u];
            if z.is_finite() && z > 0.0 {
                let p = k.back_project(u as f64, v as f64, z as f64);
                for c in [p.x, p.y, p.z] {
                    data.extend((c as f32).to_le_bytes());
                }
            }
        }
    }
    let field = |name: &str, offset: u32| PackedElementField {
        name: name.to_string(),
        offset,
        r#type: packed_element_field::NumericType::Float32 as i32,
    };
    PointCloud {
        timestamp: Some(stamp),
        frame_id: CAMERA.to_string(),
        pose: Some(pose(&Pose3::identity())),
        point_stride: 12,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        data: data.into(),
    }
}

/// T_world_link for each of `LINK_FRAMES` at `q`.
pub fn link_poses(arm: &Arm, q: &Joints) -> [Pose3; 10] {
    let frames = link_frames(q);
    let mut poses = [arm.t_world_base; 10];
    for (i, frame) in frames.iter().enumerate() {
        poses[i + 1] = arm.t_world_base * *frame;
    }
    poses[9] = poses[8] * t_flange_tcp();
    poses
}

fn link_transforms(arm: &Arm, q: &Joints, stamp: Timestamp) -> Vec<FrameTransform> {
    LINK_FRAMES
        .iter()
        .zip(link_poses(arm, q))
        .map(|(name, t_world_link)| transform(WORLD, name, &t_world_link, stamp))
        .collect()
}

/// A trial's frames before the robot moves: the camera, the part resting, the planned grasp
/// in the object frame, and the arm at its ready pose.
pub fn trial_frames(
    arm: &Arm,
    t_world_camera: &Pose3,
    t_world_object: &Pose3,
    t_object_grasp: Option<&Pose3>,
    stamp: Timestamp,
) -> FrameTransforms {
    let mut transforms = vec![
        transform(WORLD, CAMERA, t_world_camera, stamp),
        transform(WORLD, OBJECT, t_world_object, stamp),
    ];
    transforms.extend(t_object_grasp.map(|t| transform(OBJECT, GRASP, t, stamp)));
    transforms.extend(link_transforms(arm, &READY, stamp));
    FrameTransforms { transforms }
}

/// The frames at a pose the check visited: every link, the TCP and the part.
pub fn waypoint_frames(arm: &Arm, w: &Waypoint, stamp: Timestamp) -> FrameTransforms {
    let mut transforms = link_transforms(arm, &w.q, stamp);
    transforms.push(transform(WORLD, OBJECT, &w.t_world_object, stamp));
    FrameTransforms { transforms }
}

fn entity(id: &str, frame_id: &str, stamp: Timestamp) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp),
        frame_id: frame_id.to_string(),
        id: id.to_string(),
        frame_locked: true,
        ..Default::default()
    }
}

fn cube(t_frame_box: &Pose3, shape: &Cuboid, color: Color) -> CubePrimitive {
    CubePrimitive {
        pose: Some(pose(t_frame_box)),
        size: Some(vector3(shape.half_extents * 2.0)),
        color: Some(color),
    }
}

/// A solid's surface at `t_frame_solid`.
fn triangles(solid: &Solid, t_frame_solid: &Pose3, color: Color) -> TriangleListPrimitive {
    TriangleListPrimitive {
        pose: Some(pose(&Pose3::identity())),
        points: solid
            .surface_triangles(t_frame_solid)
            .iter()
            .flatten()
            .map(|p| Point3 {
                x: p.x,
                y: p.y,
                z: p.z,
            })
            .collect(),
        color: Some(color),
        ..Default::default()
    }
}

/// A capsule as a cylinder between its two centres and a sphere at each.
fn capsule(entity: &mut SceneEntity, c: &Capsule, color: Color) {
    let (a, b) = (c.segment.a, c.segment.b);
    let axis = b - a;
    let length = axis.length();
    let rotation = if length > 0.0 {
        Rot3::from_rotation_arc(Vector::Z, axis / length)
    } else {
        Rot3::IDENTITY
    };
    let diameter = 2.0 * c.radius;
    entity.cylinders.push(CylinderPrimitive {
        pose: Some(pose(&Pose3::from_parts((a + b) / 2.0, rotation))),
        size: Some(vector3(Vector::new(diameter, diameter, length))),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    });
    for centre in [a, b] {
        entity.spheres.push(SpherePrimitive {
            pose: Some(pose(&Pose3::from_translation(centre))),
            size: Some(vector3(Vector::splat(diameter))),
            color: Some(color),
        });
    }
}

/// What stays put through every trial: the boxes (world frame), the part's triangles (object
/// frame) and the arm's capsules (each in its link's frame), by entity id.
pub fn static_entities(setup: &Setup, stamp: Timestamp) -> Vec<SceneEntity> {
    let mut entities: Vec<SceneEntity> = setup
        .boxes
        .iter()
        .map(|b| {
            let colour = if b.name == "table" {
                TABLE_COLOUR
            } else {
                BOX_COLOUR
            };
            let mut e = entity(&b.name, WORLD, stamp);
            match &b.body {
                Body::Box(shape) => e.cubes.push(cube(&b.t_world_obstacle, shape, colour)),
                Body::Solid(solid) => {
                    e.triangles
                        .push(triangles(solid, &b.t_world_obstacle, colour))
                }
            }
            e
        })
        .collect();
    let mut part = entity(PART, OBJECT, stamp);
    part.triangles
        .push(triangles(setup.solid, &Pose3::identity(), PART_COLOUR));
    entities.push(part);
    for (link, name, shape) in setup.arm.capsules() {
        let index = entities.iter().position(|e| e.id == *name);
        let e = match index {
            Some(i) => &mut entities[i],
            None => {
                entities.push(entity(name, LINK_FRAMES[*link], stamp));
                entities.last_mut().expect("just pushed")
            }
        };
        capsule(e, shape, LINK_COLOUR);
    }
    entities
}

/// The hand's boxes at T_frame_tcp in `frame` with the fingers `opening` apart, one entity
/// each, named `prefix` and the box's name.
fn hand(
    gripper: &Gripper,
    opening: f64,
    (frame, t_frame_tcp): (&str, &Pose3),
    prefix: &str,
    color: Color,
    stamp: Timestamp,
) -> Vec<SceneEntity> {
    gripper
        .boxes(opening.min(gripper.opening))
        .iter()
        .map(|b| {
            let mut e = entity(&format!("{prefix}{}", b.name), frame, stamp);
            e.cubes
                .push(cube(&(*t_frame_tcp * b.t_grasp_box), &b.shape, color));
            e
        })
        .collect()
}

/// The scene's entity ids of a colliding pair.
fn collision_ids(pair: &(RobotBody, String)) -> [String; 2] {
    let body = match &pair.0 {
        RobotBody::Hand(name) => format!("{HAND}{name}"),
        RobotBody::Link(name) => name.clone(),
        RobotBody::Part => PART.to_string(),
    };
    [body, pair.1.clone()]
}

/// Every primitive of the entities named in `ids` turned red.
fn redden(entities: &mut [SceneEntity], ids: &[String]) {
    for e in entities.iter_mut().filter(|e| ids.contains(&e.id)) {
        let red = Some(COLLISION_COLOUR);
        e.cubes.iter_mut().for_each(|p| p.color = red);
        e.cylinders.iter_mut().for_each(|p| p.color = red);
        e.spheres.iter_mut().for_each(|p| p.color = red);
        e.triangles.iter_mut().for_each(|p| p.color = red);
    }
}

/// The scene at a trial's start: everything from the trial before deleted, the static
/// entities, and the planned grasp's hand (open, translucent, in the verdict's colour).
pub fn trial_scene(
    statics: &[SceneEntity],
    gripper: &Gripper,
    trial: &Trial,
    stamp: Timestamp,
) -> SceneUpdate {
    let mut entities = restamped(statics.iter(), stamp);
    if trial.grasp.is_some() {
        let colour = standing_colour(trial.standing(), 0.4);
        let at = (GRASP, &Pose3::identity());
        entities.extend(hand(gripper, gripper.opening, at, GHOST, colour, stamp));
    }
    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Some(stamp),
            r#type: scene_entity_deletion::Type::All as i32,
            id: String::new(),
        }],
        entities,
    }
}

fn restamped<'a>(
    entities: impl Iterator<Item = &'a SceneEntity>,
    stamp: Timestamp,
) -> Vec<SceneEntity> {
    entities
        .cloned()
        .map(|mut e| {
            e.timestamp = Some(stamp);
            e
        })
        .collect()
}

/// The hand (`hand/...`) at a pose, `at` as (frame, T_frame_tcp): following the TCP at a
/// waypoint, or in the world where the hand alone was checked. With `collision` (the robot
/// stopped there) the colliding pair is drawn red.
pub fn hand_scene(
    statics: &[SceneEntity],
    gripper: &Gripper,
    opening: f64,
    at: (&str, &Pose3),
    collision: Option<&(RobotBody, String)>,
    stamp: Timestamp,
) -> SceneUpdate {
    let mut entities = hand(gripper, opening, at, HAND, HAND_COLOUR, stamp);
    if let Some(pair) = collision {
        let ids = collision_ids(pair);
        entities.extend(restamped(
            statics.iter().filter(|e| ids.contains(&e.id)),
            stamp,
        ));
        redden(&mut entities, &ids);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The TCP frame, for [`hand_scene`] at a waypoint.
pub fn at_tcp() -> (&'static str, &'static Pose3) {
    static IDENTITY: Pose3 = Pose3::IDENTITY;
    (TCP, &IDENTITY)
}

/// The world frame at T_world_tcp, for [`hand_scene`] where the hand alone was checked.
pub fn in_world(t_world_tcp: &Pose3) -> (&'static str, &Pose3) {
    (WORLD, t_world_tcp)
}

/// Where the simulation had its bodies at one sample, each a child of `world`.
pub fn sim_frames(sample: &Sample, stamp: Timestamp) -> FrameTransforms {
    let mut transforms = vec![
        transform(WORLD, SIM_PART, &sample.t_world_object, stamp),
        transform(WORLD, SIM_TCP, &sample.t_world_tcp, stamp),
    ];
    for (name, t) in SIM_FINGERS.iter().zip(&sample.t_world_fingers) {
        transforms.push(transform(WORLD, name, t, stamp));
    }
    FrameTransforms { transforms }
}

/// The simulated bodies, each locked to its frame of [`sim_frames`]: the part, the hand's
/// palm at the TCP and the fingers (their boxes at their centres).
pub fn sim_scene(solid: &Solid, gripper: &Gripper, stamp: Timestamp) -> SceneUpdate {
    let mut part = entity(SIM_PART, SIM_PART, stamp);
    part.triangles
        .push(triangles(solid, &Pose3::identity(), SIM_PART_COLOUR));
    let mut entities = vec![part];
    for b in gripper.boxes(gripper.opening) {
        let (frame, t_frame_box) = match b.name {
            "hand" => (SIM_TCP, b.t_grasp_box),
            "left finger" => (SIM_FINGERS[0], Pose3::identity()),
            _ => (SIM_FINGERS[1], Pose3::identity()),
        };
        let mut e = entity(&format!("sim/{}", b.name), frame, stamp);
        e.cubes.push(cube(&t_frame_box, &b.shape, HAND_COLOUR));
        entities.push(e);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The trial's outcome after `source` (the model and the set): info when the geometric
/// check placed the part, a warning otherwise.
pub fn log_line(source: &str, trial: &Trial, stamp: Timestamp) -> Log {
    let level = if trial.verdict(Criterion::GEOMETRIC).place {
        log::Level::Info
    } else {
        log::Level::Warning
    };
    let quality = trial
        .quality
        .map_or_else(String::new, |q| format!(", quality {q:.3}"));
    Log {
        timestamp: Some(stamp),
        level: level as i32,
        message: format!(
            "{source}, frame {}{quality}: {}",
            trial.frame,
            trial.describe()
        ),
        name: "orchestrate evaluate".to_string(),
        file: String::new(),
        line: 0,
    }
}

/// The planned grasp on the image: the open jaw's line in the verdict's colour with ticks
/// where the pads stop, its centre, and the network's quality.
pub fn annotations(
    trial: &Trial,
    k: &Intrinsics,
    gripper: &Gripper,
    stamp: Timestamp,
) -> Option<ImageAnnotations> {
    let g = trial.grasp?;
    let colour = standing_colour(trial.standing(), 1.0);
    let point = |(x, y): (f64, f64)| Point2 { x, y };
    let half = gripper.opening / 2.0;
    let mut segments = vec![
        point(g.jaw_pixel(k.fx, -half)),
        point(g.jaw_pixel(k.fx, half)),
    ];
    if let Some(width) = trial.width {
        let tick = 5.0;
        let (c, s) = (g.angle.cos(), g.angle.sin());
        for side in [-0.5, 0.5] {
            let (u, v) = g.jaw_pixel(k.fx, side * width);
            segments.extend([
                point((u - tick * s, v + tick * c)),
                point((u + tick * s, v - tick * c)),
            ]);
        }
    }
    let quality = trial
        .quality
        .map_or_else(String::new, |q| format!("q {q:.3}"));
    Some(ImageAnnotations {
        timestamp: Some(stamp),
        circles: vec![CircleAnnotation {
            timestamp: Some(stamp),
            position: Some(point((g.u, g.v))),
            diameter: 6.0,
            thickness: 2.0,
            fill_color: Some(rgba(1.0, 1.0, 1.0, 1.0)),
            outline_color: Some(colour),
            metadata: Vec::new(),
        }],
        points: vec![PointsAnnotation {
            timestamp: Some(stamp),
            r#type: points_annotation::Type::LineList as i32,
            points: segments,
            outline_color: Some(colour),
            thickness: 2.0,
            ..Default::default()
        }],
        texts: vec![TextAnnotation {
            timestamp: Some(stamp),
            position: Some(point((g.u + 8.0, g.v - 8.0))),
            text: format!("frame {} {quality}", trial.frame),
            font_size: 14.0,
            text_color: Some(colour),
            background_color: Some(rgba(0.0, 0.0, 0.0, 0.6)),
            metadata: Vec::new(),
        }],
        metadata: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::pick_place::PickPlaceStep;

    fn waypoint(step: PickPlaceStep) -> Waypoint {
        Waypoint {
            step,
            q: READY,
            t_world_tcp: Pose3::identity(),
            opening: 0.08,
            t_world_object: Pose3::identity(),
        }
    }

    #[test]
    fn each_step_takes_a_second_and_its_poses_spread_over_it() {
        use PickPlaceStep::*;
        let steps = [Approach, Approach, Approach, Approach, Grasp, Lift, Lift];
        let waypoints: Vec<Waypoint> = steps.iter().map(|&s| waypoint(s)).collect();
        let (times, end) = waypoint_times(&waypoints, 10 * SECOND_NS);
        let s = SECOND_NS;
        assert_eq!(
            times,
            vec![
                10 * s,
                10 * s + s / 4,
                10 * s + s / 2,
                10 * s + 3 * s / 4,
                11 * s,
                12 * s,
                12 * s + s / 2
            ]
        );
        assert_eq!(end, 13 * s);
        assert_eq!(waypoint_times(&[], 5 * s), (Vec::new(), 5 * s));
    }

    #[test]
    fn the_point_cloud_of_a_flat_wall_lies_at_its_depth_and_skips_holes() {
        let k = Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 2.0,
            cy: 1.0,
            width: 4,
            height: 2,
        };
        let mut depth = vec![0.5f32; 8];
        depth[2] = f32::NAN;
        let cloud = point_cloud(&depth, [2, 4], &k, timestamp(0));
        // Pixels (0, 0) and (2, 0) kept by the stride; (2, 0) has no depth.
        let floats: Vec<f32> = cloud
            .data
            .chunks(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(floats, vec![-0.01, -0.005, 0.5]);
        assert_eq!(cloud.point_stride, 12);
    }

    #[test]
    fn the_image_has_the_calibrations_size_and_four_bytes_a_pixel() {
        let k = Intrinsics {
            fx: 525.0,
            fy: 525.0,
            cx: 3.5,
            cy: 2.5,
            width: 8,
            height: 6,
        };
        let image = raw_image(&[0.7; 48], [6, 8], timestamp(0));
        let calibration = calibration(&k, timestamp(0));
        assert_eq!(
            (image.width, image.height),
            (calibration.width, calibration.height)
        );
        assert_eq!(image.data.len(), (image.step * image.height) as usize);
        assert_eq!(&image.data[..4], &0.7f32.to_le_bytes());
        assert_eq!(calibration.p[2], 3.5);
    }

    #[test]
    fn the_tcp_frame_is_the_arms_forward_kinematics() {
        let arm = Arm::new(Pose3::from_translation(Vector::new(0.0, 0.3, 0.0)), 0.0);
        let poses = link_poses(&arm, &READY);
        let tcp = arm.t_world_base * crate::robot::kinematics::tcp(&READY);
        assert!((poses[9].translation - tcp.translation).length() < 1e-12);
        assert_eq!(poses[0], arm.t_world_base);
    }

    #[test]
    fn a_capsule_becomes_a_cylinder_along_its_axis_between_two_spheres() {
        let mut e = entity("link", WORLD, timestamp(0));
        let c = Capsule::new(Vector::new(0.0, 0.0, 0.0), Vector::new(0.2, 0.0, 0.0), 0.05);
        capsule(&mut e, &c, LINK_COLOUR);
        let cylinder = &e.cylinders[0];
        let size = cylinder.size.as_ref().unwrap();
        assert_eq!((size.x, size.z), (0.1, 0.2));
        let q = cylinder
            .pose
            .as_ref()
            .unwrap()
            .orientation
            .as_ref()
            .unwrap();
        let axis = Rot3::from_xyzw(q.x, q.y, q.z, q.w) * Vector::Z;
        assert!((axis - Vector::X).length() < 1e-12);
        assert_eq!(e.spheres.len(), 2);
    }
}
