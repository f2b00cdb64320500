//! `include:` in any mapping pulls in other files, by path relative to the including file.
//! The included mappings are merged in order, and the including mapping's own keys win.

use std::path::{Path, PathBuf};

use super::error::Origin;
use super::error::SpecError;
use super::tree::{Node, Value, merge, parse_file};

pub const INCLUDE_KEY: &str = "include";

/// Reads `path` and everything it includes, returning one merged tree.
pub fn load_with_includes(path: &Path) -> Result<Node, SpecError> {
    let mut stack = Vec::new();
    load(path, &mut stack, None)
}

fn load(
    path: &Path,
    stack: &mut Vec<PathBuf>,
    included_at: Option<&Origin>,
) -> Result<Node, SpecError> {
    let locate = |err: SpecError| match included_at {
        Some(origin) => err.at(origin.clone()),
        None => err,
    };
    let canonical = std::fs::canonicalize(path).map_err(|e| {
        locate(SpecError::new(format!(
            "cannot read {}: {e}",
            path.display()
        )))
    })?;
    if let Some(start) = stack.iter().position(|p| *p == canonical) {
        let chain: Vec<String> = stack[start..]
            .iter()
            .chain(std::iter::once(&canonical))
            .map(|p| p.display().to_string())
            .collect();
        return Err(locate(
            SpecError::new(format!("include cycle: {}", chain.join(" -> ")))
                .with_note("a file may not include itself, directly or through others"),
        ));
    }
    let node = parse_file(path)?;
    if node.entries().is_none() {
        return Err(SpecError::new(format!(
            "expected a mapping at the top of the file, found {}",
            node.value.kind()
        ))
        .at(node.origin.clone()));
    }
    stack.push(canonical);
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let resolved = resolve(node, &dir, stack, "");
    stack.pop();
    resolved
}

/// Expands `include` keys depth-first; `path` is the key path, for errors.
fn resolve(
    mut node: Node,
    dir: &Path,
    stack: &mut Vec<PathBuf>,
    path: &str,
) -> Result<Node, SpecError> {
    let include = node.take(INCLUDE_KEY);
    node.value = match node.value {
        Value::Map(entries) => Value::Map(
            entries
                .into_iter()
                .map(|mut e| {
                    let child = join(path, &e.key);
                    e.value = resolve(e.value, dir, stack, &child)?;
                    Ok(e)
                })
                .collect::<Result<_, SpecError>>()?,
        ),
        Value::Seq(items) => Value::Seq(
            items
                .into_iter()
                .enumerate()
                .map(|(i, item)| resolve(item, dir, stack, &format!("{path}[{i}]")))
                .collect::<Result<_, SpecError>>()?,
        ),
        scalar => scalar,
    };
    let Some(include) = include else {
        return Ok(node);
    };
    let include_path = join(path, INCLUDE_KEY);
    let files: Vec<&Node> = match &include.value.value {
        Value::Str(_) => vec![&include.value],
        Value::Seq(items) => items.iter().collect(),
        other => {
            return Err(SpecError::new(format!(
                "expected a file path or a list of them, found {}",
                other.kind()
            ))
            .at(include.value.origin.clone())
            .in_path(&include_path));
        }
    };
    let mut base: Option<Node> = None;
    for file in files {
        let Value::Str(rel) = &file.value else {
            return Err(SpecError::new(format!(
                "expected a file path, found {}",
                file.value.kind()
            ))
            .at(file.origin.clone())
            .in_path(&include_path));
        };
        let included = load(&dir.join(rel), stack, Some(&file.origin))
            .map_err(|e| e.in_path(&include_path))?;
        base = Some(match base {
            Some(b) => merge(b, included),
            None => included,
        });
    }
    Ok(match base {
        Some(base) => merge(base, node),
        None => node,
    })
}

pub fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        path
    }

    fn tempdir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("orchestrate-include-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn nested_includes_merge_relative_to_the_including_file() {
        let dir = tempdir("nested");
        write(
            &dir,
            "shared/cameras.yaml",
            "train: {fx: 525}\nside: {fx: 500}\n",
        );
        let top = write(
            &dir,
            "exp.yaml",
            "cameras:\n  include: shared/cameras.yaml\n  side: {fx: 600}\nseed: 1\n",
        );
        let tree = load_with_includes(&top).unwrap();
        let cameras = tree.get("cameras").unwrap();
        assert_eq!(
            cameras.get("train").unwrap().get("fx").unwrap().value,
            Value::Int(525)
        );
        assert_eq!(
            cameras.get("side").unwrap().get("fx").unwrap().value,
            Value::Int(600)
        );
        assert!(cameras.get(INCLUDE_KEY).is_none());
    }

    #[test]
    fn a_missing_include_names_the_including_line() {
        let dir = tempdir("missing");
        let top = write(&dir, "exp.yaml", "seed: 1\ninclude: [nothere.yaml]\n");
        let err = load_with_includes(&top).unwrap_err();
        let origin = err.origin.clone().unwrap();
        assert_eq!((origin.line, origin.column), (2, 11), "{err}");
        assert!(err.message.contains("nothere.yaml"), "{err}");
    }

    #[test]
    fn an_include_cycle_is_an_error_naming_the_chain() {
        let dir = tempdir("cycle");
        write(&dir, "a.yaml", "include: b.yaml\nx: 1\n");
        write(&dir, "b.yaml", "include: a.yaml\ny: 1\n");
        let err = load_with_includes(&dir.join("a.yaml")).unwrap_err();
        assert!(err.message.starts_with("include cycle:"), "{err}");
        assert!(
            err.message.contains("a.yaml -> ") && err.message.contains("b.yaml"),
            "{err}"
        );
        assert_eq!(err.origin.unwrap().line, 1);
    }
}
