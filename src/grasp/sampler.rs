//! Antipodal grasp sampling on a part in a scene: the GraspIt! replacement.
//!
//! Dex-Net's recipe: a surface point, a grasp axis inside its friction cone, the opposite
//! contact where that axis leaves the part, Nguyen's force-closure test, approach directions
//! around the axis, and the open hand swept along each approach checked against the part and
//! the scene. Kept grasps get Ferrari-Canny L1 quality and its robust mean under Dex-Net's
//! perturbations.

use parry3d_f64::math::{Mat3, Pose3, Rot3, Vector};
use parry3d_f64::query::contact;
use parry3d_f64::shape::Cuboid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::close::{CloseFailure, Closure, HandHit};
use super::gripper::{Gripper, HandBox};
use super::quality::{Contact, ContactModel, ferrari_canny_l1, force_closure};
use crate::random::gaussian;
use crate::scene::{Scene, Solid};
use crate::spec::invalid::{Checked, at_least, non_negative, positive};

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SamplerConfig {
    /// Coulomb friction for sampling, force closure and quality.
    pub friction: f64,
    /// Contacts closer than this (m) are one contact.
    pub min_contact_distance: f64,
    /// Approach directions tried around each grasp axis.
    pub approach_directions: usize,
    /// How far (m) the open hand travels along the approach before closing.
    pub approach_distance: f64,
    /// Keep only approaches within this angle of straight down (degrees); none: any. Set per
    /// scene (pick grasps come from a camera above), not in the shared sampler settings.
    #[serde(skip)]
    pub max_approach_angle_deg: Option<f64>,
    /// Perturbed samples in the robust quality.
    pub robust_samples: usize,
    /// Candidates drawn per run before giving up on reaching the target.
    pub max_candidates: usize,
}

impl SamplerConfig {
    /// Each setting in its range, named by its key under the sampler's section.
    pub fn validate(&self) -> Checked {
        positive("friction", self.friction)?;
        non_negative("min_contact_distance", self.min_contact_distance)?;
        at_least("approach_directions", self.approach_directions as u64, 1)?;
        positive("approach_distance", self.approach_distance)?;
        at_least("robust_samples", self.robust_samples as u64, 1)?;
        at_least("max_candidates", self.max_candidates as u64, 1)
    }
}

impl Default for SamplerConfig {
    fn default() -> Self {
        SamplerConfig {
            friction: 0.5,
            min_contact_distance: 0.0025,
            approach_directions: 8,
            approach_distance: 0.1,
            max_approach_angle_deg: None,
            robust_samples: 25,
            max_candidates: 20_000,
        }
    }
}

/// A grasp on the part: the grasp (TCP) frame in the object frame and its qualities.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    pub t_object_grasp: Pose3,
    /// Distance between the two contacts (m).
    pub width: f64,
    pub force_closure: bool,
    /// Ferrari-Canny L1 of the nominal grasp.
    pub quality: f64,
    /// Mean Ferrari-Canny L1 under pose and friction perturbations.
    pub robust_quality: f64,
}

/// What happened to the candidates of one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SampleStats {
    pub candidates: usize,
    pub antipodal: usize,
    pub collision_free: usize,
    pub kept: usize,
}

struct Candidate {
    a: Contact,
    b: Contact,
    width: f64,
    t_object_grasp: Pose3,
}

pub struct Sampler<'a> {
    solid: &'a Solid,
    com: Vector,
    scene: &'a Scene,
    gripper: &'a Gripper,
    config: &'a SamplerConfig,
    opening: f64,
    /// The open hand's boxes swept over the approach, in the grasp frame.
    swept: Vec<HandBox>,
    /// Centre and radius of a sphere around the part (object frame).
    bounds: (Vector, f64),
}

impl<'a> Sampler<'a> {
    pub fn new(
        solid: &'a Solid,
        com: Vector,
        scene: &'a Scene,
        gripper: &'a Gripper,
        config: &'a SamplerConfig,
    ) -> Self {
        let (lo, hi) = solid.aabb();
        Sampler {
            solid,
            com,
            scene,
            gripper,
            config,
            opening: gripper.opening,
            swept: sweep(gripper.boxes(gripper.opening), config.approach_distance),
            bounds: ((lo + hi) / 2.0, (hi - lo).length() / 2.0 + 0.01),
        }
    }

