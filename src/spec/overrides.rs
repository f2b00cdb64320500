//! Setting a value at a dotted key path: the mechanism behind `--set` and sweeps.

use std::sync::Arc;

use super::error::Origin;
use super::error::SpecError;
use super::include::join;
use super::tree::{Entry, Node, Value, parse};

/// What the origin of a value given with `--set` names as its source, before its index.
pub const SET_SOURCE: &str = "--set #";

/// `path.to.key=value` from the command line, the value in YAML syntax.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub path: Vec<String>,
    pub value: Node,
}

/// Parses the `index`-th `--set` argument (1-based, so errors can say which one).
pub fn parse_set(arg: &str, index: usize) -> Result<Override, SpecError> {
    let source: Arc<str> = Arc::from(format!("{SET_SOURCE}{index}"));
    let at = |column: usize| Origin::new(&source, 1, column as u32 + 1);
    let Some((path, value)) = arg.split_once('=') else {
        return Err(
            SpecError::new(format!("`{arg}` is not of the form path.to.key=value")).at(at(0)),
        );
    };
    let path = parse_path(path)
        .map_err(|(column, msg)| SpecError::new(format!("`{arg}`: {msg}")).at(at(column)))?;
    let value = parse(value, &source, path_len(arg) as u32 + 1)?;
    // An empty value means null, not the empty mapping a blank file stands for.
    let value = if arg.ends_with('=') {
        Node::new(Value::Null, at(arg.len()))
    } else {
        value
    };
    Ok(Override { path, value })
}

fn path_len(arg: &str) -> usize {
    arg.find('=').unwrap_or(arg.len())
}

/// Splits `a.b.c` into segments, a list item by its index as the schema writes it
/// (`sets[0].frames`) or as a segment of its own (`sets.0.frames`); an error gives the column
/// of the fault.
pub fn parse_path(text: &str) -> Result<Vec<String>, (usize, String)> {
    let mut segments = Vec::new();
    let mut column = 0;
    for segment in text.split('.') {
        if segment.is_empty() {
            return Err((
                column,
                "empty key in the path (two dots, or a dot at an end)".into(),
            ));
        }
        let (key, mut indices) = segment.split_at(segment.find('[').unwrap_or(segment.len()));
        if let Some(bad) = key
            .chars()
            .find(|c| !(c.is_alphanumeric() || *c == '_' || *c == '-'))
        {
            let at = column + key.find(bad).unwrap_or(0);
            return Err((at, format!("`{bad}` cannot be part of a key")));
        }
        if key.is_empty() {
            return Err((column, "an index needs its list's key before it".into()));
        }
        segments.push(key.to_string());
        let mut at = column + key.len();
        while !indices.is_empty() {
            let index = indices
                .strip_prefix('[')
                .and_then(|rest| rest.split_once(']'))
                .filter(|(i, _)| !i.is_empty() && i.chars().all(|c| c.is_ascii_digit()));
            let Some((index, rest)) = index else {
                return Err((at, "a list index is written `[N]`, N a number".into()));
            };
            segments.push(index.to_string());
            at += index.len() + 2;
            indices = rest;
        }
        column += segment.len() + 1;
    }
    Ok(segments)
}

