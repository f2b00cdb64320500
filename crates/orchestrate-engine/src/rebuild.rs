//! The rebuilder: decides per task whether its stored artifact can be used, and if not, why.
//!
//! Keys cover everything a result depends on, so "is it stored under its key" is the whole
//! decision. The reason is for people: it compares the task with the last artifact built under
//! the same label (`variant/stage`), the way Snakemake's `--reason` does.

use serde::Serialize;
use serde_json::Value as Json;

use super::dag::Task;
use super::store::Store;

#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "why", rename_all = "snake_case")]
pub enum Reason {
    /// Nothing was ever built under this label.
    New,
    /// The same key was built before, but its artifact is gone (deleted, or gc'd).
    Missing,
    Version {
        old: u32,
        new: u32,
    },
    Param {
        path: String,
        old: Json,
        new: Json,
    },
    Input {
        role: String,
    },
    /// The last build's manifest cannot be read; it is reported, not trusted.
    Unknown {
        detail: String,
    },
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reason::New => write!(f, "never built"),
            Reason::Missing => write!(f, "artifact missing from the cache"),
            Reason::Version { old, new } => write!(f, "stage version {old} -> {new}"),
            Reason::Param { path, old, new } => {
                write!(f, "param {path}: {} -> {}", short(old), short(new))
            }
            Reason::Input { role } => write!(f, "input {role} changed"),
            Reason::Unknown { detail } => write!(f, "previous build unreadable: {detail}"),
        }
    }
}

fn short(v: &Json) -> String {
    let s = match v {
        Json::Null => "(unset)".to_string(),
        other => other.to_string(),
    };
    if s.len() > 40 {
        format!("{}...", &s[..37])
    } else {
        s
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Decision {
    Cached,
    Run(Vec<Reason>),
}

pub fn decide(store: &Store, task: &Task) -> Decision {
    if store.contains(&task.key) {
        Decision::Cached
    } else {
        Decision::Run(reasons(store, task))
    }
}

/// Why `task` must run, relative to the last build of its first label (or baseline).
pub fn reasons(store: &Store, task: &Task) -> Vec<Reason> {
    let Some(last) = task.history_labels().find_map(|l| store.last_key(l)) else {
        return vec![Reason::New];
    };
    if last == task.key {
        return vec![Reason::Missing];
    }
    let manifest = match store.manifest(&last) {
        Ok(m) => m,
        // The last build was deleted (gc); nothing to compare with.
        Err(_) if !store.artifact_dir(&last).exists() => return vec![Reason::New],
        Err(e) => {
            return vec![Reason::Unknown {
                detail: format!("{e:#}"),
            }];
        }
    };
    let mut out = Vec::new();
    if manifest.version != task.stage.version() {
        out.push(Reason::Version {
            old: manifest.version,
            new: task.stage.version(),
        });
    }
    diff_params("", &manifest.params, &task.params, &mut out);
    for input in &task.inputs {
        let before = manifest.inputs.iter().find(|i| i.role == input.role);
        if before.map(|b| b.key) != Some(input.key) {
            out.push(Reason::Input {
                role: input.role.clone(),
            });
        }
    }
    if out.is_empty() {
        out.push(Reason::Unknown {
            detail: "the key differs but no recorded field does".into(),
        });
    }
    out
}

/// The leaves at which two parameter trees differ, as dotted paths.
pub fn diff_params(path: &str, old: &Json, new: &Json, out: &mut Vec<Reason>) {
    match (old, new) {
        (Json::Object(a), Json::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let child = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                diff_params(
                    &child,
                    a.get(k).unwrap_or(&Json::Null),
                    b.get(k).unwrap_or(&Json::Null),
                    out,
                );
            }
        }
        // Lists of equal length differ where their items do (`part.parts[1].pose.position[2]`),
        // so the reason shows the value that changed, not a prefix both share.
        (Json::Array(a), Json::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                diff_params(&format!("{path}[{i}]"), x, y, out);
            }
        }
        (a, b) if a != b => out.push(Reason::Param {
            path: if path.is_empty() {
                "(all)".into()
            } else {
                path.to_string()
            },
            old: a.clone(),
            new: b.clone(),
        }),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn param_diffs_name_the_changed_leaves() {
        let mut out = Vec::new();
        diff_params(
            "",
            &json!({"crop": 128, "cam": {"x": 1, "y": 2}, "gone": 1}),
            &json!({"crop": 64, "cam": {"x": 1, "y": 3}}),
            &mut out,
        );
        let paths: Vec<String> = out
            .iter()
            .map(|r| match r {
                Reason::Param { path, .. } => path.clone(),
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(paths, ["cam.y", "crop", "gone"]);
        assert_eq!(out[1].to_string(), "param crop: 128 -> 64");
    }

    #[test]
    fn a_list_of_equal_length_differs_at_its_items() {
        let part = |z: f64| json!({"parts": [{"size": [0.1, 0.01]}, {"pose": {"position": [0.035, 0.0, z]}}]});
        let mut out = Vec::new();
        diff_params("part", &part(0.0), &part(0.002), &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(
            out[0].to_string(),
            "param part.parts[1].pose.position[2]: 0.0 -> 0.002"
        );
        let mut out = Vec::new();
        diff_params("xs", &json!([1, 2]), &json!([1, 2, 3]), &mut out);
        assert_eq!(out[0].to_string(), "param xs: [1,2] -> [1,2,3]");
    }
}