    /// Samples until `target` grasps are kept or the candidate budget is spent.
    pub fn run(&self, seed: u64, target: usize) -> (Vec<Grasp>, SampleStats) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut stats = SampleStats::default();
        let mut grasps = Vec::new();
        while grasps.len() < target && stats.candidates < self.config.max_candidates {
            let Some(candidate) = self.candidate(&mut rng, &mut stats) else {
                continue;
            };
            let model = ContactModel {
                friction: self.config.friction,
                ..ContactModel::default()
            };
            let quality = ferrari_canny_l1(&[candidate.a, candidate.b], self.com, &model);
            let robust_quality = self.robust_quality(&candidate.t_object_grasp, &mut rng);
            grasps.push(Grasp {
                t_object_grasp: candidate.t_object_grasp,
                width: candidate.width,
                force_closure: true,
                quality,
                robust_quality,
            });
        }
        stats.kept = grasps.len();
        (grasps, stats)
    }

    /// Screens `n` candidates (contacts, force closure, approach and closing collisions)
    /// without computing qualities: the sampler's inner loop, for benchmarks.
    pub fn screen(&self, seed: u64, n: usize) -> SampleStats {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut stats = SampleStats::default();
        for _ in 0..n {
            self.candidate(&mut rng, &mut stats);
        }
        stats
    }

    /// One candidate: a collision-free antipodal grasp, or none.
    fn candidate(&self, rng: &mut ChaCha8Rng, stats: &mut SampleStats) -> Option<Candidate> {
        stats.candidates += 1;
        let (a, b) = self.antipodal_pair(rng)?;
        stats.antipodal += 1;
        let width = (b.point - a.point).length();
        let t_object_grasp = self.free_approach(&a, &b, width, rng)?;
        stats.collision_free += 1;
        Some(Candidate {
            a,
            b,
            width,
            t_object_grasp,
        })
    }

    /// A point on the surface with its outward normal: a ray from a random direction and
    /// offset at the part.
    fn surface_point(&self, rng: &mut ChaCha8Rng) -> Option<(Vector, Vector)> {
        let (centre, radius) = self.bounds;
        let d = unit_vector(rng);
        let u = d.any_orthonormal_vector();
        let v = d.cross(u);
        let r = radius * rng.random::<f64>().sqrt();
        let t = std::f64::consts::TAU * rng.random::<f64>();
        let origin = centre - d * radius + r * (t.cos() * u + t.sin() * v);
        let (toi, normal) = self.solid.cast_ray(origin, d, 2.0 * radius)?;
        Some((origin + d * toi, normal))
    }

    /// Where a jaw closing along `dir` from `from` first touches the part.
    fn jaw_contact(&self, from: Vector, dir: Vector, reach: f64) -> Option<Contact> {
        let (toi, normal_out) = self.solid.cast_ray(from, dir, reach)?;
        Some(Contact {
            point: from + dir * toi,
            normal_in: -normal_out,
        })
    }

    /// Two contacts a closing jaw would make, in force closure, or none.
    fn antipodal_pair(&self, rng: &mut ChaCha8Rng) -> Option<(Contact, Contact)> {
        let (p, n_out) = self.surface_point(rng)?;
        let n_in = -n_out;
        let t1 = n_in.any_orthonormal_vector();
        let t2 = n_in.cross(t1);
        let r = self.config.friction * rng.random::<f64>();
        let theta = std::f64::consts::TAU * rng.random::<f64>();
        let axis = (n_in + r * (theta.cos() * t1 + theta.sin() * t2)).normalize();
        // The jaws close along the axis from beyond the part on both sides; their first
        // touches are the contacts (the sampled point itself may lie behind another part).
        let reach = self.opening + 0.02;
        let a = self.jaw_contact(p - axis * (reach / 2.0), axis, reach)?;
        let b = self.jaw_contact(p + axis * (reach / 2.0), -axis, reach)?;
        let width = (b.point - a.point).length();
        if width < self.config.min_contact_distance || width >= self.opening {
            return None;
        }
        force_closure(&a, &b, self.config.friction).then_some((a, b))
    }

    /// The grasp frame for the contacts with the first collision-free approach direction
    /// (tried in a random rotation of evenly spaced directions about the axis).
    fn free_approach(
        &self,
        a: &Contact,
        b: &Contact,
        width: f64,
        rng: &mut ChaCha8Rng,
    ) -> Option<Pose3> {
        let closing = self.gripper.closing_sweep(width);
        let centre = (a.point + b.point) / 2.0;
        let y = (b.point - a.point).normalize();
        let e1 = y.any_orthonormal_vector();
        let e2 = y.cross(e1);
        let n = self.config.approach_directions.max(1);
        let offset = rng.random::<f64>();
        (0..n).find_map(|k| {
            let phi = std::f64::consts::TAU * (k as f64 + offset) / n as f64;
            let z = phi.cos() * e1 + phi.sin() * e2;
            let x = y.cross(z);
            let t_object_grasp =
                Pose3::from_parts(centre, Rot3::from_mat3(&Mat3::from_cols(x, y, z)));
            let free = self.approach_allowed(&t_object_grasp)
                && !self.hand_collides(&t_object_grasp)
                && !self.closing_hits_scene(&t_object_grasp, &closing);
            free.then_some(t_object_grasp)
        })
    }

    fn approach_allowed(&self, t_object_grasp: &Pose3) -> bool {
        let Some(max) = self.config.max_approach_angle_deg else {
            return true;
        };
        let z_world = (self.scene.t_world_object * *t_object_grasp).rotation * Vector::Z;
        (-z_world.z).clamp(-1.0, 1.0).acos().to_degrees() <= max
    }

    /// Whether the open hand, anywhere along its approach, overlaps the part or the scene.
    fn hand_collides(&self, t_object_grasp: &Pose3) -> bool {
        self.swept
            .iter()
            .any(|b| self.box_hit(t_object_grasp, b).is_some())
    }

    /// Every box of the open hand that meets the scene or the part along the approach. All of
    /// them, not the first: which finger hits is what a check of the hand's sides counts.
    fn hand_collisions(&self, t_object_grasp: &Pose3) -> Vec<HandHit> {
        self.swept
            .iter()
            .filter_map(|b| self.box_hit(t_object_grasp, b))
            .collect()
    }

    /// What the swept box `b` meets first: the scene, then the part.
    fn box_hit(&self, t_object_grasp: &Pose3, b: &HandBox) -> Option<HandHit> {
        let hit = |obstacle: &str| HandHit {
            hand: b.name,
            obstacle: obstacle.to_string(),
        };
        let t_world_box = self.scene.t_world_object * *t_object_grasp * b.t_grasp_box;
        if let Some(obstacle) = self.scene.collision(&t_world_box, &b.shape) {
            return Some(hit(obstacle));
        }
        let t_object_box = *t_object_grasp * b.t_grasp_box;
        self.solid
            .shapes()
            .iter()
            .any(|(t_object_shape, shape)| {
                matches!(contact(&t_object_box, &b.shape, t_object_shape, shape.as_ref(), 0.0), Ok(Some(c)) if c.dist < -1e-4)
            })
            .then(|| hit("part"))
    }

    /// Closing the hand at a grasp planned elsewhere (a policy's), checked as the sampler
    /// checks its own: the open hand's approach clear of the part and the scene, both finger
    /// pads meeting the part, the two contacts in force closure, the closing fingers clear of
    /// the scene. Each pad stops where the first of its points meets the part, which sets the
    /// width. The contacts are where the jaws' line of action (the closing axis through the
    /// TCP) meets the part, as in Dex-Net's `close_fingers` and in this sampler's own
    /// `antipodal_pair`; where that line misses the part, the first-touch patch of the pad.
    /// (The patch alone put the two contacts at opposite ends of slightly tilted faces, so
    /// that 71% of this sampler's own force-closure grasps failed the hold:
    /// `cargo bench --bench hold`.)
    pub fn close(&self, t_object_grasp: &Pose3) -> Result<Closure, CloseFailure> {
        let hits = self.hand_collisions(t_object_grasp);
        if !hits.is_empty() {
            return Err(CloseFailure::OpenHandCollision { hits });
        }
        let pad = |side: f64, finger: &'static str| {
            self.pad_contact(t_object_grasp, side)
                .ok_or(CloseFailure::PadMisses { finger })
        };
        let (patch_a, travel_a) = pad(1.0, "left")?;
        let (patch_b, travel_b) = pad(-1.0, "right")?;
        let width = (self.opening - travel_a - travel_b).max(0.0);
        if width < self.config.min_contact_distance {
            return Err(CloseFailure::NothingBetween { width_m: width });
        }
        let a = self.line_contact(t_object_grasp, 1.0).unwrap_or(patch_a);
        let b = self.line_contact(t_object_grasp, -1.0).unwrap_or(patch_b);
        if !force_closure(&a, &b, self.config.friction) {
            return Err(CloseFailure::NoForceClosure {
                friction: self.config.friction,
            });
        }
        if self.closing_hits_scene(t_object_grasp, &self.gripper.closing_sweep(width)) {
            return Err(CloseFailure::ClosingHitsScene);
        }
        let model = ContactModel {
            friction: self.config.friction,
            ..ContactModel::default()
        };
        Ok(Closure {
            width,
            quality: ferrari_canny_l1(&[a, b], self.com, &model),
        })
    }

    /// Where the jaw on `side` (+1 the left, at +y), closing from the open hand along the
    /// line of action through the TCP, first meets the part.
    pub fn line_contact(&self, t_object_grasp: &Pose3, side: f64) -> Option<Contact> {
        let y = t_object_grasp.rotation * Vector::Y;
        let from = t_object_grasp.translation + y * (side * self.opening / 2.0);
        self.jaw_contact(from, -side * y, self.opening)
    }

    /// The contact where the pad on `side` (+1 the left finger, at +y) stops as the hand
    /// closes, and how far it travelled; none when it closes past the part. The contact is
    /// the mean of the pad's points within half a millimetre of the first, with their mean
    /// normal.
    pub fn pad_contact(&self, t_object_grasp: &Pose3, side: f64) -> Option<(Contact, f64)> {
        let dir = -side * (t_object_grasp.rotation * Vector::Y);
        let hits: Vec<(f64, Vector, Vector)> = Gripper::pad_points(self.opening, side, 3, 7)
            .into_iter()
            .filter_map(|p| {
                let from = t_object_grasp.transform_point(p);
                let (toi, normal_out) = self.solid.cast_ray(from, dir, self.opening)?;
                Some((toi, from + dir * toi, normal_out))
            })
            .collect();
        let first = hits.iter().map(|h| h.0).reduce(f64::min)?;
        let patch: Vec<_> = hits.iter().filter(|h| h.0 <= first + 5e-4).collect();
        let point = patch.iter().map(|h| h.1).sum::<Vector>() / patch.len() as f64;
        let normal_out = patch.iter().map(|h| h.2).sum::<Vector>().normalize();
        let contact = Contact {
            point,
            normal_in: -normal_out,
        };
        Some((contact, first))
    }

    /// The width the closed hand holds the part at, asking nothing of the hold: where the pads
    /// stop on it, a pad that misses closing to the middle. The geometric criterion attaches
    /// the part at this width, as the Task Constructor attaches it whatever the contacts.
    pub fn jaw_width(&self, t_object_grasp: &Pose3) -> f64 {
        let travel = |side| {
            self.pad_contact(t_object_grasp, side)
                .map_or(self.opening / 2.0, |(_, t)| t.min(self.opening / 2.0))
        };
        (self.opening - travel(1.0) - travel(-1.0)).max(0.0)
    }

    /// Whether the fingers, closing onto the part, pass through the table or a fixture. (Against
    /// the part itself the closing stops at the contacts, which the jaw rays found.)
    fn closing_hits_scene(&self, t_object_grasp: &Pose3, closing: &[HandBox]) -> bool {
        let t_world_grasp = self.scene.t_world_object * *t_object_grasp;
        closing.iter().any(|b| {
            self.scene
                .collision(&(t_world_grasp * b.t_grasp_box), &b.shape)
                .is_some()
        })
    }

    /// Dex-Net's robust Ferrari-Canny: the mean quality of the grasp re-closed on the part
    /// after perturbing the part's pose (0.01 m, 0.01 rad), the grasp centre (0.005 m), its
    /// axis (0.001 rad) and the friction (mean 0.5, variance 0.1, clipped at 0).
    pub fn robust_quality(&self, t_object_grasp: &Pose3, rng: &mut ChaCha8Rng) -> f64 {
        let samples = self.config.robust_samples.max(1);
        let total: f64 = (0..samples)
            .map(|_| {
                let object_noise =
                    Pose3::from_parts(gaussian3(rng, 0.01), small_rotation(rng, 0.01));
                let mut grasp = object_noise.inverse() * *t_object_grasp;
                grasp.translation += gaussian3(rng, 0.005);
                grasp.rotation = small_rotation(rng, 0.001) * grasp.rotation;
                let friction = (0.5 + 0.1f64.sqrt() * gaussian(rng)).max(0.0);
                let y = grasp.rotation * Vector::Y;
                let reach = self.opening / 2.0;
                let (Some(a), Some(b)) = (
                    self.jaw_contact(grasp.translation - y * reach, y, self.opening),
                    self.jaw_contact(grasp.translation + y * reach, -y, self.opening),
                ) else {
                    return 0.0;
                };
                let model = ContactModel {
                    friction,
                    ..ContactModel::default()
                };
                ferrari_canny_l1(&[a, b], self.com, &model)
            })
            .sum();
        total / samples as f64
    }
}

