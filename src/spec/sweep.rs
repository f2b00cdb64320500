//! `sweep:` turns one experiment into named variants.
//!
//! ```yaml
//! sweep:
//!   grid:                       # every combination
//!     build.crop_size: [64, 128]
//!   zip:                        # in lockstep: the i-th values go together
//!     cameras.eval.x: [0.5, 0.6]
//!     cameras.eval.z: [0.7, 0.8]
//! ```
//! gives 2 x 2 = 4 variants. A variant is an ordinary experiment tree; stages that come out
//! identical in several variants get the same key and so are one node of the DAG.

use super::error::SpecError;
use super::overrides::{parse_path, set};
use super::tree::{Entry, Node, Value};

pub const SWEEP_KEY: &str = "sweep";
/// The name of the one variant of an experiment without a sweep.
pub const BASE_VARIANT: &str = "base";

#[derive(Clone, Debug)]
pub struct Variant {
    pub name: String,
    pub tree: Node,
    /// The swept keys as written (`build.crop_size`) and this variant's values, in the
    /// sweep's order: the columns of a sweep's report.
    pub assignments: Vec<(String, Node)>,
}

/// One swept key: its path and its values.
struct Axis<'a> {
    key: &'a Entry,
    path: Vec<String>,
    values: &'a [Node],
}

/// Removes the `sweep` section from `tree` and returns the variants it describes.
pub fn expand(mut tree: Node) -> Result<Vec<Variant>, SpecError> {
    let Some(sweep) = tree.take(SWEEP_KEY) else {
        return Ok(vec![Variant {
            name: BASE_VARIANT.to_string(),
            tree,
            assignments: Vec::new(),
        }]);
    };
    let entries = sweep.value.entries().ok_or_else(|| {
        SpecError::new(format!(
            "expected a mapping with `grid` and/or `zip`, found {}",
            sweep.value.value.kind()
        ))
        .at(sweep.value.origin.clone())
        .in_path(SWEEP_KEY)
    })?;
    let mut grid = Vec::new();
    let mut zip = Vec::new();
    for entry in entries {
        match entry.key.as_str() {
            "grid" => grid = axes(entry, "sweep.grid")?,
            "zip" => zip = axes(entry, "sweep.zip")?,
            other => {
                let mut err =
                    SpecError::new(format!("unknown key `{other}`, expected `grid` or `zip`"))
                        .at(entry.key_origin.clone())
                        .in_path(&format!("sweep.{other}"));
                if let Some(best) = super::error::did_you_mean(other, ["grid", "zip"]) {
                    err = err.with_note(format!("did you mean `{best}`?"));
                }
                return Err(err);
            }
        }
    }
    if let Some(first) = zip.first() {
        if let Some(odd) = zip.iter().find(|a| a.values.len() != first.values.len()) {
            return Err(SpecError::new(format!(
                "zipped lists differ in length: `{}` has {} values, `{}` has {}",
                first.key.key,
                first.values.len(),
                odd.key.key,
                odd.values.len()
            ))
            .at(odd.key.key_origin.clone())
            .in_path(&format!("sweep.zip.{}", odd.key.key)));
        }
    }

    // Each combination is a list of (axis, value index); zip counts as one axis.
    let mut combos: Vec<Vec<(&Axis, usize)>> = vec![Vec::new()];
    for axis in &grid {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                (0..axis.values.len()).map(move |i| {
                    let mut c = c.clone();
                    c.push((axis, i));
                    c
                })
            })
            .collect();
    }
    if let Some(first) = zip.first() {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                let zip = &zip;
                (0..first.values.len()).map(move |i| {
                    let mut c = c.clone();
                    c.extend(zip.iter().map(|a| (a, i)));
                    c
                })
            })
            .collect();
    }

    let mut variants: Vec<Variant> = Vec::with_capacity(combos.len());
    for combo in &combos {
        let mut variant = tree.clone();
        for (axis, i) in combo {
            set(&mut variant, &axis.path, axis.values[*i].clone())?;
        }
        variants.push(Variant {
            name: variant_name(combo),
            tree: variant,
            assignments: combo
                .iter()
                .map(|(axis, i)| (axis.key.key.clone(), axis.values[*i].clone()))
                .collect(),
        });
    }
    make_names_unique(&mut variants);
    Ok(variants)
}

