//! Settings that parse but cannot work, found by the typed experiment's own checks, and their
//! place in the file.
//!
//! A check knows the key path of what it rejects (`evaluate.policy.gmm_reg_covar`), not the
//! file; [`locate`] finds the deepest node of the variant's tree along that path, so the error
//! points at the value, or at the section that leaves it at its default.

use std::fmt;

use super::error::SpecError;
use super::tree::Node;

/// A setting out of its range: where it is (a key path such as `evaluate.sets[1].frames`) and
/// what was expected.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub path: String,
    pub message: String,
}

impl Invalid {
    pub fn new(path: impl Into<String>, message: impl fmt::Display) -> Self {
        Invalid {
            path: path.into(),
            message: message.to_string(),
        }
    }

    /// The same error under a parent section: `within("evaluate")` turns `policy.x` into
    /// `evaluate.policy.x`.
    pub fn within(mut self, parent: &str) -> Self {
        self.path = join(parent, &self.path);
        self
    }
}

/// `parent.child`, where either may be empty and `child` may start with an index.
pub fn join(parent: &str, child: &str) -> String {
    match (parent.is_empty(), child.is_empty()) {
        (true, _) => child.to_string(),
        (_, true) => parent.to_string(),
        _ if child.starts_with('[') => format!("{parent}{child}"),
        _ => format!("{parent}.{child}"),
    }
}

