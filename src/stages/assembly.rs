//! `assembly:` in an experiment file: a product's parts in assembly order, each picked from the
//! table and placed where it belongs among the fixture and the parts placed before it, as the
//! paper chains its pick-and-place setups. Each step is an experiment of its own (`part`,
//! `pick`, `place`), wired apart under the label `<experiment>@<part>`; what steps share (the
//! base model's plans on a frame, a step whose inputs did not change) shares keys.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::PathBuf;

use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use super::{
    EvaluateSpec, Experiment, ModelSource, PartSpec, PickSpec, PlaceSpec, Sampling, WrittenKeys,
};
use crate::scene::mesh::{MeshSpec, Unit};
use crate::scene::{ObstacleSpec, PoseSpec, Resting};
use crate::spec::FilePath;
use crate::spec::invalid::{Checked, Invalid, each, join};

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AssemblySpec {
    /// T_world_assembly: where the assembly's frame lies in the cell.
    #[serde(default)]
    pub pose: PoseSpec,
    /// What every step's place scene holds besides the parts (a platform, a jig), in the
    /// assembly's frame.
    #[serde(default)]
    pub fixture: Vec<ObstacleSpec>,
    /// The parts, in assembly order: a step's place scene holds the fixture and every part
    /// before it in its assembled pose, and none after it.
    #[serde(default)]
    pub parts: Vec<AssemblyPart>,
    /// Instead of `parts`: a CAD export, one mesh per part in the assembly's frame.
    #[serde(default)]
    pub export: Option<CadExport>,
}

/// An assembly as CAD tools and assembly datasets export it: one mesh file per part, each in
/// the assembled frame, so that a file's own coordinates are its part's assembled pose.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CadExport {
    /// The folder of the meshes (`.stl`, `.obj`); each file is a part named by its stem.
    pub folder: FilePath,
    /// The unit of every file.
    pub unit: Unit,
    /// The parts by name (file stem) in assembly order: every mesh of the folder, once.
    pub order: Vec<String>,
    /// Where each part waits on the table and how many pick grasps to look for; its resting
    /// pose comes from its mesh (`first_valid` unless set).
    pub pick: PickSpec,
    /// How many place grasps to look for in each step's place scene.
    pub place_sampling: Sampling,
    /// Settings of single parts by name, in place of the shared ones: a part to be picked from
    /// a pose of the user's choosing gets `{cap: {pick: {resting: {stable: 1}}}}`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub parts: BTreeMap<String, ExportPart>,
}

/// One exported part's own settings; what it leaves out is the export's.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExportPart {
    #[serde(default)]
    pub pick: PickOverride,
    /// How many place grasps to look for in this part's place scene.
    #[serde(default)]
    pub place_sampling: Option<Sampling>,
}

/// A part's pick settings over the export's `pick`, each optional.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PickOverride {
    /// Its resting pose on the table (`first_valid` when neither it nor the export's `pick`
    /// sets one, `most_probable`, `{stable: N}` with N from `orchestrate poses`, or
    /// `{orientation: {rpy_deg: [...]}}`).
    #[serde(default)]
    pub resting: Option<Resting>,
    /// Where on the table (x, y in m) its centre of mass is.
    #[serde(default)]
    pub position: Option<[f64; 2]>,
    /// How many pick grasps to look for.
    #[serde(default)]
    pub sampling: Option<Sampling>,
}

impl PickOverride {
    /// Whether it sets `key` (`resting`, `position`, `sampling`) for its part.
    fn sets(&self, key: &str) -> bool {
        match key {
            "resting" => self.resting.is_some(),
            "position" => self.position.is_some(),
            "sampling" => self.sampling.is_some(),
            _ => false,
        }
    }

    fn over(&self, shared: &PickSpec) -> PickSpec {
        PickSpec {
            // A part's mesh says nothing of which face its designer meant to be down.
            resting: Some(
                (self.resting.as_ref())
                    .or(shared.resting.as_ref())
                    .cloned()
                    .unwrap_or(Resting::FirstValid),
            ),
            position: self.position.unwrap_or(shared.position),
            sampling: self
                .sampling
                .clone()
                .unwrap_or_else(|| shared.sampling.clone()),
        }
    }
}

