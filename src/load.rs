//! An experiment file into the DAG of its stage instances: the spec layer reads the file, the
//! [`Pipeline`] turns each variant into stage instances (and a sweep into its aggregates), the
//! engine wires and keys them. What every command that reads an experiment shares.

use std::ops::Range;
use std::path::Path;

use anyhow::{Context as _, Result};

use crate::engine::stage::SweepVariant;
use crate::engine::{Dag, FileHasher, Instance, Pipeline, Store};
use crate::slurm::SlurmSpec;
use crate::spec::{self, BASE_VARIANT, ExperimentFile, Override};

/// An experiment, loaded.
pub struct Loaded {
    /// How many variants its sweep has (1 without one).
    pub variants: usize,
    pub dag: Dag,
    /// Its `executor:` section, for `run --executor slurm`.
    pub executor: SlurmSpec,
}

/// The store, and the experiment's DAG with its files' content keys memoised there, its labels
/// those of the named variant `variation` when there is one.
pub fn open<P: Pipeline>(
    pipeline: &P,
    cache: &Path,
    file: &Path,
    sets: &[Override],
    variation: Option<&str>,
    targets: &[String],
) -> Result<(Store, Loaded)> {
    let store = Store::open(cache)?;
    let files = FileHasher::open(store.file_memo_path());
    let mut loaded = load_variation(pipeline, file, sets, variation, &files)?;
    files.save()?;
    if !targets.is_empty() {
        loaded.dag = loaded
            .dag
            .select(targets)
            .with_context(|| format!("{}", file.display()))?;
    }
    Ok((store, loaded))
}

fn stem(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "experiment".into())
}

/// A variant's label, the prefix of its stage instances' labels (`<variant label>/<name>`):
/// `<experiment>[+<variation>][[<sweep variant>]][@<part>]`, as in
/// `peg-crop-sweep+frames=2[crop_size=64]@pin`. Printed and parsed here only.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct VariantLabel {
    /// The experiment file's stem.
    pub experiment: String,
    /// A run with `--set`: its variation's name, so that it builds under labels of its own and
    /// never publishes over the file's reports.
    pub variation: Option<String>,
    /// A sweep's variant other than its base.
    pub sweep: Option<String>,
    /// One part of an assembly.
    pub part: Option<String>,
}

/// What joins a variation's name to the file's stem in its labels.
pub const VARIATION_MARK: char = '+';

impl VariantLabel {
    /// The label's stem (`peg`, `peg+render.frames=2`): its reports' folder.
    pub fn stem(&self) -> String {
        match &self.variation {
            Some(v) => format!("{}{VARIATION_MARK}{v}", self.experiment),
            None => self.experiment.clone(),
        }
    }

    /// A label's variant part, and the rest (`/name`, or nothing for a variant's own label).
    /// The stem ends at the first `[`, `@` or `/`; a sweep variant at the first `]` before an
    /// `@`, a `/` or the end.
    pub fn parse(label: &str) -> (VariantLabel, &str) {
        let (stem, mut rest) = label.split_at(label.find(['[', '@', '/']).unwrap_or(label.len()));
        let (experiment, variation) = match stem.split_once(VARIATION_MARK) {
            Some((e, v)) => (e, Some(v.to_string())),
            None => (stem, None),
        };
        let mut sweep = None;
        if let Some(inner) = rest.strip_prefix('[') {
            let end = (inner.match_indices(']'))
                .map(|(at, _)| at)
                .find(|&at| matches!(inner[at + 1..].chars().next(), None | Some('@' | '/')));
            if let Some(end) = end {
                sweep = Some(inner[..end].to_string());
                rest = &inner[end + 1..];
            }
        }
        let mut part = None;
        if let Some(inner) = rest.strip_prefix('@') {
            let end = inner.find('/').unwrap_or(inner.len());
            part = Some(inner[..end].to_string());
            rest = &inner[end..];
        }
        let label = VariantLabel {
            experiment: experiment.to_string(),
            variation,
            sweep,
            part,
        };
        (label, rest)
    }
}

