//! The experiment's settings against what its stages accept, before anything runs.
//!
//! Every check names the key it rejects, so `check` and `run` report it at its line in the
//! file (`spec::locate`). The stages and domain modules keep their own checks as a second line,
//! for experiments built in code.

use std::collections::BTreeMap;

use parry3d_f64::math::Vector;

use super::{CameraSpec, Experiment, ModelSource, PartSpec, RenderSpec, Sampling};
use crate::dataset::crop::check_crop;
use crate::grasp::correspond::Tolerance;
use crate::grasp::gripper::TCP_DEPTH_REACH;
use crate::grasp::sampler::SamplerConfig;
use crate::render::frames::{CameraJitter, Placement};
use crate::robot::pick_place::RobotSpec;
use crate::scene::BoxSpec;
use crate::spec::invalid::{
    Checked, Invalid, at_least, expect, non_negative, ordered, positive, within,
};

impl Experiment {
    /// Every setting a stage would reject, named by its key.
    pub fn validate(&self) -> Checked {
        sampler(&self.sampler).map_err(|e| e.within("sampler"))?;
        if let Some(p) = &self.pick {
            sampling(&p.sampling).map_err(|e| e.within("pick.sampling"))?;
            finite("pick.position", &p.position)?;
        }
        if let Some(p) = &self.place {
            sampling(&p.sampling).map_err(|e| e.within("place.sampling"))?;
            boxes(&p.obstacles).map_err(|e| e.within("place.obstacles"))?;
        }
        tolerance(&self.label.tolerance).map_err(|e| e.within("label.tolerance"))?;
        robot(&self.robot).map_err(|e| e.within("robot"))?;
        for (name, c) in &self.cameras {
            camera(c).map_err(|e| e.within(&format!("cameras.{name}")))?;
        }
        expect(
            "build.val_fraction",
            self.build.val_fraction > 0.0 && self.build.val_fraction < 1.0,
            || {
                format!(
                    "must be between 0 and 1 (both sides of the split need frames), got {}",
                    self.build.val_fraction
                )
            },
        )?;
        if let Some(d) = &self.build.depths {
            expect("build.depths.offsets_m", !d.offsets_m.is_empty(), || {
                "needs at least one TCP offset (m under the nearest surface)".to_string()
            })?;
            let [lo, hi] = TCP_DEPTH_REACH;
            for &offset in &d.offsets_m {
                expect(
                    "build.depths.offsets_m",
                    (lo..=hi).contains(&offset),
                    || {
                        format!(
                            "{offset} m is beyond the hand's reach: the TCP can sit {lo:.4} to \
                         {hi:.4} m under the nearest surface (the fingertips end 8.8 mm past it, \
                         the fingers are 53.8 mm long)"
                        )
                    },
                )?;
            }
        }
        if let Some(r) = &self.render {
            render(r).map_err(|e| e.within("render"))?;
            if let Some(c) = self.cameras.get(&r.camera) {
                crop_fits("build.crop_size", self.build.crop_size, c, &r.camera)?;
            }
        }
        if let Some(f) = &self.finetune {
            f.train.validate().map_err(|e| e.within("finetune.train"))?;
        }
        if let Some(p) = &self.pretrain {
            sampler(&p.corpus.sampler).map_err(|e| e.within("pretrain.corpus.sampler"))?;
            let c = &p.corpus.camera;
            ordered("pretrain.corpus.camera.distance_m", c.distance_m)?;
            positive("pretrain.corpus.camera.distance_m[0]", c.distance_m[0])?;
            ordered("pretrain.corpus.camera.polar_deg", c.polar_deg)?;
            within(
                "pretrain.corpus.camera.polar_deg[1]",
                c.polar_deg[1],
                0.0,
                80.0,
            )?;
            ordered("pretrain.corpus.camera.focal_px", c.focal_px)?;
            positive("pretrain.corpus.camera.focal_px[0]", c.focal_px[0])?;
            non_negative("pretrain.corpus.camera.planar_offset_m", c.planar_offset_m)?;
            within(
                "pretrain.corpus.max_approach_angle_deg",
                p.corpus.max_approach_angle_deg,
                0.0,
                90.0,
            )?;
            at_least("pretrain.corpus.objects", p.corpus.objects as u64, 2)?;
            expect(
                "pretrain.corpus.val_fraction",
                p.corpus.val_fraction > 0.0 && p.corpus.val_fraction < 1.0,
                || {
                    format!(
                        "must be between 0 and 1 (both sides of the split need objects), got {}",
                        p.corpus.val_fraction
                    )
                },
            )?;
            check_crop(p.corpus.crop_size, c.width as usize, c.height as usize).map_err(|e| {
                Invalid::new(
                    "pretrain.corpus.crop_size",
                    format!("{e} of pretrain.corpus.camera"),
                )
            })?;
            for (key, n) in [
                ("stable_poses", p.corpus.stable_poses),
                ("grasps_per_pose", p.corpus.grasps_per_pose),
                ("images_per_pose", p.corpus.images_per_pose),
            ] {
                at_least(&format!("pretrain.corpus.{key}"), n as u64, 1)?;
            }
            p.corpus
                .validate()
                .map_err(|e| Invalid::new("pretrain.corpus", format!("{e:#}")))?;
            p.train.validate().map_err(|e| e.within("pretrain.train"))?;
            at_least("pretrain.chunk_epochs", p.chunk_epochs as u64, 1)?;
        }
        self.task_geometry()?;
        if let Some(ev) = &self.evaluate {
            for (j, m) in ev.models.iter().enumerate() {
                let at = format!("evaluate.models[{j}]");
                match m.model {
                    ModelSource::Finetuned => {
                        expect(&format!("{at}.model"), self.finetune.is_some(), || {
                            format!(
                                "model `{}` is the fine-tuned network, but the experiment has no \
                                 `finetune`; to stop before the fine-tune, name a target instead \
                                 (`orchestrate run FILE build`)",
                                m.name
                            )
                        })?
                    }
                    ModelSource::Folder(_) => expect(&at, m.crop_size.is_some(), || {
                        format!(
                            "model `{}` is a model folder and needs `crop_size`, the square (px) \
                             its training crops were cut at",
                            m.name
                        )
                    })?,
                }
            }
            for (i, set) in ev.sets.iter().enumerate() {
                let at = format!("evaluate.sets[{i}]");
                at_least(&format!("{at}.frames"), set.frames, 1)?;
                if let Some(r) = &self.render {
                    let (a, b) = (set.first_frame, set.first_frame + set.frames);
                    let (c, d) = (r.first_frame, r.first_frame + r.frames);
                    expect(&format!("{at}.first_frame"), b <= c || d <= a, || {
                        format!(
                            "frames {a}..{b} overlap the training frames {c}..{d}; frames are \
                             seeded by index, so set `first_frame` to {d} or more"
                        )
                    })?;
                }
                if let Some(p) = &set.placement {
                    placement(p).map_err(|e| e.within(&format!("{at}.placement")))?;
                }
                if let Some(n) = &set.noise {
                    n.validate().map_err(|e| e.within(&format!("{at}.noise")))?;
                }
                for (model, r) in &set.paper {
                    let path = format!("{at}.paper.{model}");
                    // A model left out (an override of `models`, say) keeps its paper numbers
                    // unprinted; a misspelt one is an error.
                    let names = ev.models.iter().map(|m| m.name.as_str());
                    if !ev.models.iter().any(|m| &m.name == model)
                        && let Some(near) = crate::spec::did_you_mean(model, names)
                    {
                        return Err(Invalid::new(
                            &path,
                            format!(
                                "`{model}` is not a model of `evaluate.models` (did you mean `{near}`?)"
                            ),
                        ));
                    }
                    for (key, rate) in [("task", r.task), ("pick", r.pick), ("place", r.place)] {
                        within(&format!("{path}.{key}"), rate, 0.0, 1.0)?;
                    }
                }
                let Some(c) = self.cameras.get(&set.camera) else {
                    continue;
                };
                for (j, m) in ev.models.iter().enumerate() {
                    let crop = m.crop_size.unwrap_or(self.build.crop_size);
                    let key = match m.crop_size {
                        Some(_) => format!("evaluate.models[{j}].crop_size"),
                        None => "build.crop_size".to_string(),
                    };
                    crop_fits(&key, crop, c, &set.camera)?;
                }
            }
        }
        Ok(())
    }
}