impl CadExport {
    /// The parts in order, each a mesh whose object frame lies at its bounding box's centre
    /// with the assembly's axes, assembled at that centre.
    fn parts(&self) -> Result<Vec<AssemblyPart>, Invalid> {
        let meshes = self.meshes()?;
        if let Some(name) = self.parts.keys().find(|n| !self.order.contains(n)) {
            let near = crate::spec::did_you_mean(name, self.order.iter().map(String::as_str))
                .map(|n| format!(" (did you mean `{n}`?)"))
                .unwrap_or_default();
            return Err(Invalid::new(
                join("parts", name),
                format!(
                    "`{name}` is no part of the order{near}; the parts are: {}",
                    self.order.join(", ")
                ),
            ));
        }
        let mut parts = Vec::with_capacity(self.order.len());
        for (i, name) in self.order.iter().enumerate() {
            let at = format!("order[{i}]");
            if self.order[..i].contains(name) {
                return Err(Invalid::new(
                    at,
                    format!("`{name}` comes twice in the order"),
                ));
            }
            let Some((_, file)) = meshes.iter().find(|(stem, _)| stem == name) else {
                let near = crate::spec::did_you_mean(name, meshes.iter().map(|(s, _)| s.as_str()))
                    .map(|n| format!(" (did you mean `{n}`?)"))
                    .unwrap_or_default();
                return Err(Invalid::new(
                    at,
                    format!(
                        "no mesh `{name}.stl` or `{name}.obj` in {}{near}",
                        self.folder.as_path().display()
                    ),
                ));
            };
            let mut mesh = MeshSpec {
                file: FilePath(file.clone()),
                unit: self.unit,
                origin: None,
            };
            let vertices = mesh
                .load()
                .map_err(|e| Invalid::new(&at, format!("{e:#}")))?
                .vertices;
            let centre: [f64; 3] = std::array::from_fn(|k| {
                let (lo, hi) = vertices
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v[k]), hi.max(v[k]))
                    });
                (lo + hi) / 2.0
            });
            mesh.origin = Some(centre);
            let own = self.parts.get(name).cloned().unwrap_or_default();
            parts.push(AssemblyPart {
                name: name.clone(),
                part: PartSpec::Mesh(mesh),
                pose: PoseSpec {
                    position: centre,
                    ..PoseSpec::default()
                },
                relative_to: None,
                pick: own.pick.over(&self.pick),
                place_sampling: own
                    .place_sampling
                    .clone()
                    .unwrap_or_else(|| self.place_sampling.clone()),
            });
        }
        if let Some((stem, _)) = meshes.iter().find(|(stem, _)| !self.order.contains(stem)) {
            return Err(Invalid::new(
                "order",
                format!(
                    "the mesh `{stem}` of {} is in no step: name it in the order, or move it \
                     out of the folder (an absent part would not stand in the later place scenes)",
                    self.folder.as_path().display()
                ),
            ));
        }
        Ok(parts)
    }

    /// The folder's meshes by stem, in name order.
    fn meshes(&self) -> Result<Vec<(String, PathBuf)>, Invalid> {
        let folder = self.folder.as_path();
        let entries = std::fs::read_dir(folder).map_err(|e| {
            Invalid::new(
                "folder",
                format!(
                    "cannot list {} ({e}); expected a folder of .stl or .obj meshes",
                    folder.display()
                ),
            )
        })?;
        let mut meshes: Vec<(String, PathBuf)> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .is_some_and(|x| matches!(x.to_ascii_lowercase().to_str(), Some("stl" | "obj")))
            })
            .filter_map(|p| Some((p.file_stem()?.to_string_lossy().into_owned(), p)))
            .collect();
        meshes.sort();
        if let Some(w) = meshes.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(Invalid::new(
                "folder",
                format!(
                    "two meshes are named `{}`: a part's name is its file's stem",
                    w[0].0
                ),
            ));
        }
        crate::spec::invalid::expect("folder", !meshes.is_empty(), || {
            format!("{} holds no .stl or .obj mesh", folder.display())
        })?;
        Ok(meshes)
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AssemblyPart {
    /// Names the step (`assembly@peg/...`) and the part where later steps meet it.
    pub name: String,
    /// Its model in its own (object) frame: `{parts: [...]}` or `{mesh: {file, unit}}`.
    pub part: PartSpec,
    /// Its assembled pose: T_assembly_part, or with `relative_to` T_other_part.
    #[serde(default)]
    pub pose: PoseSpec,
    /// A fixture obstacle or an earlier part that `pose` is given relative to.
    #[serde(default)]
    pub relative_to: Option<String>,
    /// Where it waits on the table, and how many pick grasps to look for there.
    pub pick: PickSpec,
    /// How many place grasps to look for in its place scene.
    pub place_sampling: Sampling,
}