/// A grasp found in one of several sampling runs.
#[derive(Clone, Debug, PartialEq)]
pub struct RunGrasp {
    pub run: usize,
    pub grasp: Grasp,
}

/// One sampling run per seed, in parallel on the current rayon pool; all grasps best first (highest robust quality,
/// ties by run), with each run's statistics.
pub fn sample_runs(
    sampler: &Sampler,
    seeds: &[u64],
    per_run: usize,
) -> (Vec<RunGrasp>, Vec<SampleStats>) {
    let results: Vec<(Vec<Grasp>, SampleStats)> = seeds
        .par_iter()
        .map(|&seed| sampler.run(seed, per_run))
        .collect();
    let mut grasps: Vec<RunGrasp> = Vec::new();
    let mut stats = Vec::new();
    for (run, (found, s)) in results.into_iter().enumerate() {
        grasps.extend(found.into_iter().map(|grasp| RunGrasp { run, grasp }));
        stats.push(s);
    }
    grasps.sort_by(|a, b| {
        b.grasp
            .robust_quality
            .total_cmp(&a.grasp.robust_quality)
            .then(a.run.cmp(&b.run))
    });
    (grasps, stats)
}

/// Why a scene's runs kept no grasp, with what can change it: the filter that removed the
/// last candidates says which settings loosen it. `approach` is where the largest approach
/// angle is set for this scene, if it is.
pub fn nothing_kept(
    scene: &str,
    runs: &[SampleStats],
    config: &SamplerConfig,
    opening: f64,
    approach: Option<&str>,
) -> String {
    let sum = |f: fn(&SampleStats) -> usize| runs.iter().map(f).sum::<usize>();
    let (candidates, antipodal) = (sum(|s| s.candidates), sum(|s| s.antipodal));
    let counts = format!(
        "scene `{scene}` kept no grasp: of {candidates} candidates ({} runs, at most {} each), \
         {antipodal} had two contacts in force closure at friction {} within the hand's {} mm \
         opening, {} of those an approach clear of the table and the obstacles",
        runs.len(),
        config.max_candidates,
        config.friction,
        opening * 1e3,
        sum(|s| s.collision_free),
    );
    let help = if antipodal == 0 {
        "the part is wider than the hand opens wherever it was touched, or its faces meet at \
         angles the friction cone cannot span: a wider `gripper.opening` or a higher \
         `sampler.friction`"
            .to_string()
    } else {
        let steeper = approach
            .map(|key| {
                format!(
                    ", or allow approaches further from vertical (`{key}`: {} deg)",
                    config.max_approach_angle_deg.unwrap_or(180.0)
                )
            })
            .unwrap_or_default();
        format!(
            "every approach to the antipodal pairs put the hand or its closing fingers into the \
             table or an obstacle: give the hand room (the part's pose in the scene, the \
             obstacles){steeper}"
        )
    };
    format!("{counts}. Change: {help}")
}