fn axes<'a>(section: &'a Entry, section_path: &str) -> Result<Vec<Axis<'a>>, SpecError> {
    let entries = section.value.entries().ok_or_else(|| {
        SpecError::new(format!(
            "expected a mapping from dotted key paths to lists of values, found {}",
            section.value.value.kind()
        ))
        .at(section.value.origin.clone())
        .in_path(section_path)
    })?;
    entries
        .iter()
        .map(|key| {
            let path = format!("{section_path}.{}", key.key);
            let segments = parse_path(&key.key).map_err(|(_, msg)| {
                SpecError::new(msg)
                    .at(key.key_origin.clone())
                    .in_path(&path)
            })?;
            match &key.value.value {
                Value::Seq(values) if !values.is_empty() => Ok(Axis {
                    key,
                    path: segments,
                    values,
                }),
                other => Err(SpecError::new(format!(
                    "expected a non-empty list of values to sweep, found {}",
                    if matches!(other, Value::Seq(_)) {
                        "an empty list"
                    } else {
                        other.kind()
                    }
                ))
                .at(key.value.origin.clone())
                .in_path(&path)),
            }
        })
        .collect()
}

/// `crop_size=64,x=0.5`: the last segment of each swept key with its value (or its index,
/// for values that are not scalars).
fn variant_name(combo: &[(&Axis, usize)]) -> String {
    if combo.is_empty() {
        return BASE_VARIANT.to_string();
    }
    combo
        .iter()
        .map(|(axis, i)| {
            let key = axis.path.last().map(String::as_str).unwrap_or("");
            let value = axis.values[*i]
                .scalar_text()
                .filter(|t| t.len() <= 24 && !t.contains([',', '=', '/', ' ']))
                .unwrap_or_else(|| format!("#{i}"));
            format!("{key}={value}")
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Two swept keys may end in the same segment; the full names then disambiguate by position.
fn make_names_unique(variants: &mut [Variant]) {
    let names: Vec<String> = variants.iter().map(|v| v.name.clone()).collect();
    for (i, variant) in variants.iter_mut().enumerate() {
        if names.iter().filter(|n| **n == variant.name).count() > 1 {
            variant.name = format!("{}#{i}", variant.name);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::spec::tree::parse;

    fn variants(text: &str) -> Result<Vec<Variant>, SpecError> {
        expand(parse(text, &Arc::from("e.yaml"), 0).unwrap())
    }

    #[test]
    fn without_a_sweep_there_is_one_base_variant() {
        let v = variants("a: 1\n").unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].name, BASE_VARIANT);
    }

    #[test]
    fn grid_is_a_product_and_zip_goes_in_lockstep() {
        let v = variants(
            "b: {crop: 1}\nsweep:\n  grid:\n    b.crop: [64, 128]\n  zip:\n    c.x: [1, 2, 3]\n    c.y: [4, 5, 6]\n",
        )
        .unwrap();
        assert_eq!(v.len(), 6);
        assert_eq!(v[0].name, "crop=64,x=1,y=4");
        assert_eq!(v[5].name, "crop=128,x=3,y=6");
        let last = &v[5].tree;
        assert_eq!(
            last.get("b").unwrap().get("crop").unwrap().value,
            Value::Int(128)
        );
        assert_eq!(
            last.get("c").unwrap().get("y").unwrap().value,
            Value::Int(6)
        );
        assert!(last.get(SWEEP_KEY).is_none());
    }

    #[test]
    fn zip_lists_of_different_length_are_an_error() {
        let err = variants("sweep:\n  zip:\n    a: [1, 2]\n    b: [1]\n").unwrap_err();
        assert!(err.message.contains("differ in length"), "{err}");
        assert_eq!(err.origin.unwrap().line, 4);
    }

    #[test]
    fn a_misspelled_sweep_section_gets_a_suggestion() {
        let err = variants("sweep:\n  gird: {a: [1]}\n").unwrap_err();
        assert_eq!(err.note.as_deref(), Some("did you mean `grid`?"));
    }

    #[test]
    fn colliding_names_are_made_unique() {
        let v = variants("sweep:\n  grid:\n    a.x: [1, 2]\n    b.x: [1]\n").unwrap();
        assert_eq!(v[0].name, "x=1,x=1");
        let v = variants("sweep:\n  zip:\n    a.x: [[1], [2]]\n").unwrap();
        assert_eq!(v[0].name, "x=#0");
        assert_eq!(v[1].name, "x=#1");
    }
}