/// One step of an assembly: its part, picked and placed.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub name: String,
    pub part: PartSpec,
    pub pick: PickSpec,
    pub place: PlaceSpec,
}

impl AssemblySpec {
    /// Each section's own ranges, and the names: unique, and a pose relative only to the
    /// fixture or an earlier part.
    pub fn validate(&self) -> Checked {
        let parts = self.parts()?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        each(&self.fixture, ObstacleSpec::validate).map_err(|e| e.within("fixture"))?;
        let checked = self.resolve(&parts).and_then(|_| {
            each(&parts, |p| {
                p.pose.validate().map_err(|e| e.within("pose"))?;
                p.pick
                    .sampling
                    .validate()
                    .map_err(|e| e.within("pick.sampling"))?;
                crate::spec::invalid::lengths("pick.position", &p.pick.position)?;
                p.place_sampling
                    .validate()
                    .map_err(|e| e.within("place_sampling"))
            })
            .map_err(|e| e.within("parts"))
        });
        match &self.export {
            None => checked,
            // The parts were made from the export: the error goes where the user wrote them.
            Some(export) => checked.map_err(|e| {
                let index = e.path.strip_prefix("parts[").and_then(|r| {
                    let (i, rest) = r.split_once(']')?;
                    Some((i.parse().ok()?, rest.trim_start_matches('.')))
                });
                let Some((i, rest)) = index else { return e };
                let path = match rest.split_once('.').map_or(rest, |(h, _)| h) {
                    "pose" | "pick" | "place_sampling" => {
                        step_path(Some(export), i, &as_step_path(rest))
                    }
                    _ => format!("assembly.export.order[{i}]"),
                };
                let path = path.strip_prefix("assembly.").unwrap_or(&path).to_string();
                let why = if path == "export.unit" {
                    format!(
                        " (`{}`'s assembled pose is its mesh's coordinates read in {}: is that \
                         the unit the CAD tool wrote?)",
                        export.order[i],
                        export.unit.symbol()
                    )
                } else {
                    String::new()
                };
                Invalid::new(path, format!("{}{why}", e.message))
            }),
        }
    }