/// Puts `value` at `path` in `root`, creating missing mappings on the way. List items are
/// addressed by index. The new node keeps its own origin, so later errors point at the override.
pub fn set(root: &mut Node, path: &[String], value: Node) -> Result<(), SpecError> {
    let mut node = root;
    let mut walked = String::new();
    for (depth, segment) in path.iter().enumerate() {
        let last = depth + 1 == path.len();
        let here = node.origin.clone();
        let kind = node.value.kind();
        node = match &mut node.value {
            Value::Map(entries) => {
                let i = match entries.iter().position(|e| e.key == *segment) {
                    Some(i) => i,
                    None => {
                        entries.push(Entry {
                            key: segment.clone(),
                            key_origin: value.origin.clone(),
                            value: Node::new(Value::Map(Vec::new()), value.origin.clone()),
                        });
                        entries.len() - 1
                    }
                };
                &mut entries[i].value
            }
            Value::Seq(items) => {
                let len = items.len();
                match segment.parse::<usize>().ok().filter(|i| *i < len) {
                    Some(i) => &mut items[i],
                    None => {
                        return Err(SpecError::new(format!(
                            "cannot set `{}`: `{segment}` is not an index of this list of {len}",
                            path.join(".")
                        ))
                        .at(here)
                        .in_path(&walked));
                    }
                }
            }
            _ => {
                return Err(SpecError::new(format!(
                    "cannot set `{}`: this is {kind}, not a mapping",
                    path.join(".")
                ))
                .at(here)
                .in_path(&walked));
            }
        };
        walked = join(&walked, segment);
        if last {
            *node = value;
            return Ok(());
        }
    }
    *node = value;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree(text: &str) -> Node {
        parse(text, &Arc::from("e.yaml"), 0).unwrap()
    }

    #[test]
    fn set_replaces_and_creates_with_the_override_origin() {
        let mut root = tree("a: {b: 1}\nl: [{x: 1}, {x: 2}]\n");
        let o = parse_set("a.b=[1, 2]", 1).unwrap();
        set(&mut root, &o.path, o.value).unwrap();
        let b = root.get("a").unwrap().get("b").unwrap();
        assert!(matches!(&b.value, Value::Seq(v) if v.len() == 2));
        assert_eq!(&*b.origin.source, "--set #1");
        assert_eq!(b.origin.column, 5);
        let o = parse_set("new.key=x", 2).unwrap();
        set(&mut root, &o.path, o.value).unwrap();
        assert_eq!(
            root.get("new").unwrap().get("key").unwrap().value,
            Value::Str("x".into())
        );
        let o = parse_set("l.1.x=7", 3).unwrap();
        set(&mut root, &o.path, o.value).unwrap();
        let Value::Seq(items) = &root.get("l").unwrap().value else {
            panic!()
        };
        assert_eq!(items[1].get("x").unwrap().value, Value::Int(7));
    }

    #[test]
    fn malformed_set_arguments_are_errors_with_a_column() {
        let err = parse_set("a.b", 1).unwrap_err();
        assert!(err.message.contains("path.to.key=value"), "{err}");
        let err = parse_set("a..b=1", 2).unwrap_err();
        assert_eq!(err.origin.unwrap().column, 3);
        let err = parse_set("a.b=[1,", 3).unwrap_err();
        assert_eq!(&*err.origin.clone().unwrap().source, "--set #3", "{err}");
        let err = parse_set("a b=1", 4).unwrap_err();
        assert!(err.message.contains("` ` cannot be part of a key"), "{err}");
    }

    #[test]
    fn a_list_item_is_addressed_as_the_schema_writes_it_or_by_a_segment() {
        let path = |t| parse_path(t).map_err(|(c, m)| format!("{c}: {m}"));
        assert_eq!(path("sets[0].frames").unwrap(), ["sets", "0", "frames"]);
        assert_eq!(path("sets.0.frames").unwrap(), ["sets", "0", "frames"]);
        assert_eq!(path("m[1][2]").unwrap(), ["m", "1", "2"]);
        assert_eq!(
            path("sets[x].frames").unwrap_err(),
            "4: a list index is written `[N]`, N a number"
        );
        assert_eq!(
            path("sets[0.frames").unwrap_err(),
            "4: a list index is written `[N]`, N a number"
        );
        assert!(path("[0]").unwrap_err().contains("needs its list's key"));
        assert_eq!(path("a.b$c").unwrap_err(), "3: `$` cannot be part of a key");
        let mut root = tree("l: [{x: 1}, {x: 2}]\n");
        let o = parse_set("l[1].x=5", 1).unwrap();
        set(&mut root, &o.path, o.value).unwrap();
        let Value::Seq(items) = &root.get("l").unwrap().value else {
            panic!()
        };
        assert_eq!(items[1].get("x").unwrap().value, Value::Int(5));
    }

    #[test]
    fn setting_below_a_scalar_is_an_error_naming_it() {
        let mut root = tree("a: 3\n");
        let o = parse_set("a.b=1", 1).unwrap();
        let err = set(&mut root, &o.path, o.value).unwrap_err();
        assert!(
            err.message.contains("this is an integer, not a mapping"),
            "{err}"
        );
        assert_eq!(err.origin.unwrap().line, 1);
    }
}