/// A placed part this far (m) from every obstacle rests on nothing.
const SUPPORT_GAP: f64 = 0.005;

impl Experiment {
    /// The part, both scenes and the frames' region as the first stages will meet them: a
    /// hull, a few distance queries and some projections, so that `check` finds at their
    /// lines what `sample` and `render` would reject once a run has started.
    fn task_geometry(&self) -> Checked {
        let Ok(Some(task)) = self.assembly() else {
            return Ok(());
        };
        let solid = task.part.solid().map_err(|e| {
            let at = match task.part {
                PartSpec::Mesh(_) => "part.mesh.file",
                PartSpec::Parts(_) => "part.parts",
            };
            Invalid::new(at, format!("{e:#}"))
        })?;
        if let Some(name) = &task.place.relative_to {
            let names = task.place.obstacles.iter().map(|o| o.name.as_str());
            if !task.place.obstacles.iter().any(|o| &o.name == name) {
                let listed: Vec<&str> = names.clone().collect();
                let near = crate::spec::did_you_mean(name, names)
                    .map(|n| format!(" (did you mean `{n}`?)"))
                    .unwrap_or_default();
                return Err(Invalid::new(
                    "place.relative_to",
                    format!(
                        "`{name}` is not an obstacle of `place.obstacles`{near}; there are: {}",
                        listed.join(", ")
                    ),
                ));
            }
        }
        let pick = task
            .pick_scene()
            .build(&solid)
            .map_err(|e| Invalid::new("pick.resting", format!("{e:#}")))?;
        let place = task
            .place_scene()
            .build(&solid)
            .map_err(|e| Invalid::new("place.part_pose", format!("{e:#}")))?;
        if let Some((name, gap)) = place.nearest_obstacle(&solid)
            && gap > SUPPORT_GAP
        {
            return Err(Invalid::new(
                "place.part_pose",
                format!(
                    "the part touches nothing in its place pose: the nearest obstacle, \
                     `{name}`, is {:.1} mm away, so the part would fall when the hand lets go; \
                     set it on its support (at most {:.0} mm above)",
                    gap * 1e3,
                    SUPPORT_GAP * 1e3
                ),
            ));
        }
        // Frames put the part's resting pose anywhere in the placement region.
        let com_height = (pick.t_world_object * solid.mass_properties().com).z;
        if let Some(r) = &self.render {
            in_view(&self.cameras, &r.camera, &r.placement, com_height)
                .map_err(|m| Invalid::new("render.placement", m))?;
        }
        for (i, set) in self
            .evaluate
            .iter()
            .flat_map(|ev| ev.sets.iter().enumerate())
        {
            // At the set's own region if it has one, else at the camera that misses the
            // render's region.
            let (placement, at) = match (&set.placement, &self.render) {
                (Some(p), _) => (p, format!("evaluate.sets[{i}].placement")),
                (None, Some(r)) => (&r.placement, format!("cameras.{}.extrinsics", set.camera)),
                (None, None) => continue,
            };
            in_view(&self.cameras, &set.camera, placement, com_height)
                .map_err(|m| Invalid::new(at, m))?;
        }
        Ok(())
    }
}