impl std::fmt::Display for VariantLabel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.stem())?;
        if let Some(v) = &self.sweep {
            write!(f, "[{v}]")?;
        }
        if let Some(p) = &self.part {
            write!(f, "@{p}")?;
        }
        Ok(())
    }
}

/// The label of an experiment's own variant: the file's (`peg`), or a named variation's of it
/// (`peg+render.frames=2`).
pub fn file_label(file: &Path, variation: Option<&str>) -> VariantLabel {
    VariantLabel {
        experiment: stem(file),
        variation: variation.map(str::to_string),
        ..VariantLabel::default()
    }
}

/// The stem of an experiment's labels and report folders ([`file_label`]'s).
pub fn labels_stem(file: &Path, variation: Option<&str>) -> String {
    file_label(file, variation).stem()
}

/// A label of the file's own build as the named variation's: `peg@pin/label` becomes
/// `peg+render.frames=2@pin/label`; a label that names a variation already stays as it is.
pub fn label_in_variation(label: &str, variation: &str) -> String {
    match VariantLabel::parse(label) {
        (v, _) if v.variation.is_some() => label.to_string(),
        (v, rest) => {
            let v = VariantLabel {
                variation: Some(variation.to_string()),
                ..v
            };
            format!("{v}{rest}")
        }
    }
}

/// The file's own label of a variation's: `peg@pin/label` of `peg+render.frames=2@pin/label`.
pub fn without_variation(label: &str) -> Option<String> {
    let (v, rest) = VariantLabel::parse(label);
    v.variation.as_ref()?;
    let v = VariantLabel {
        variation: None,
        ..v
    };
    Some(format!("{v}{rest}"))
}

/// The variation a label names, if any: `render.frames=2` of `peg+render.frames=2/label`.
pub fn variation_of(label: &str) -> Option<String> {
    VariantLabel::parse(label).0.variation
}

impl VariantLabel {
    /// Sweep variant `variant` of this file's label: `peg-crop-sweep[crop_size=64]`, the base
    /// variant the file's own.
    pub fn in_sweep(&self, variant: &str) -> VariantLabel {
        VariantLabel {
            sweep: (variant != BASE_VARIANT).then(|| variant.to_string()),
            ..self.clone()
        }
    }

    /// Part `part` of this variant: `assembly[crop_size=64]@pin`.
    pub fn at_part(&self, part: &str) -> VariantLabel {
        VariantLabel {
            part: Some(part.to_string()),
            ..self.clone()
        }
    }
}

/// What a variation's name is written in.
fn name_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || "._=-".contains(c)
}

/// How long a variation's name may grow from its settings before it is cut and told apart by
/// a digest.
const MAX_VARIATION_NAME: usize = 64;

/// The name of the variation that a command line's `--set`s make of a file: `--name` as
/// given, else the settings as written, each `KEY=VALUE`, joined by `+`, with what a label, a
/// target pattern, a CSV field or a folder name reserves replaced (`parts[0].x` becomes
/// `parts.0.x`); none without either.
pub fn variation_name(name: Option<&str>, sets: &[String]) -> Result<Option<String>> {
    if let Some(name) = name {
        if name.is_empty() || !name.chars().all(name_char) {
            anyhow::bail!(
                "--name `{name}`: expected letters, digits and `._=-` only (it names the \
                 variation's labels and its reports folder)"
            );
        }
        return Ok(Some(name.to_string()));
    }
    if sets.is_empty() {
        return Ok(None);
    }
    let written = sets.join("\n");
    let mut slug = String::with_capacity(written.len());
    for c in written.chars() {
        match c {
            c if name_char(c) => slug.push(c),
            '\n' => slug.push(VARIATION_MARK),
            '[' => slug.push('.'),
            ']' | '\'' | '"' | ' ' => {}
            _ => slug.push('_'),
        }
    }
    if slug.len() > MAX_VARIATION_NAME {
        let digest = blake3::hash(written.as_bytes()).to_hex();
        slug.truncate(MAX_VARIATION_NAME - 9);
        slug = format!("{slug}-{}", &digest[..8]);
    }
    Ok(Some(slug))
}

/// Where a variant's stage groups lie in the staged list: its parts' (none when it is one
/// experiment), then its own (its stages, or those combining its parts, when there are any).
struct Placed<E> {
    /// The prefix of its labels.
    prefix: String,
    parts: Vec<(String, E)>,
    steps: Range<usize>,
    own: Option<usize>,
}

