//! A task-agnostic Dex-Net 2.0 style corpus: objects in their stable poses on the table, antipodal
//! grasps with robust Ferrari-Canny labels, depth images from Dex-Net's camera distribution, and
//! grasp-centred crops, split by object.

use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::crop::{DepthImage, check_crop, grasp_crop};
use super::dexnet::Datapoint;
use crate::grasp::gripper::Gripper;
use crate::grasp::sampler::{Sampler, SamplerConfig};
use crate::render::camera::{Intrinsics, look_at};
use crate::render::depth::{PART_ID, render_part};
use crate::render::frames::{LabelledGrasp, project_grasps};
use crate::scene::mesh::MeshSpec;
use crate::scene::procedural::{ObjectSpec, random_parts};
use crate::scene::{Scene, Solid, stable_poses};
use crate::spec::invalid::{
    Checked, Invalid, at_least, expect, non_negative, ordered, positive, within,
};

/// Dex-Net 2.0's rendering distribution.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraDistribution {
    pub distance_m: [f64; 2],
    /// Angle of the optical axis from straight down.
    pub polar_deg: [f64; 2],
    pub focal_px: [f64; 2],
    pub width: u32,
    pub height: u32,
    /// The object's offset on the table, uniform in +- this (m), with a uniform yaw.
    pub planar_offset_m: f64,
}