    /// The parts in assembly order, as written or read from the export.
    fn parts(&self) -> Result<Cow<'_, [AssemblyPart]>, Invalid> {
        match (&self.export, self.parts.is_empty()) {
            (None, false) => Ok(Cow::Borrowed(&self.parts)),
            (Some(export), true) => Ok(Cow::Owned(export.parts().map_err(|e| e.within("export"))?)),
            (Some(_), false) => Err(Invalid::new(
                "export",
                "an assembly has `parts` or an `export`, not both",
            )),
            (None, true) => Err(Invalid::new(
                "parts",
                "an assembly needs at least one part (or an `export` folder of meshes)",
            )),
        }
    }

    /// T_assembly_part of every part, in order.
    fn resolve(&self, parts: &[AssemblyPart]) -> Result<Vec<Pose3>, Invalid> {
        let mut placed: Vec<(&str, Pose3)> = Vec::new();
        for (i, p) in parts.iter().enumerate() {
            let at = format!("parts[{i}]");
            if placed.iter().any(|(n, _)| *n == p.name)
                || self.fixture.iter().any(|o| o.name == p.name)
            {
                return Err(Invalid::new(
                    join(&at, "name"),
                    format!(
                        "`{}` names another part or a fixture obstacle already",
                        p.name
                    ),
                ));
            }
            let t_frame_part = p.pose.to_pose();
            let t_assembly_part = match &p.relative_to {
                None => t_frame_part,
                Some(other) => {
                    let earlier = placed.iter().find(|(n, _)| n == other).map(|(_, t)| *t);
                    let fixture = self.fixture.iter().find(|o| o.name == *other);
                    match (earlier, fixture) {
                        (Some(t), _) => t * t_frame_part,
                        (None, Some(o)) => o.pose.to_pose() * t_frame_part,
                        (None, None) => {
                            let later = parts[i..].iter().any(|q| q.name == *other);
                            let known = placed
                                .iter()
                                .map(|(n, _)| *n)
                                .chain(self.fixture.iter().map(|o| o.name.as_str()));
                            let message = if later {
                                format!(
                                    "`{other}` comes at or after `{}` in the assembly order: \
                                     a part is placed relative to the fixture or an earlier part",
                                    p.name
                                )
                            } else {
                                let near = crate::spec::did_you_mean(other, known.clone())
                                    .map(|n| format!(" (did you mean `{n}`?)"))
                                    .unwrap_or_default();
                                let names: Vec<&str> = known.collect();
                                format!(
                                    "`{other}` is no fixture obstacle or earlier part{near}; \
                                     there are: {}",
                                    names.join(", ")
                                )
                            };
                            return Err(Invalid::new(join(&at, "relative_to"), message));
                        }
                    }
                }
            };
            placed.push((&p.name, t_assembly_part));
        }
        Ok(placed.into_iter().map(|(_, t)| t).collect())
    }

    /// The steps in assembly order: step k places its part among the fixture and parts
    /// 0..k, all in the world frame.
    pub fn steps(&self) -> Result<Vec<Step>, Invalid> {
        let t_world_assembly = self.pose.to_pose();
        let in_world =
            |t_assembly_x: Pose3| PoseSpec::from_pose(&(t_world_assembly * t_assembly_x));
        let fixture: Vec<ObstacleSpec> = self
            .fixture
            .iter()
            .map(|o| ObstacleSpec {
                pose: in_world(o.pose.to_pose()),
                ..o.clone()
            })
            .collect();
        let parts = self.parts()?;
        let t_assembly_parts = self.resolve(&parts)?;
        let mut steps = Vec::with_capacity(parts.len());
        let mut obstacles = fixture;
        for (p, t_assembly_part) in parts.iter().zip(&t_assembly_parts) {
            let pose = in_world(*t_assembly_part);
            steps.push(Step {
                name: p.name.clone(),
                part: p.part.clone(),
                pick: p.pick.clone(),
                place: PlaceSpec {
                    part_pose: pose.clone(),
                    relative_to: None,
                    obstacles: obstacles.clone(),
                    sampling: p.place_sampling.clone(),
                },
            });
            obstacles.push(as_obstacle(&p.name, &p.part, pose));
        }
        Ok(steps)
    }
}

/// A placed part as later steps meet it: an obstacle of its own shape.
fn as_obstacle(name: &str, part: &PartSpec, pose: PoseSpec) -> ObstacleSpec {
    let (mesh, parts) = match part {
        PartSpec::Mesh(m) => (Some(m.clone()), None),
        PartSpec::Parts(p) => (None, Some(p.clone())),
    };
    ObstacleSpec {
        name: name.to_string(),
        size: None,
        mesh,
        parts,
        pose,
    }
}

/// Where a step's own setting is written in the assembly's file: a step's `part`, `pick` and
/// `place` are sections of `assembly.parts[i]`, or, read from an export, its mesh's name in
/// `assembly.export.order[i]`, its own `assembly.export.parts.<name>` where it sets the key, and
/// the export's shared settings. An exported part's assembled pose is its mesh's coordinates in
/// the export's unit, so a pose out of range is the unit's (or the mesh's) mistake.
pub fn step_path(export: Option<&CadExport>, index: usize, path: &str) -> String {
    let (head, rest) = path.split_once('.').unwrap_or((path, ""));
    let Some(export) = export else {
        let at = format!("assembly.parts[{index}]");
        return match (head, rest) {
            ("part", _) | ("pick", _) => join(&at, path),
            ("place", r) if r.starts_with("sampling") => join(&at, &format!("place_{r}")),
            ("place", _) => join(&at, "pose"),
            _ => path.to_string(),
        };
    };
    let name = export
        .order
        .get(index)
        .map(String::as_str)
        .unwrap_or_default();
    let own = export.parts.get(name);
    let part_at = format!("assembly.export.parts.{name}");
    let key = rest.split(['.', '[']).next().unwrap_or_default();
    match (head, rest) {
        ("part", "mesh.unit") => "assembly.export.unit".to_string(),
        ("place", r) if r.starts_with("part_pose") => "assembly.export.unit".to_string(),
        ("pick", _) if own.is_some_and(|p| p.pick.sets(key)) => join(&part_at, path),
        ("pick", _) => join("assembly.export", path),
        ("place", r) if r.starts_with("sampling") => {
            let at = if own.is_some_and(|p| p.place_sampling.is_some()) {
                part_at
            } else {
                "assembly.export".to_string()
            };
            join(&at, &format!("place_{r}"))
        }
        ("part" | "place", _) => format!("assembly.export.order[{index}]"),
        _ => path.to_string(),
    }
}