/// Whether the part's centre of mass at every corner of the placement region is in the
/// image of camera `name` (unknown or unresolvable cameras are other checks' to report).
fn in_view(
    cameras: &BTreeMap<String, CameraSpec>,
    name: &str,
    placement: &Placement,
    height: f64,
) -> Result<(), String> {
    let Some(c) = cameras.get(name) else {
        return Ok(());
    };
    let (Ok(k), Ok(t_world_camera)) = (c.intrinsics.resolve(), c.extrinsics.resolve()) else {
        return Ok(());
    };
    for x in placement.x_range {
        for y in placement.y_range {
            let p_camera = t_world_camera.inverse() * Vector::new(x, y, height);
            let (u, v, z) = k.project(p_camera);
            let inside = z > 0.0
                && (0.0..k.width as f64).contains(&u)
                && (0.0..k.height as f64).contains(&v);
            if !inside {
                return Err(format!(
                    "the part at ({x}, {y}), a corner of the placement region, is outside \
                     camera `{name}`'s {} x {} image (at pixel ({u:.0}, {v:.0}){}): frames \
                     there would not show it; shrink the region or aim the camera at it",
                    k.width,
                    k.height,
                    if z > 0.0 { "" } else { ", behind the camera" }
                ));
            }
        }
    }
    Ok(())
}