impl fmt::Display for Invalid {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

impl std::error::Error for Invalid {}

/// Checks of settings, each naming the key it rejects.
pub type Checked = Result<(), Invalid>;

/// Each item of a list checked, an error named by the item's index (`[2].size`).
pub fn each<T>(items: &[T], check: impl Fn(&T) -> Checked) -> Checked {
    items
        .iter()
        .enumerate()
        .try_for_each(|(i, item)| check(item).map_err(|e| e.within(&format!("[{i}]"))))
}

/// Every number finite.
pub fn finite(path: &str, xs: &[f64]) -> Checked {
    expect(path, xs.iter().all(|x| x.is_finite()), || {
        format!("must be finite numbers, got {xs:?}")
    })
}

/// The largest length or coordinate (m) a scene takes: a robot cell, with room to spare. Beyond
/// it a number is a unit mistake or a typo, and the geometry libraries fail on it in ways no
/// message could explain.
pub const MAX_LENGTH_M: f64 = 100.0;

/// Lengths or coordinates (m), each finite and within [`MAX_LENGTH_M`] of zero.
pub fn lengths(path: &str, xs: &[f64]) -> Checked {
    expect(
        path,
        xs.iter().all(|x| x.is_finite() && x.abs() <= MAX_LENGTH_M),
        || format!("must be lengths in metres within {MAX_LENGTH_M} m, got {xs:?}"),
    )
}

/// `x > 0` (and finite).
pub fn positive(path: &str, x: f64) -> Checked {
    expect(path, x.is_finite() && x > 0.0, || {
        format!("must be positive, got {x}")
    })
}

/// `x >= 0` (and finite).
pub fn non_negative(path: &str, x: f64) -> Checked {
    expect(path, x.is_finite() && x >= 0.0, || {
        format!("must not be negative, got {x}")
    })
}

/// `lo <= x <= hi`.
pub fn within(path: &str, x: f64, lo: f64, hi: f64) -> Checked {
    expect(path, x >= lo && x <= hi, || {
        format!("must be between {lo} and {hi}, got {x}")
    })
}

/// A count of at least `min`.
pub fn at_least(path: &str, n: u64, min: u64) -> Checked {
    expect(path, n >= min, || {
        format!("must be at least {min}, got {n}")
    })
}

/// A `[lo, hi]` range with `lo <= hi`, both finite.
pub fn ordered(path: &str, [lo, hi]: [f64; 2]) -> Checked {
    expect(path, lo.is_finite() && hi.is_finite() && lo <= hi, || {
        format!("must be [low, high] with low <= high, got [{lo}, {hi}]")
    })
}

pub fn expect(path: &str, ok: bool, message: impl FnOnce() -> String) -> Checked {
    if ok {
        Ok(())
    } else {
        Err(Invalid::new(path, message()))
    }
}

/// The error at the deepest node of `tree` along the error's path.
pub fn locate(tree: &Node, invalid: &Invalid) -> SpecError {
    let mut node = tree;
    for segment in segments(&invalid.path) {
        let next = match segment {
            Segment::Key(k) => node.get(k),
            Segment::Index(i) => match &node.value {
                super::tree::Value::Seq(items) => items.get(i),
                _ => None,
            },
        };
        match next {
            Some(n) => node = n,
            None => break,
        }
    }
    // A setting made of several values, some given with `--set`: the user's own value is the
    // likelier cause than the file's line of the mapping it went into.
    let origin = given_on_the_command_line(node).unwrap_or(&node.origin);
    SpecError::new(invalid.message.clone())
        .at(origin.clone())
        .in_path(&invalid.path)
}

/// The origin of the first value within `node` that `--set` gave, if `node` is not one itself.
fn given_on_the_command_line(node: &Node) -> Option<&super::error::Origin> {
    let from_set = |n: &Node| n.origin.source.starts_with(super::overrides::SET_SOURCE);
    if from_set(node) {
        return None;
    }
    let children: Vec<&Node> = match &node.value {
        super::tree::Value::Map(entries) => entries.iter().map(|e| &e.value).collect(),
        super::tree::Value::Seq(items) => items.iter().collect(),
        _ => Vec::new(),
    };
    children.into_iter().find_map(|c| {
        if from_set(c) {
            Some(&c.origin)
        } else {
            given_on_the_command_line(c)
        }
    })
}

enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (key, rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !key.is_empty() {
            out.push(Segment::Key(key));
        }
        out.extend(
            rest.split(['[', ']'])
                .filter_map(|i| i.parse().ok())
                .map(Segment::Index),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_list_item_is_named_by_its_index_under_the_list() {
        let sizes = [1.0, -2.0, 3.0];
        let err = each(&sizes, |x| positive("size", *x))
            .unwrap_err()
            .within("place.obstacles");
        assert_eq!(err.path, "place.obstacles[1].size");
        assert!(each(&sizes[..1], |x| positive("size", *x)).is_ok());
    }

    #[test]
    fn an_error_points_at_the_value_or_at_the_section_that_defaults_it() {
        let tree = crate::spec::parse_text(
            "evaluate:\n  sets:\n    - {name: a}\n    - {name: b, frames: 0}\n",
            "exp.yaml",
        )
        .unwrap();
        let at = |path: &str| locate(&tree, &Invalid::new(path, "bad")).to_string();
        assert_eq!(
            at("evaluate.sets[1].frames"),
            "exp.yaml:4:25: evaluate.sets[1].frames: bad"
        );
        // Not written: the nearest section that is.
        assert_eq!(
            at("evaluate.sets[0].frames"),
            "exp.yaml:3:7: evaluate.sets[0].frames: bad"
        );
        assert_eq!(at("robot.margin"), "exp.yaml:1:1: robot.margin: bad");
    }

    #[test]
    fn paths_join_and_checks_name_their_key() {
        assert_eq!(
            Invalid::new("[2].frames", "x")
                .within("sets")
                .within("evaluate")
                .path,
            "evaluate.sets[2].frames"
        );
        assert!(positive("a", 0.0).is_err() && positive("a", f64::NAN).is_err());
        assert!(non_negative("a", 0.0).is_ok() && non_negative("a", -1e-9).is_err());
        assert_eq!(
            at_least("frames", 0, 1).unwrap_err().to_string(),
            "frames: must be at least 1, got 0"
        );
        assert!(ordered("r", [0.2, 0.1]).is_err() && ordered("r", [0.1, 0.1]).is_ok());
        assert!(within("f", 1.5, 0.0, 1.0).is_err());
    }
}
