//! Experiment files: YAML to typed experiments.
//!
//! A file is read into a [`tree::Node`] tree that keeps every value's origin, then rewritten in
//! this order: `include:`s are merged, `--set` overrides applied, the `executor:` section taken
//! out (it is read once for the whole run, never per variant), the `sweep:` section expanded
//! into variants; each variant is then deserialized into the caller's typed experiment with
//! serde. Whatever step finds a fault, the error names the file, line, column and key path.

mod de;
mod error;
mod include;
pub mod invalid;
mod overrides;
pub mod reference;
mod sweep;
mod tree;

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize};

pub use error::Origin;
pub use error::{SpecError, did_you_mean};
pub use invalid::{Checked, Invalid, locate};
pub use overrides::{Override, parse_set};
pub use sweep::BASE_VARIANT;
pub use tree::{Node, Value};

/// One variant of an experiment, typed, with the tree it was read from (to locate the errors
/// of later checks).
#[derive(Clone, Debug)]
pub struct Variant<T> {
    pub name: String,
    pub experiment: T,
    pub tree: Node,
    /// The swept keys and this variant's values (none without a sweep).
    pub assignments: Vec<(String, serde_json::Value)>,
}

/// Parses every `--set` argument up front, so a malformed one fails before any file is read.
pub fn parse_sets(sets: &[String]) -> Result<Vec<Override>, SpecError> {
    sets.iter()
        .enumerate()
        .map(|(i, s)| parse_set(s, i + 1))
        .collect()
}

/// The top-level key of the section that says how a run executes its stages.
pub const EXECUTOR_KEY: &str = "executor";

/// An experiment file read whole: its variants, typed, and its `executor:` section, which is
/// the run's and not a variant's (what it holds is no part of any key).
#[derive(Clone, Debug)]
pub struct ExperimentFile<T, X> {
    pub variants: Vec<Variant<T>>,
    pub executor: Option<X>,
    /// The file's tree of the executor section alone (`executor:` its one key), to locate a
    /// setting of it that a later check refuses.
    pub executor_tree: Option<Node>,
}

/// Reads `file` with its includes and overrides and returns its variants, typed.
pub fn load<T: DeserializeOwned>(
    file: &Path,
    sets: &[Override],
) -> Result<Vec<Variant<T>>, SpecError> {
    Ok(load_file::<T, serde::de::IgnoredAny>(file, sets)?.variants)
}

/// Reads `file` with its includes and overrides: its variants, typed, and its executor
/// section as `X`.
pub fn load_file<T: DeserializeOwned, X: DeserializeOwned>(
    file: &Path,
    sets: &[Override],
) -> Result<ExperimentFile<T, X>, SpecError> {
    let mut root = include::load_with_includes(file)?;
    for o in sets {
        overrides::set(&mut root, &o.path, o.value.clone())?;
    }
    let executor_entry = root.take(EXECUTOR_KEY);
    let executor = executor_entry
        .as_ref()
        .map(|entry| de::from_node(&entry.value))
        .transpose()?;
    let executor_tree = executor_entry.map(|entry| {
        let origin = entry.key_origin.clone();
        Node::new(tree::Value::Map(vec![entry]), origin)
    });
    let variants = sweep::expand(root)?
        .into_iter()
        .map(|v| {
            if let Some((key, value)) = v
                .assignments
                .iter()
                .find(|(key, _)| key.split('.').next() == Some(EXECUTOR_KEY))
            {
                return Err(SpecError::new(format!(
                    "the sweep varies `{key}`, but `{EXECUTOR_KEY}` is read once for the whole \
                     run: set it outside `sweep:`"
                ))
                .at(value.origin.clone()));
            }
            let experiment = de::from_node(&v.tree).map_err(|e| {
                if v.name == BASE_VARIANT {
                    e
                } else {
                    e.with_note(format!("in sweep variant `{}`", v.name))
                }
            })?;
            let assignments = v
                .assignments
                .iter()
                .map(|(key, value)| Ok((key.clone(), de::from_node(value)?)))
                .collect::<Result<_, SpecError>>()?;
            Ok(Variant {
                name: v.name,
                experiment,
                tree: v.tree,
                assignments,
            })
        })
        .collect::<Result<_, SpecError>>()?;
    Ok(ExperimentFile {
        variants,
        executor,
        executor_tree,
    })
}

/// Parses YAML text as if read from a file called `source`, for tests and tools that hold
/// experiment snippets in memory.
pub fn parse_text(text: &str, source: &str) -> Result<Node, SpecError> {
    tree::parse(text, &std::sync::Arc::from(source), 0)
}

/// Deserializes a tree into a typed value with located errors.
pub fn from_tree<T: DeserializeOwned>(node: &Node) -> Result<T, SpecError> {
    de::from_node(node)
}

/// A path written in an experiment file. Relative paths are taken relative to the folder of the
/// file that wrote them, so an included file may name its meshes next to itself.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, schemars::JsonSchema)]
#[serde(transparent)]
pub struct FilePath(pub PathBuf);

impl FilePath {
    pub fn as_path(&self) -> &Path {
        &self.0
    }
}