impl Default for CameraDistribution {
    fn default() -> Self {
        CameraDistribution {
            distance_m: [0.65, 0.75],
            polar_deg: [0.0, 5.0],
            focal_px: [520.0, 530.0],
            width: 600,
            height: 600,
            planar_offset_m: 0.1,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CorpusSpec {
    /// Procedural objects.
    pub objects: usize,
    /// Closed STL or OBJ meshes added after the procedural objects, at the size they are given.
    /// Not serialized: the corpus stage's parameters carry them without their files.
    #[serde(default, skip_serializing)]
    pub meshes: Vec<MeshSpec>,
    #[serde(default)]
    pub shapes: ObjectSpec,
    /// Most probable stable poses per object.
    #[serde(default = "default_poses")]
    pub stable_poses: usize,
    #[serde(default = "default_grasps")]
    pub grasps_per_pose: usize,
    #[serde(default = "default_images")]
    pub images_per_pose: usize,
    /// The parallel-jaw opening the corpus is sampled for (Dex-Net: 5 cm).
    #[serde(default = "default_opening")]
    pub gripper_opening: f64,
    #[serde(default)]
    pub sampler: SamplerConfig,
    /// Grasps whose approach is within this angle of straight down: the planar grasps a camera
    /// above the table sees.
    #[serde(default = "default_approach")]
    pub max_approach_angle_deg: f64,
    #[serde(default)]
    pub camera: CameraDistribution,
    /// Side of the crop around each grasp before resizing to 32 x 32 (Dex-Net: 96 px).
    #[serde(default = "default_crop")]
    pub crop_size: usize,
    /// Fraction of the objects held out for validation.
    #[serde(default = "default_val")]
    pub val_fraction: f64,
}

fn default_poses() -> usize {
    3
}
fn default_grasps() -> usize {
    40
}
fn default_images() -> usize {
    6
}
fn default_opening() -> f64 {
    0.05
}
fn default_approach() -> f64 {
    15.0
}
fn default_crop() -> usize {
    96
}
fn default_val() -> f64 {
    0.2
}

impl CameraDistribution {
    pub fn validate(&self) -> Checked {
        ordered("distance_m", self.distance_m)?;
        positive("distance_m[0]", self.distance_m[0])?;
        ordered("polar_deg", self.polar_deg)?;
        within("polar_deg[1]", self.polar_deg[1], 0.0, 80.0)?;
        ordered("focal_px", self.focal_px)?;
        positive("focal_px[0]", self.focal_px[0])?;
        non_negative("planar_offset_m", self.planar_offset_m)
    }
}

impl CorpusSpec {
    /// Each setting in its range, named by its key under the corpus section.
    pub fn validate(&self) -> Checked {
        self.sampler.validate().map_err(|e| e.within("sampler"))?;
        self.camera.validate().map_err(|e| e.within("camera"))?;
        within(
            "max_approach_angle_deg",
            self.max_approach_angle_deg,
            0.0,
            90.0,
        )?;
        at_least("objects", self.objects as u64, 2)?;
        expect(
            "val_fraction",
            self.val_fraction > 0.0 && self.val_fraction < 1.0,
            || {
                format!(
                    "must be between 0 and 1 (both sides of the split need objects), got {}",
                    self.val_fraction
                )
            },
        )?;
        check_crop(
            self.crop_size,
            self.camera.width as usize,
            self.camera.height as usize,
        )
        .map_err(|e| Invalid::new("crop_size", format!("{e} of pretrain.corpus.camera")))?;
        for (key, n) in [
            ("stable_poses", self.stable_poses),
            ("grasps_per_pose", self.grasps_per_pose),
            ("images_per_pose", self.images_per_pose),
        ] {
            at_least(key, n as u64, 1)?;
        }
        self.shapes.validate().map_err(|e| e.within("shapes"))?;
        Gripper {
            opening: self.gripper_opening,
        }
        .validate()
        .map_err(|e| Invalid::new("gripper_opening", e.message))
    }
}

/// What one object contributed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectRecord {
    pub index: u32,
    pub parts: usize,
    /// Every stable pose's probability (they sum to one); the first `stable_poses` are used.
    pub stable_pose_probabilities: Vec<f64>,
    pub grasps: usize,
    pub images: usize,
    pub datapoints: usize,
    pub positives: usize,
}

/// Seed of one object's streams, from the corpus seed and the object's index.
fn object_seed(seed: u64, index: u32, purpose: &str) -> u64 {
    let h = blake3::hash(format!("corpus/{seed}/{index}/{purpose}").as_bytes());
    u64::from_le_bytes(h.as_bytes()[..8].try_into().expect("8 bytes"))
}

/// Object `index` of the corpus: procedural, then the meshes.
pub fn object(spec: &CorpusSpec, seed: u64, index: u32) -> Result<Solid> {
    match (index as usize).checked_sub(spec.objects) {
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(object_seed(seed, index, "shape"));
            Solid::new(&random_parts(&spec.shapes, &mut rng))
        }
        Some(m) => {
            let mesh = &spec.meshes[m];
            Solid::from_mesh(mesh.load()?).with_context(|| format!("corpus.meshes[{m}]"))
        }
    }
}

impl CorpusSpec {
    /// Procedural objects and meshes.
    pub fn total_objects(&self) -> usize {
        self.objects + self.meshes.len()
    }
}

/// Every datapoint of object `index`: grasps sampled in each of its most probable stable poses,
/// seen from `images_per_pose` random cameras.
pub fn object_datapoints(
    spec: &CorpusSpec,
    seed: u64,
    index: u32,
) -> Result<(Vec<Datapoint>, ObjectRecord)> {
    let solid = object(spec, seed, index)?;
    let com = solid.mass_properties().com;
    let poses =
        stable_poses(solid.hull_points(), com).with_context(|| format!("corpus object {index}"))?;
    let gripper = Gripper {
        opening: spec.gripper_opening,
    };
    let mut config = spec.sampler.clone();
    config.max_approach_angle_deg = Some(spec.max_approach_angle_deg);
    let mut record = ObjectRecord {
        index,
        parts: solid.shapes().len(),
        stable_pose_probabilities: poses.iter().map(|p| p.probability).collect(),
        grasps: 0,
        images: 0,
        datapoints: 0,
        positives: 0,
    };
    let mut points = Vec::new();
    let threshold = super::dexnet::ROBUST_FERRARI_CANNY.threshold as f64;
    for (pose_index, pose) in poses.iter().take(spec.stable_poses).enumerate() {
        let scene = Scene::new("corpus", pose.t_table_object, &[])?;
        let sampler = Sampler::new(&solid, com, &scene, &gripper, &config);
        let purpose = format!("grasps/{pose_index}");
        let (grasps, _) = sampler.run(object_seed(seed, index, &purpose), spec.grasps_per_pose);
        record.grasps += grasps.len();
        let labelled: Vec<(LabelledGrasp, f64)> = grasps
            .iter()
            .map(|g| {
                (
                    LabelledGrasp {
                        t_object_grasp: g.t_object_grasp,
                        width: g.width,
                        valid: g.robust_quality > threshold,
                    },
                    g.robust_quality,
                )
            })
            .collect();
        let mut rng =
            ChaCha8Rng::seed_from_u64(object_seed(seed, index, &format!("images/{pose_index}")));
        for image in 0..spec.images_per_pose {
            let (k, t_world_camera, t_world_object) =
                random_view(&spec.camera, &pose.t_table_object, &mut rng)?;
            let frame = render_part(&k, &t_world_camera, &solid, &t_world_object);
            record.images += 1;
            let depth = DepthImage {
                width: frame.width,
                height: frame.height,
                depth: &frame.depth,
            };
            let t_camera_object = t_world_camera.inverse() * t_world_object;
            let frame_label =
                (index as u64) << 16 | (pose_index * spec.images_per_pose + image) as u64;
            for (g, metric) in &labelled {
                let (projected, _) = project_grasps(
                    &k,
                    &t_camera_object,
                    std::slice::from_ref(g),
                    &frame,
                    PART_ID,
                );
                let Some(g2) = projected.first() else {
                    continue;
                };
                points.push(Datapoint {
                    image: grasp_crop(&depth, g2.u, g2.v, g2.angle, spec.crop_size),
                    hand_pose: [
                        g2.v as f32,
                        g2.u as f32,
                        g2.depth as f32,
                        g2.angle as f32,
                        (g2.v - k.cy) as f32,
                        (g2.u - k.cx) as f32,
                        g2.width_px as f32,
                    ],
                    label: *metric as f32,
                    frame: frame_label,
                    object: index,
                    pose: pose_index as u32,
                });
                record.datapoints += 1;
                record.positives += usize::from(*metric > threshold);
            }
        }
    }
    Ok((points, record))
}

/// A camera from the distribution looking at the table centre, and the object moved on the table.
fn random_view(
    camera: &CameraDistribution,
    t_table_object: &Pose3,
    rng: &mut ChaCha8Rng,
) -> Result<(Intrinsics, Pose3, Pose3)> {
    let mut within = |[lo, hi]: [f64; 2]| {
        if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        }
    };
    let f = within(camera.focal_px);
    let distance = within(camera.distance_m);
    let polar = within(camera.polar_deg).to_radians();
    let azimuth = within([0.0, std::f64::consts::TAU]);
    let o = camera.planar_offset_m;
    let (x, y) = (within([-o, o]), within([-o, o]));
    let yaw = within([0.0, std::f64::consts::TAU]);
    let k = Intrinsics {
        fx: f,
        fy: f,
        cx: (camera.width as f64 - 1.0) / 2.0,
        cy: (camera.height as f64 - 1.0) / 2.0,
        width: camera.width,
        height: camera.height,
    };
    let eye = Vector::new(
        distance * polar.sin() * azimuth.cos(),
        distance * polar.sin() * azimuth.sin(),
        distance * polar.cos(),
    );
    let t_world_camera = look_at(eye, Vector::ZERO)?;
    let t_world_object =
        Pose3::from_parts(Vector::new(x, y, 0.0), Rot3::from_rotation_z(yaw)) * *t_table_object;
    Ok((k, t_world_camera, t_world_object))
}