fn finite(path: &str, xs: &[f64]) -> Checked {
    expect(path, xs.iter().all(|x| x.is_finite()), || {
        format!("must be finite numbers, got {xs:?}")
    })
}

fn sampler(s: &SamplerConfig) -> Checked {
    positive("friction", s.friction)?;
    non_negative("min_contact_distance", s.min_contact_distance)?;
    at_least("approach_directions", s.approach_directions as u64, 1)?;
    positive("approach_distance", s.approach_distance)?;
    at_least("robust_samples", s.robust_samples as u64, 1)?;
    at_least("max_candidates", s.max_candidates as u64, 1)
}

fn sampling(s: &Sampling) -> Checked {
    at_least("runs", s.runs as u64, 1)?;
    at_least("grasps_per_run", s.grasps_per_run as u64, 1)?;
    if let Some(a) = s.max_approach_angle_deg {
        expect("max_approach_angle_deg", a > 0.0 && a <= 90.0, || {
            format!("must be in (0, 90] degrees from straight down, got {a}")
        })?;
    }
    Ok(())
}

fn tolerance(t: &Tolerance) -> Checked {
    positive("position_m", t.position_m)?;
    expect(
        "angle_deg",
        t.angle_deg > 0.0 && t.angle_deg <= 180.0,
        || format!("must be in (0, 180] degrees, got {}", t.angle_deg),
    )
}

fn boxes(boxes: &[BoxSpec]) -> Checked {
    for (i, b) in boxes.iter().enumerate() {
        expect(
            &format!("[{i}].size"),
            b.size.iter().all(|x| x.is_finite() && *x > 0.0),
            || {
                format!(
                    "`{}`: edge lengths must be positive, got {:?}",
                    b.name, b.size
                )
            },
        )?;
    }
    Ok(())
}

fn robot(r: &RobotSpec) -> Checked {
    at_least("q7_samples", r.q7_samples as u64, 1)?;
    positive("max_joint_step_rad", r.max_joint_step_rad)?;
    let m = &r.motions;
    positive("motions.approach", m.approach)?;
    non_negative("motions.lift", m.lift)?;
    non_negative("motions.lower", m.lower)?;
    non_negative("motions.retreat", m.retreat)?;
    positive("motions.step", m.step)?;
    boxes(&r.obstacles).map_err(|e| e.within("obstacles"))
}

/// The intrinsics resolve and the camera is above the table, looking down at it.
fn camera(c: &CameraSpec) -> Checked {
    c.intrinsics
        .resolve()
        .map_err(|e| Invalid::new("intrinsics", e))?;
    c.extrinsics
        .resolve()
        .map_err(|e| Invalid::new("extrinsics", e))?;
    Ok(())
}

fn crop_fits(path: &str, crop: usize, c: &CameraSpec, name: &str) -> Checked {
    let Ok(k) = c.intrinsics.resolve() else {
        return Ok(()); // reported with the camera
    };
    check_crop(crop, k.width as usize, k.height as usize)
        .map_err(|e| Invalid::new(path, format!("{e} of camera `{name}`")))
}

fn render(r: &RenderSpec) -> Checked {
    at_least("frames", r.frames, 1)?;
    placement(&r.placement).map_err(|e| e.within("placement"))?;
    if let Some(j) = &r.camera_jitter {
        jitter(j).map_err(|e| e.within("camera_jitter"))?;
    }
    r.noise.validate().map_err(|e| e.within("noise"))
}

fn placement(p: &Placement) -> Checked {
    ordered("x_range", p.x_range)?;
    ordered("y_range", p.y_range)
}

fn jitter(j: &CameraJitter) -> Checked {
    non_negative("position_m", j.position_m)?;
    non_negative("target_m", j.target_m)
}