/// A split variant's parts as the pipeline's combining and aggregate stages see them.
fn members<'a, E>(
    parts: &'a [(String, E)],
    staged: &'a [(String, Vec<Instance>)],
    assignments: &'a [(String, serde_json::Value)],
) -> Vec<SweepVariant<'a, E>> {
    parts
        .iter()
        .zip(staged)
        .map(|((name, experiment), (label, stages))| SweepVariant {
            label,
            assignments,
            experiment,
            stages,
            parts: Vec::new(),
            part: Some(name),
        })
        .collect()
}

/// Reads an experiment, expands it and builds its DAG, under the file's own labels.
pub fn load<P: Pipeline>(
    pipeline: &P,
    file: &Path,
    sets: &[Override],
    files: &FileHasher,
) -> Result<Loaded> {
    load_variation(pipeline, file, sets, None, files)
}

/// [`load`], the labels those of the named variation when there is one
/// ([`labels_stem`]); the keys are the same either way.
pub fn load_variation<P: Pipeline>(
    pipeline: &P,
    file: &Path,
    sets: &[Override],
    variation: Option<&str>,
    files: &FileHasher,
) -> Result<Loaded> {
    let ExperimentFile {
        variants,
        executor,
        executor_tree,
    } = spec::load_file::<P::Experiment, SlurmSpec>(file, sets)?;
    if let (Some(executor), Some(tree)) = (&executor, &executor_tree) {
        executor
            .check_kinds(&pipeline.kinds())
            .map_err(|e| spec::locate(tree, &e))?;
    }
    let root = file_label(file, variation);
    let stem = root.stem();
    let locate = |v: &spec::Variant<P::Experiment>, e: anyhow::Error| {
        // A setting out of range: point at it in the file.
        match e.downcast::<spec::Invalid>() {
            Ok(invalid) => {
                let located = spec::locate(&v.tree, &invalid);
                anyhow::Error::new(if v.name == BASE_VARIANT {
                    located
                } else {
                    located.with_note(format!("in sweep variant `{}`", v.name))
                })
            }
            Err(e) if v.name == BASE_VARIANT => e.context(file.display().to_string()),
            Err(e) => e.context(format!("{}: sweep variant `{}`", file.display(), v.name)),
        }
    };
    let mut staged: Vec<(String, Vec<Instance>)> = Vec::new();
    let mut placed: Vec<Placed<P::Experiment>> = Vec::with_capacity(variants.len());
    for v in &variants {
        let variant = root.in_sweep(&v.name);
        let prefix = variant.to_string();
        let parts = pipeline.split(&v.experiment).map_err(|e| locate(v, e))?;
        let first = staged.len();
        for (name, part) in &parts {
            let stages = pipeline
                .stages(part)
                .map_err(|e| locate(v, e.context(format!("step `{name}`"))))?;
            staged.push((variant.at_part(name).to_string(), stages));
        }
        let steps = first..staged.len();
        let own = if parts.is_empty() {
            pipeline.stages(&v.experiment).map_err(|e| locate(v, e))?
        } else {
            let members = members(&parts, &staged[steps.clone()], &v.assignments);
            pipeline
                .combine(&v.experiment, &members)
                .map_err(|e| locate(v, e))?
        };
        let own = (parts.is_empty() || !own.is_empty()).then(|| {
            staged.push((prefix.clone(), own));
            staged.len() - 1
        });
        placed.push(Placed {
            prefix,
            parts,
            steps,
            own,
        });
    }
    let aggregates = if variants.len() > 1 {
        let sweep: Vec<SweepVariant<'_, P::Experiment>> = (variants.iter().zip(&placed))
            .map(|(v, p)| SweepVariant {
                label: &p.prefix,
                assignments: &v.assignments,
                experiment: &v.experiment,
                stages: p.own.map_or(&[][..], |i| &staged[i].1),
                parts: members(&p.parts, &staged[p.steps.clone()], &v.assignments),
                part: None,
            })
            .collect();
        let stages = pipeline
            .aggregates(&sweep)
            .with_context(|| format!("{}: the sweep's aggregates", file.display()))?;
        (!stages.is_empty()).then_some((stem, stages))
    } else {
        None
    };
    let mut dag = Dag::build(&staged, aggregates.as_ref(), files)
        .with_context(|| format!("{}", file.display()))?;
    if variation.is_some() {
        dag.set_baselines(without_variation);
    }
    Ok(Loaded {
        variants: variants.len(),
        dag,
        executor: executor.unwrap_or_default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_variant_label_is_printed_as_it_is_parsed() {
        let label = "peg-crop-sweep+frames=2[crop_size=64]@pin/policy.base.same-camera";
        let (v, rest) = VariantLabel::parse(label);
        assert_eq!(
            v,
            VariantLabel {
                experiment: "peg-crop-sweep".into(),
                variation: Some("frames=2".into()),
                sweep: Some("crop_size=64".into()),
                part: Some("pin".into()),
            }
        );
        assert_eq!(rest, "/policy.base.same-camera");
        assert_eq!(format!("{v}{rest}"), label);
        // A swept value may hold `]` and `@`: the variant ends at the `]` before the part.
        let (v, rest) = VariantLabel::parse("e[to=a]b@c]@pin/label");
        assert_eq!(
            (v.sweep.as_deref(), v.part.as_deref(), rest),
            (Some("to=a]b@c"), Some("pin"), "/label")
        );
        let file = file_label(Path::new("experiments/assembly.yaml"), None);
        assert_eq!(
            file.in_sweep(BASE_VARIANT).at_part("peg").to_string(),
            "assembly@peg"
        );
        assert_eq!(file.in_sweep("x=1").to_string(), "assembly[x=1]");
        assert_eq!(
            label_in_variation("assembly@peg/label", "y"),
            "assembly+y@peg/label"
        );
        assert_eq!(
            without_variation("assembly+y[x=1]/report").as_deref(),
            Some("assembly[x=1]/report")
        );
        assert_eq!(variation_of("peg/label"), None);
    }

    #[test]
    fn a_variation_is_named_by_its_settings_in_characters_a_label_allows() {
        let sets = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(variation_name(None, &[]).unwrap(), None);
        assert_eq!(
            variation_name(
                None,
                &sets(&["assembly.parts[0].pick.sampling.runs=9", "a=b c"])
            )
            .unwrap()
            .as_deref(),
            Some("assembly.parts.0.pick.sampling.runs=9+a=bc")
        );
        let long = variation_name(None, &sets(&[&format!("x={}", "1".repeat(100))])).unwrap();
        let long = long.unwrap();
        assert_eq!(long.len(), MAX_VARIATION_NAME);
        assert_ne!(
            long,
            variation_name(None, &sets(&[&format!("x={}2", "1".repeat(100))]))
                .unwrap()
                .unwrap(),
            "cut names stay apart"
        );
        assert_eq!(
            variation_name(Some("frames-2"), &sets(&["render.frames=2"]))
                .unwrap()
                .as_deref(),
            Some("frames-2")
        );
        for bad in ["a/b", "a+b", "a,b", ""] {
            let err = variation_name(Some(bad), &[]).unwrap_err().to_string();
            assert!(err.contains(&format!("--name `{bad}`: expected")), "{err}");
        }
    }

    #[test]
    fn a_variations_labels_carry_its_name_after_the_files_stem() {
        assert_eq!(
            labels_stem(Path::new("experiments/peg.yaml"), Some("x=1")),
            "peg+x=1"
        );
        for (own, varied) in [
            ("peg/label", "peg+x=1/label"),
            ("assembly@pin/label", "assembly+x=1@pin/label"),
            (
                "sweep[crop_size=64]/report",
                "sweep+x=1[crop_size=64]/report",
            ),
        ] {
            assert_eq!(label_in_variation(own, "x=1"), varied);
            assert_eq!(label_in_variation(varied, "y=2"), varied);
            assert_eq!(without_variation(varied).as_deref(), Some(own));
            assert_eq!(variation_of(varied).as_deref(), Some("x=1"));
            assert_eq!((without_variation(own), variation_of(own)), (None, None));
        }
    }
}