impl<'de> Deserialize<'de> for FilePath {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct PathVisitor;
        impl serde::de::Visitor<'_> for PathVisitor {
            type Value = FilePath;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a file path")
            }
            fn visit_str<E>(self, s: &str) -> Result<FilePath, E> {
                Ok(FilePath(PathBuf::from(s)))
            }
        }
        // Other deserializers (JSON manifests) see a plain newtype around a string.
        struct NewtypeVisitor;
        impl<'de> serde::de::Visitor<'de> for NewtypeVisitor {
            type Value = FilePath;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a file path")
            }
            fn visit_str<E>(self, s: &str) -> Result<FilePath, E> {
                Ok(FilePath(PathBuf::from(s)))
            }
            fn visit_string<E>(self, s: String) -> Result<FilePath, E> {
                Ok(FilePath(PathBuf::from(s)))
            }
            fn visit_newtype_struct<D: Deserializer<'de>>(
                self,
                d: D,
            ) -> Result<FilePath, D::Error> {
                d.deserialize_str(PathVisitor)
            }
        }
        d.deserialize_newtype_struct(de::FILE_PATH_MARKER, NewtypeVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    struct Exp {
        seed: u64,
        mesh: FilePath,
        #[serde(default)]
        crop: Option<u32>,
    }

    #[test]
    fn file_paths_resolve_against_the_file_that_wrote_them() {
        let dir = std::env::temp_dir().join(format!("orchestrate-spec-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("parts")).unwrap();
        std::fs::write(dir.join("parts/part.yaml"), "mesh: peg.stl\n").unwrap();
        std::fs::write(dir.join("exp.yaml"), "include: parts/part.yaml\nseed: 3\n").unwrap();
        let v: Vec<Variant<Exp>> = load(&dir.join("exp.yaml"), &[]).unwrap();
        assert_eq!(v[0].experiment.mesh.0, dir.join("parts").join("peg.stl"));
        assert_eq!(v[0].experiment.seed, 3);
    }

    #[test]
    fn sets_apply_before_the_sweep_and_errors_name_the_variant() {
        let dir = std::env::temp_dir().join(format!("orchestrate-spec2-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("exp.yaml"),
            "seed: 1\nmesh: m.stl\nsweep: {grid: {crop: [32, 64]}}\n",
        )
        .unwrap();
        let sets = parse_sets(&["seed=9".into()]).unwrap();
        let v: Vec<Variant<Exp>> = load(&dir.join("exp.yaml"), &sets).unwrap();
        assert_eq!(v.len(), 2);
        assert!(v.iter().all(|v| v.experiment.seed == 9));
        assert_eq!(v[1].experiment.crop, Some(64));
        let sets = parse_sets(&["sweep.grid.crop=[32, x]".into()]).unwrap();
        let err = load::<Exp>(&dir.join("exp.yaml"), &sets).unwrap_err();
        assert_eq!(
            err.note.as_deref(),
            Some("in sweep variant `crop=x`"),
            "{err}"
        );
        assert_eq!(&*err.origin.unwrap().source, "--set #1");
    }

    #[derive(Deserialize, Debug, PartialEq)]
    #[serde(rename_all = "snake_case", deny_unknown_fields)]
    enum Shape {
        Box { size: f64 },
        Ball { radius: f64 },
    }

    #[derive(Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    struct Shaped {
        shape: Shape,
    }

    #[test]
    fn an_including_file_chooses_another_alternative_than_its_include() {
        let dir = std::env::temp_dir().join(format!("orchestrate-spec3-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("base.yaml"), "shape: {box: {size: 1}}\n").unwrap();
        std::fs::write(
            dir.join("exp.yaml"),
            "include: base.yaml\nshape: {ball: {radius: 2}}\n",
        )
        .unwrap();
        let v: Vec<Variant<Shaped>> = load(&dir.join("exp.yaml"), &[]).unwrap();
        assert_eq!(v[0].experiment.shape, Shape::Ball { radius: 2.0 });
        // Both written in one file: which was meant is not known.
        std::fs::write(
            dir.join("both.yaml"),
            "shape: {box: {size: 1}, ball: {radius: 2}}\n",
        )
        .unwrap();
        let err = load::<Shaped>(&dir.join("both.yaml"), &[]).unwrap_err();
        assert!(err.to_string().contains("found `box`, `ball`"), "{err}");
    }

    #[derive(Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Exec {
        cpus: u32,
    }

    #[test]
    fn the_executor_section_is_read_once_and_no_sweep_varies_it() {
        let dir = std::env::temp_dir().join(format!("orchestrate-spec4-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("exp.yaml"),
            "seed: 1\nmesh: m.stl\nexecutor: {cpus: 2}\nsweep: {grid: {crop: [32, 64]}}\n",
        )
        .unwrap();
        let sets = parse_sets(&["executor.cpus=3".into()]).unwrap();
        let file: ExperimentFile<Exp, Exec> = load_file(&dir.join("exp.yaml"), &sets).unwrap();
        assert_eq!(file.executor, Some(Exec { cpus: 3 }));
        assert_eq!(file.variants.len(), 2, "every variant without the section");
        let sets = parse_sets(&["sweep.grid={executor.cpus: [1, 2]}".into()]).unwrap();
        let err = load_file::<Exp, Exec>(&dir.join("exp.yaml"), &sets).unwrap_err();
        assert!(
            err.message.contains("the sweep varies `executor.cpus`"),
            "{err}"
        );
        assert_eq!(&*err.origin.unwrap().source, "--set #1");
        let sets = parse_sets(&["executor={cpu: 2}".into()]).unwrap();
        let err = load_file::<Exp, Exec>(&dir.join("exp.yaml"), &sets).unwrap_err();
        assert!(err.to_string().contains("cpu"), "{err}");
    }
}