/// A check of `AssemblySpec::validate` on `parts[i].<path>`, in a step's terms
/// (`pose` is its place pose, `place_sampling` its place scene's sampling).
fn as_step_path(path: &str) -> String {
    let (head, rest) = path.split_once('.').unwrap_or((path, ""));
    match head {
        "pose" => join("place.part_pose", rest),
        "place_sampling" => join("place.sampling", rest),
        _ => path.to_string(),
    }
}

impl Experiment {
    /// The assembly's steps as experiments of their own, named by their parts; none for an
    /// experiment of one part (or none). Each step is checked where the file writes it.
    pub fn steps(&self) -> anyhow::Result<Vec<(String, Experiment)>> {
        let Some(a) = &self.assembly else {
            return Ok(Vec::new());
        };
        self.validate()?;
        let steps = a.steps().map_err(|e| e.within("assembly"))?;
        steps
            .into_iter()
            .enumerate()
            .map(|(i, step)| {
                let experiment = Experiment {
                    assembly: None,
                    part: Some(step.part),
                    pick: Some(step.pick),
                    place: Some(step.place),
                    // The network over every step is the assembly's, wired by `combine`.
                    evaluate: self.evaluate.as_ref().map(|ev| EvaluateSpec {
                        models: ev
                            .models
                            .iter()
                            .filter(|m| m.model != ModelSource::Assembly)
                            .cloned()
                            .collect(),
                        ..ev.clone()
                    }),
                    step_of_assembly: true,
                    written: {
                        let at = |path| step_path(a.export.as_ref(), i, path);
                        WrittenKeys {
                            resting: at("pick.resting"),
                            // An exported part's place pose is its mesh's coordinates.
                            place_pose: match &a.export {
                                Some(_) => "assembly.export.folder".into(),
                                None => at("place.part_pose"),
                            },
                            fixtures: "assembly.fixture".into(),
                            pick_sampling: at("pick.sampling"),
                            place_sampling: at("place.sampling"),
                        }
                    },
                    ..self.clone()
                };
                experiment.validate().map_err(|e| {
                    Invalid::new(step_path(a.export.as_ref(), i, &e.path), e.message)
                })?;
                Ok((step.name, experiment))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> AssemblySpec {
        crate::spec::from_tree(&crate::spec::parse_text(text, "a.yaml").unwrap()).unwrap()
    }

    const THREE: &str = "
pose: {position: [0.5, 0.3, 0.0]}
fixture: [{name: platform, size: [0.2, 0.2, 0.1], pose: {position: [0, 0, 0.05]}}]
parts:
  - name: base
    part: {parts: [{shape: {box: {size: [0.06, 0.06, 0.02]}}}]}
    pose: {position: [0, 0, 0.01]}
    relative_to: platform
    pick: {sampling: {runs: 1, grasps_per_run: 2}}
    place_sampling: {runs: 1, grasps_per_run: 2}
  - name: peg
    part: {parts: [{shape: {box: {size: [0.01, 0.01, 0.05]}}}]}
    pose: {position: [0, 0, 0.035]}
    relative_to: base
    pick: {sampling: {runs: 1, grasps_per_run: 2}}
    place_sampling: {runs: 1, grasps_per_run: 2}
  - name: cap
    part: {parts: [{shape: {box: {size: [0.02, 0.02, 0.01]}}}]}
    pose: {position: [0, 0, 0.03]}
    relative_to: peg
    pick: {sampling: {runs: 1, grasps_per_run: 2}}
    place_sampling: {runs: 1, grasps_per_run: 2}
";

    #[test]
    fn a_steps_place_scene_holds_the_fixture_and_exactly_the_earlier_parts() {
        let steps = spec(THREE).steps().unwrap();
        let names = |s: &Step| -> Vec<String> {
            s.place.obstacles.iter().map(|o| o.name.clone()).collect()
        };
        assert_eq!(names(&steps[0]), ["platform"]);
        assert_eq!(names(&steps[1]), ["platform", "base"]);
        assert_eq!(names(&steps[2]), ["platform", "base", "peg"]);
        // Poses chain: the platform at 0.05 above the assembly frame, the base 0.01 above the
        // platform's centre, the peg 0.035 above the base, the cap 0.03 above the peg.
        let z = |p: &PoseSpec| p.position[2];
        assert!((z(&steps[0].place.part_pose) - 0.06).abs() < 1e-12);
        assert!((z(&steps[2].place.part_pose) - 0.125).abs() < 1e-12);
        assert!((steps[2].place.part_pose.position[0] - 0.5).abs() < 1e-12);
        // An earlier part stands where its own step placed it, as its own shape.
        let peg = &steps[2].place.obstacles[2];
        assert_eq!(peg.pose, steps[1].place.part_pose);
        assert!(peg.parts.is_some() && peg.size.is_none());
    }

    #[test]
    fn a_pose_relative_to_a_later_or_unknown_part_is_refused_at_its_key() {
        let later = spec(&THREE.replace("relative_to: platform", "relative_to: cap"));
        let err = later.validate().unwrap_err();
        assert_eq!(err.path, "parts[0].relative_to");
        assert!(err.message.contains("comes at or after `base`"), "{err}");
        let unknown = spec(&THREE.replace("relative_to: base", "relative_to: bse"));
        let err = unknown.validate().unwrap_err();
        assert_eq!(err.path, "parts[1].relative_to");
        assert!(err.message.contains("did you mean `base`?"), "{err}");
        let twice = spec(&THREE.replace("name: cap", "name: peg"));
        assert_eq!(twice.validate().unwrap_err().path, "parts[2].name");
    }

    #[test]
    fn a_steps_settings_are_reported_under_its_part() {
        let written = |i, path| step_path(None, i, path);
        assert_eq!(
            written(2, "pick.position"),
            "assembly.parts[2].pick.position"
        );
        assert_eq!(
            written(0, "part.mesh.unit"),
            "assembly.parts[0].part.mesh.unit"
        );
        assert_eq!(written(1, "place.part_pose"), "assembly.parts[1].pose");
        assert_eq!(written(1, "place.obstacles"), "assembly.parts[1].pose");
        assert_eq!(
            written(1, "place.sampling.runs"),
            "assembly.parts[1].place_sampling.runs"
        );
        assert_eq!(written(1, "render.frames"), "render.frames");
        let export: CadExport = crate::spec::from_tree(
            &crate::spec::parse_text(
                "{folder: x, unit: mm, order: [a, b, c], pick: {sampling: {runs: 1, grasps_per_run: 2}}, place_sampling: {runs: 1, \
                 grasps_per_run: 2}, parts: {b: {pick: {resting: {stable: 1}}}}}",
                "a.yaml",
            )
            .unwrap(),
        )
        .unwrap();
        let exported = |i, path| step_path(Some(&export), i, path);
        assert_eq!(exported(2, "part.mesh.unit"), "assembly.export.unit");
        assert_eq!(exported(2, "place.part_pose"), "assembly.export.unit");
        assert_eq!(exported(2, "place.obstacles"), "assembly.export.order[2]");
        assert_eq!(
            exported(1, "pick.resting"),
            "assembly.export.parts.b.pick.resting"
        );
        assert_eq!(
            exported(1, "pick.position"),
            "assembly.export.pick.position"
        );
        assert_eq!(
            exported(0, "pick.position"),
            "assembly.export.pick.position"
        );
        assert_eq!(
            exported(1, "place.sampling.runs"),
            "assembly.export.place_sampling.runs"
        );
    }
}