/// Every object's datapoints, in parallel on the current rayon pool, in object order, with a
/// callback per finished object.
pub fn corpus(
    spec: &CorpusSpec,
    seed: u64,
    on_object: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<Datapoint>, Vec<ObjectRecord>)> {
    spec.validate().map_err(|e| e.within("corpus"))?;
    let done = AtomicUsize::new(0);
    let mut results: Vec<(u32, Result<(Vec<Datapoint>, ObjectRecord)>)> = (0..spec.total_objects()
        as u32)
        .into_par_iter()
        .map(|i| {
            let r = object_datapoints(spec, seed, i);
            on_object(done.fetch_add(1, Ordering::Relaxed) + 1);
            (i, r)
        })
        .collect();
    results.sort_by_key(|(i, _)| *i);
    let mut points = Vec::new();
    let mut records = Vec::new();
    for (_, r) in results {
        let (p, rec) = r?;
        points.extend(p);
        records.push(rec);
    }
    Ok((points, records))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> CorpusSpec {
        CorpusSpec {
            objects: 3,
            meshes: Vec::new(),
            shapes: ObjectSpec::default(),
            stable_poses: 2,
            grasps_per_pose: 6,
            images_per_pose: 2,
            gripper_opening: 0.05,
            sampler: SamplerConfig {
                robust_samples: 5,
                ..SamplerConfig::default()
            },
            max_approach_angle_deg: 20.0,
            camera: CameraDistribution::default(),
            crop_size: 96,
            val_fraction: 0.34,
        }
    }

    #[test]
    fn a_corpus_is_the_same_for_the_same_seed_and_labels_follow_the_threshold() {
        let spec = tiny();
        let on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| corpus(&spec, 5, &|_| {}).unwrap())
        };
        let ((a, records), (b, _)) = (on(2), on(1));
        assert!(!a.is_empty());
        assert_eq!(a.len(), b.len());
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| x.image == y.image && x.label == y.label)
        );
        for r in &records {
            let sum: f64 = r.stable_pose_probabilities.iter().sum();
            assert!((sum - 1.0).abs() < 1e-9, "{r:?}");
            let positives = a
                .iter()
                .filter(|p| p.object == r.index && p.label > 0.002)
                .count();
            assert_eq!(positives, r.positives);
        }
        assert!(
            a.iter()
                .all(|p| p.image.len() == 32 * 32 && p.hand_pose[2] > 0.5)
        );
    }

    #[test]
    fn bad_settings_name_the_key() {
        let mut spec = tiny();
        spec.crop_size = 700;
        assert_eq!(spec.validate().unwrap_err().path, "crop_size");
        spec.crop_size = 96;
        spec.gripper_opening = 0.2;
        assert_eq!(spec.validate().unwrap_err().path, "gripper_opening");
    }
}