/// A box swept along -z of its frame by `distance` is a box again, longer by that much.
fn sweep(boxes: Vec<HandBox>, distance: f64) -> Vec<HandBox> {
    boxes
        .into_iter()
        .map(|mut b| {
            b.t_grasp_box.translation.z -= distance / 2.0;
            b.shape = Cuboid::new(b.shape.half_extents + Vector::new(0.0, 0.0, distance / 2.0));
            b
        })
        .collect()
}

fn gaussian3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector {
    Vector::new(gaussian(rng), gaussian(rng), gaussian(rng)) * sigma
}

fn small_rotation(rng: &mut ChaCha8Rng, sigma: f64) -> Rot3 {
    Rot3::from_scaled_axis(gaussian3(rng, sigma))
}

fn unit_vector(rng: &mut ChaCha8Rng) -> Vector {
    loop {
        let v = gaussian3(rng, 1.0);
        let len = v.length();
        if len > 1e-9 {
            return v / len;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Part, PoseSpec, Primitive};

    #[test]
    fn an_empty_sample_names_the_filter_that_emptied_it() {
        let config = SamplerConfig {
            max_approach_angle_deg: Some(20.0),
            ..SamplerConfig::default()
        };
        let run = |antipodal| SampleStats {
            candidates: 20000,
            antipodal,
            collision_free: 0,
            kept: 0,
        };
        let blocked = nothing_kept(
            "pick",
            &[run(1568)],
            &config,
            0.08,
            Some("pick.sampling.max_approach_angle_deg"),
        );
        assert!(blocked.contains("of 20000 candidates"), "{blocked}");
        assert!(blocked.contains("1568 had two contacts"), "{blocked}");
        assert!(
            blocked.contains("`pick.sampling.max_approach_angle_deg`: 20 deg"),
            "{blocked}"
        );
        let wide = nothing_kept("place", &[run(0), run(0)], &config, 0.08, None);
        assert!(wide.contains("`gripper.opening`"), "{wide}");
        assert!(!wide.contains("further from vertical"), "{wide}");
    }

    fn cube_on_table() -> (Solid, Scene) {
        let solid = Solid::new(&[Part {
            shape: Primitive::Box { size: [0.04; 3] },
            pose: PoseSpec::default(),
        }])
        .unwrap();
        let scene = Scene::new(
            "pick",
            Pose3::from_translation(Vector::new(0.5, 0.0, 0.02)),
            &[],
        )
        .unwrap();
        (solid, scene)
    }

    #[test]
    fn grasps_on_a_cube_are_antipodal_and_clear_of_the_table() {
        let (solid, scene) = cube_on_table();
        let config = SamplerConfig {
            max_approach_angle_deg: Some(30.0),
            ..SamplerConfig::default()
        };
        let gripper = Gripper::default();
        let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
        let (grasps, stats) = sampler.run(7, 20);
        assert_eq!(grasps.len(), 20, "{stats:?}");
        for g in &grasps {
            assert!(g.force_closure && g.quality > 0.0);
            // Opposite faces, along a line inside the friction cone: 0.04 to 0.04 / cos(atan 0.5).
            assert!(
                g.width >= 0.04 - 1e-9 && g.width <= 0.04 * 1.25f64.sqrt() + 1e-9,
                "{}",
                g.width
            );
            let t_world_grasp = scene.t_world_object * g.t_object_grasp;
            let approach = t_world_grasp.rotation * Vector::Z;
            assert!((-approach.z).acos().to_degrees() <= 30.0 + 1e-9);
            // Fingertips 8.8 mm past the TCP: a grasp this low would touch the table.
            assert!(
                t_world_grasp.translation.z > 0.008,
                "{}",
                t_world_grasp.translation.z
            );
        }
    }

    #[test]
    fn a_grasp_placed_too_low_collides_with_the_table() {
        let (solid, scene) = cube_on_table();
        let config = SamplerConfig::default();
        let gripper = Gripper::default();
        let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
        // Top-down, closing along x, at the cube's centre: fingertips 8.8 mm below the centre,
        // 11 mm above the table.
        let down = Rot3::from_mat3(&Mat3::from_cols(Vector::Y, Vector::X, Vector::NEG_Z));
        let at = |z: f64| Pose3::from_parts(Vector::new(0.0, 0.0, z), down);
        assert!(!sampler.hand_collides(&at(0.0)));
        // 15 mm lower: the centre 5 mm above the table, the fingertips below it.
        assert!(sampler.hand_collides(&at(-0.015)));
    }

    #[test]
    fn closing_on_a_cube_holds_it_and_misses_beside_it() {
        let (solid, scene) = cube_on_table();
        let config = SamplerConfig::default();
        let gripper = Gripper::default();
        let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
        let down = Rot3::from_mat3(&Mat3::from_cols(Vector::Y, Vector::X, Vector::NEG_Z));
        let at = |x: f64, z: f64| Pose3::from_parts(Vector::new(x, 0.0, z), down);
        let held = sampler.close(&at(0.0, 0.0)).unwrap();
        assert!(
            (held.width - 0.04).abs() < 1e-9 && held.quality > 0.0,
            "{held:?}"
        );
        // 5 mm above the top face the TCP line misses, but the fingertips (8.8 mm past the
        // TCP) still reach 3.8 mm down the sides.
        assert!(sampler.close(&at(0.0, 0.025)).is_ok());
        assert!(matches!(
            sampler.close(&at(0.0, 0.03)),
            Err(CloseFailure::PadMisses { .. })
        ));
        // Off-centre by 3 cm along the jaw: the right finger starts inside the cube.
        assert!(matches!(
            sampler.close(&at(0.03, 0.0)),
            Err(CloseFailure::OpenHandCollision { hits })
                if hits.iter().any(|h| h.hand == "right finger" && h.obstacle == "part")
        ));
        // Too low: the fingertips go through the table.
        let err = sampler.close(&at(0.0, -0.015)).unwrap_err();
        assert!(
            matches!(&err, CloseFailure::OpenHandCollision { hits } if hits.iter().any(|h| h.obstacle == "table")),
            "{err}"
        );
    }

    #[test]
    fn a_slightly_tilted_box_is_held_across_its_faces() {
        // The cube turned 4 degrees about the approach's perpendicular (x): its faces meet
        // each pad first at opposite ends, yet the line of action crosses them 4 degrees off
        // their normals, well inside the friction cone.
        let solid = Solid::new(&[Part {
            shape: Primitive::Box { size: [0.04; 3] },
            pose: PoseSpec::default(),
        }])
        .unwrap();
        let tilt = Rot3::from_rotation_x(4f64.to_radians());
        let t_world_object = Pose3::from_parts(Vector::new(0.5, 0.0, 0.03), tilt);
        let scene = Scene::new("pick", t_world_object, &[]).unwrap();
        let (config, gripper) = (SamplerConfig::default(), Gripper::default());
        let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
        // Top-down in the world, closing along the world's y, at the cube's centre height.
        let down = Rot3::from_mat3(&Mat3::from_cols(Vector::NEG_X, Vector::Y, Vector::NEG_Z));
        let t_object_grasp =
            t_world_object.inverse() * Pose3::from_parts(t_world_object.translation, down);
        let (a, _) = sampler.pad_contact(&t_object_grasp, 1.0).unwrap();
        let (b, _) = sampler.pad_contact(&t_object_grasp, -1.0).unwrap();
        assert!(
            !force_closure(&a, &b, config.friction),
            "the first-touch patches alone are not in force closure"
        );
        let held = sampler.close(&t_object_grasp).unwrap();
        assert!(held.quality > 0.0, "{held:?}");
    }

    #[test]
    fn the_same_seed_gives_the_same_grasps() {
        let (solid, scene) = cube_on_table();
        let config = SamplerConfig {
            robust_samples: 3,
            ..SamplerConfig::default()
        };
        let gripper = Gripper::default();
        let sampler = Sampler::new(&solid, Vector::ZERO, &scene, &gripper, &config);
        assert_eq!(sampler.run(3, 5).0, sampler.run(3, 5).0);
        assert_ne!(sampler.run(3, 5).0, sampler.run(4, 5).0);
    }
}
