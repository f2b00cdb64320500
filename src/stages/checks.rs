//! The experiment's settings against what its stages accept, before anything runs.
//!
//! Every check names the key it rejects, so `check` and `run` report it at its line in the
//! file (`spec::locate`). A section's own ranges are checked by its type's `validate` (next to
//! the type, returning a `spec::invalid::Checked` with the key under the section); this file
//! holds what only the whole experiment can say and puts each section's checks under its key.

use std::collections::BTreeMap;

use parry3d_f64::math::Vector;

use super::{CameraSpec, Experiment, ModelSource, PartSpec};
use crate::grasp::gripper::TCP_DEPTH_REACH;
use crate::grasp::sampler::Sampler;
use crate::grasp::top_down::TopDown;
use crate::policy::spec::{DepthRange, PolicySpec};
use crate::render::frames::Placement;
use crate::scene::{ObstacleSpec, Scene, Solid};
use crate::spec::invalid::{Checked, Invalid, at_least, each, expect, lengths, within};

impl Experiment {
    /// Every setting a stage would reject, named by its key: each section's own checks (next
    /// to its type), then what only the whole experiment can say (a crop against a camera,
    /// frames against frames, models against the sections that make them, the task's
    /// geometry).
    pub fn validate(&self) -> Checked {
        self.sampler.validate().map_err(|e| e.within("sampler"))?;
        if let Some(a) = &self.assembly {
            let single = [
                ("part", self.part.is_some()),
                ("pick", self.pick.is_some()),
                ("place", self.place.is_some()),
            ];
            if let Some((key, _)) = single.iter().find(|(_, set)| *set) {
                return Err(Invalid::new(
                    *key,
                    format!(
                        "beside `assembly`: an experiment is one part (`part`, `pick`, `place`) \
                         or an `assembly` of several, not both; `{key}` belongs to a part of \
                         `assembly.parts`"
                    ),
                ));
            }
            a.validate().map_err(|e| e.within("assembly"))?;
        }
        if let Some(PartSpec::Parts(parts)) = &self.part {
            each(parts, |p| p.pose.validate().map_err(|e| e.within("pose")))
                .map_err(|e| e.within("part.parts"))?;
        }
        if let Some(p) = &self.pick {
            p.sampling
                .validate()
                .map_err(|e| e.within("pick.sampling"))?;
            lengths("pick.position", &p.position)?;
        }
        if let Some(p) = &self.place {
            p.sampling
                .validate()
                .map_err(|e| e.within("place.sampling"))?;
            p.part_pose
                .validate()
                .map_err(|e| e.within("place.part_pose"))?;
            each(&p.obstacles, ObstacleSpec::validate).map_err(|e| e.within("place.obstacles"))?;
        }
        self.label
            .tolerance
            .validate()
            .map_err(|e| e.within("label.tolerance"))?;
        self.robot.validate().map_err(|e| e.within("robot"))?;
        for (name, c) in &self.cameras {
            c.validate()
                .map_err(|e| e.within(&format!("cameras.{name}")))?;
        }
        self.build.validate().map_err(|e| e.within("build"))?;
        if let Some(r) = &self.render {
            r.validate().map_err(|e| e.within("render"))?;
            if let Some(c) = self.cameras.get(&r.camera) {
                c.fits_crop("build.crop_size", self.build.crop_size, &r.camera)?;
            }
        }
        self.gripper.validate().map_err(|e| e.within("gripper"))?;
        if let Some(f) = &self.finetune {
            f.validate().map_err(|e| e.within("finetune"))?;
        }
        if let Some(p) = &self.pretrain {
            p.validate().map_err(|e| e.within("pretrain"))?;
        }
        self.task_geometry()?;
        if let Some(ev) = &self.evaluate {
            ev.policy
                .validate()
                .map_err(|e| e.within("evaluate.policy"))?;
            ev.dynamics
                .validate()
                .map_err(|e| e.within("evaluate.dynamics"))?;
            expect(
                "evaluate.models",
                !ev.models.is_empty() || self.step_of_assembly,
                || "needs at least one entry".to_string(),
            )?;
            expect("evaluate.sets", !ev.sets.is_empty(), || {
                "needs at least one entry".to_string()
            })?;
            let titles = ev.models.iter().map(|m| ("models", &m.title, None));
            let titles = titles.chain(ev.sets.iter().map(|s| ("sets", &s.title, Some(s.frames))));
            let mut index = BTreeMap::<&str, usize>::new();
            for (list, title, frames) in titles {
                let i = index.entry(list).or_default();
                let at = format!("{list}[{i}].title");
                *i += 1;
                if let Some(t) = title {
                    super::evaluate::expand_title(t, frames, "part")
                        .map_err(|e| Invalid::new(at, e).within("evaluate"))?;
                }
            }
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
                    ModelSource::Assembly => {
                        expect(&format!("{at}.model"), self.assembly.is_some(), || {
                            format!(
                                "model `{}` is one network for an assembly's steps, but the \
                                 experiment is one part (no `assembly`); use `finetuned`",
                                m.name
                            )
                        })?;
                        expect(&format!("{at}.model"), self.finetune.is_some(), || {
                            format!(
                                "model `{}` is fine-tuned on every step's data together, but \
                                 the experiment has no `finetune` to say how",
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
                    p.validate()
                        .map_err(|e| e.within(&format!("{at}.placement")))?;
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
                    c.fits_crop(&key, crop, &set.camera)?;
                }
            }
        }
        Ok(())
    }
}

/// A placed part this far (m) from every obstacle rests on nothing.
const SUPPORT_GAP: f64 = 0.005;

/// How large (m, its longest side) a part a parallel-jaw hand picks may be: beyond it a mesh's
/// unit is off by a factor of 1000 or so, a metre file read as millimetres or the reverse.
const PART_SIDE_M: [f64; 2] = [0.001, 2.0];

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
        // A mesh of another unit than declared is no longer the part's size: a scene refusal
        // of it names its size and the unit it was read in.
        let mut size_note = String::new();
        if let PartSpec::Mesh(m) = task.part {
            let (lo, hi) = solid.aabb();
            let extent = hi - lo;
            size_note = format!(
                " (the part, read in `{}`, is {:.1} x {:.1} x {:.1} mm; if that is not its \
                 size, `part.mesh.unit` is the likely cause)",
                m.unit.symbol(),
                extent.x * 1e3,
                extent.y * 1e3,
                extent.z * 1e3
            );
            let side = extent.max_element();
            let hint = if side > PART_SIDE_M[1] {
                m.unit.smaller()
            } else if side < PART_SIDE_M[0] {
                m.unit.larger()
            } else {
                None
            };
            if let Some(unit) = hint {
                return Err(Invalid::new(
                    "part.mesh.unit",
                    format!(
                        "the mesh is {side:.4} m across read in `{}`, no part a hand picks: is \
                         its unit `{}`?",
                        m.unit.symbol(),
                        unit.symbol()
                    ),
                ));
            }
        }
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
            .pick_scene_resting(task.pick.resting().first_tried())
            .build(&solid)
            .map_err(|e| Invalid::new("pick.resting", format!("{e:#}{size_note}")))?;
        let place = task
            .place_scene()
            .build(&solid)
            .map_err(|e| Invalid::new("place.part_pose", format!("{e:#}{size_note}")))?;
        if let Some((name, gap)) = place
            .nearest_obstacle(&solid)
            .map_err(|e| Invalid::new("place.obstacles", format!("{e:#}")))?
            && gap > SUPPORT_GAP
        {
            return Err(Invalid::new(
                "place.part_pose",
                format!(
                    "the part touches nothing in its place pose: the nearest obstacle, \
                     `{name}`, is {:.1} mm away, so the part would fall when the hand lets go; \
                     set it on its support (at most {:.0} mm above){size_note}",
                    gap * 1e3,
                    SUPPORT_GAP * 1e3
                ),
            ));
        }
        if let Some(ev) = &self.evaluate {
            self.policy_depths_fit(&ev.policy, &solid, &pick)?;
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

impl Experiment {
    /// A depth range set by hand (`depth_range: sampler`) against the part it plans on: where
    /// straight-down grasps close on the part as it lies at some TCP depth under its top but
    /// at none within the range, every planned grasp would fail to hold, so the range was
    /// written for another part (often inherited through `include`). Nothing closing at any
    /// depth is the labels' to report, with their reasons.
    fn policy_depths_fit(&self, policy: &PolicySpec, solid: &Solid, pick: &Scene) -> Checked {
        // A range its own section refuses is that check's to report.
        if policy.depth_range != DepthRange::Sampler || policy.sampler.validate().is_err() {
            return Ok(());
        }
        let at = "evaluate.policy.sampler.depth_offsets_m";
        let com = solid.mass_properties().com;
        let sampler = Sampler::new(solid, com, pick, &self.gripper, &self.sampler);
        let jaw = policy.sampler.gripper_width_m;
        let top_down = TopDown::new(&sampler, solid, pick.t_world_object, jaw);
        let [lo, hi] = policy.sampler.depth_offsets_m;
        let within = spread(lo, hi, DEPTHS_TRIED);
        let mut causes = BTreeMap::<String, usize>::new();
        for d in &within {
            match top_down.closes_at(*d) {
                Ok(()) => return Ok(()),
                Err(c) => c
                    .into_iter()
                    .for_each(|(k, n)| *causes.entry(k).or_default() += n),
            }
        }
        let [min, max] = TCP_DEPTH_REACH;
        let reach = spread(min, max, REACH_STEPS);
        let closing = runs(&reach, |d| top_down.closes_at(d).is_ok());
        if closing.is_empty() {
            return Ok(());
        }
        let closing: Vec<String> = closing
            .iter()
            .map(|[a, b]| format!("{:.1} to {:.1}", a * 1e3, b * 1e3))
            .collect();
        let (cause, n) = causes
            .iter()
            .max_by_key(|(_, n)| **n)
            .expect("a failed depth counts its jaw lines");
        let tried: usize = causes.values().sum();
        Err(Invalid::new(
            at,
            format!(
                "{:?} puts the TCP {:.1} to {:.1} mm under the part's top, where no grasp \
                 straight down onto the part as it lies holds it ({n} of {tried} tried: \
                 {cause}), so every planned grasp would fail; this part closes with the TCP \
                 {} mm under its top. Set `{at}` within that for this part, or \
                 `evaluate.policy.depth_range: training` to take the depths from its training \
                 frames",
                policy.sampler.depth_offsets_m,
                lo * 1e3,
                hi * 1e3,
                closing.join(" or ")
            ),
        ))
    }
}

/// Depths tried within a hand-set range, and across the hand's whole reach for the remedy.
const DEPTHS_TRIED: usize = 3;
const REACH_STEPS: usize = 28;

/// `n` evenly spread values from `lo` to `hi` (one, `lo`, where they are equal).
fn spread(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi <= lo {
        return vec![lo];
    }
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

/// The runs of consecutive `values` that `keep` holds for, each as its first and last.
fn runs(values: &[f64], keep: impl Fn(f64) -> bool) -> Vec<[f64; 2]> {
    let mut runs: Vec<[f64; 2]> = Vec::new();
    let mut open = false;
    for &v in values {
        let kept = keep(v);
        match (kept, open) {
            (true, true) => runs.last_mut().expect("an open run")[1] = v,
            (true, false) => runs.push([v, v]),
            (false, _) => {}
        }
        open = kept;
    }
    runs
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depths_spread_over_a_range_and_closing_ones_group_into_runs() {
        assert_eq!(spread(0.0, 0.002, 3), [0.0, 0.001, 0.002]);
        assert_eq!(spread(0.003, 0.003, 3), [0.003]);
        let values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(
            runs(&values, |v| v != 3.0 && v != 4.0),
            [[1.0, 2.0], [5.0, 6.0]]
        );
        assert_eq!(runs(&values, |v| v == 4.0), [[4.0, 4.0]]);
        assert!(runs(&values, |_| false).is_empty());
    }
}
