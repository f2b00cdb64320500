//! A YAML document as a tree whose every node remembers where it was written.
//!
//! Includes, `--set` overrides and sweeps all rewrite the tree before it becomes a typed
//! experiment; keeping the origin on each node is what lets an error found after all of that
//! still name the file, line and column the offending value came from.

use std::fmt;
use std::path::Path;
use std::sync::Arc;

use serde::Deserialize;
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde_saphyr::Spanned;

use super::error::{Origin, SpecError};

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<Node>),
    Map(Vec<Entry>),
}

impl Value {
    /// The YAML word for this kind of value, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Null => "null",
            Value::Bool(_) => "a boolean",
            Value::Int(_) => "an integer",
            Value::Float(_) => "a number",
            Value::Str(_) => "a string",
            Value::Seq(_) => "a list",
            Value::Map(_) => "a mapping",
        }
    }
}

/// One `key: value` pair of a mapping; the key keeps its own origin for unknown-key errors.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub key: String,
    pub key_origin: Origin,
    pub value: Node,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub value: Value,
    pub origin: Origin,
}

impl Node {
    pub fn new(value: Value, origin: Origin) -> Self {
        Node { value, origin }
    }

    pub fn entries(&self) -> Option<&[Entry]> {
        match &self.value {
            Value::Map(entries) => Some(entries),
            _ => None,
        }
    }

    pub fn get(&self, key: &str) -> Option<&Node> {
        self.entries()?
            .iter()
            .find(|e| e.key == key)
            .map(|e| &e.value)
    }

    /// Removes `key` from a mapping and returns its entry.
    pub fn take(&mut self, key: &str) -> Option<Entry> {
        match &mut self.value {
            Value::Map(entries) => {
                let i = entries.iter().position(|e| e.key == key)?;
                Some(entries.remove(i))
            }
            _ => None,
        }
    }

    /// A plain-text rendering of a scalar, used to name sweep variants.
    pub fn scalar_text(&self) -> Option<String> {
        match &self.value {
            Value::Null => Some("null".into()),
            Value::Bool(b) => Some(b.to_string()),
            Value::Int(i) => Some(i.to_string()),
            Value::Float(x) => Some(x.to_string()),
            Value::Str(s) => Some(s.clone()),
            Value::Seq(_) | Value::Map(_) => None,
        }
    }
}

/// Deep merge: mappings merge key by key, anything else in `over` replaces `base`.
pub fn merge(base: Node, over: Node) -> Node {
    match (base.value, over.value) {
        (Value::Map(mut base_entries), Value::Map(over_entries)) => {
            for entry in over_entries {
                match base_entries.iter().position(|e| e.key == entry.key) {
                    Some(i) => {
                        let old = base_entries.remove(i);
                        base_entries.insert(
                            i,
                            Entry {
                                value: merge(old.value, entry.value),
                                ..entry
                            },
                        );
                    }
                    None => base_entries.push(entry),
                }
            }
            Node::new(Value::Map(base_entries), over.origin)
        }
        (_, value) => Node::new(value, over.origin),
    }
}

/// Parses one YAML document; `source` is what errors will call it (a path or `--set #2`).
/// `column_offset` shifts columns on the first line, for text cut out of a longer argument.
pub fn parse(text: &str, source: &Arc<str>, column_offset: u32) -> Result<Node, SpecError> {
    if text.trim().is_empty() {
        return Ok(Node::new(Value::Map(Vec::new()), Origin::new(source, 1, 1)));
    }
    let raw: Raw = serde_saphyr::from_str(text).map_err(|e| {
        let (line, column) = e
            .location()
            .map(|l| (l.line() as u32, l.column() as u32))
            .unwrap_or((1, 1));
        let column = if line == 1 {
            column + column_offset
        } else {
            column
        };
        SpecError::new(first_line(&e.to_string()))
            .at(Origin::new(source, line, column))
            .with_note("this is not valid YAML")
    })?;
    Ok(raw.into_node(source, column_offset))
}

/// serde-saphyr's messages carry a multi-line source snippet; ours prints the location itself.
fn first_line(message: &str) -> String {
    let line = message.lines().next().unwrap_or(message);
    let line = line.strip_prefix("error: ").unwrap_or(line);
    // The parser's hint names its own API, which means nothing to someone editing YAML.
    let line = line
        .split(", set DuplicateKeyPolicy")
        .next()
        .unwrap_or(line);
    // "line 5 column 9: invalid floating point" -> "invalid floating point"
    match line.split_once(": ") {
        Some((head, rest)) if head.starts_with("line ") => rest.to_string(),
        _ => line.to_string(),
    }
}

/// Reads a whole file as a tree, naming the file in every error.
pub fn parse_file(path: &Path) -> Result<Node, SpecError> {
    let source: Arc<str> = Arc::from(path.display().to_string());
    let text = std::fs::read_to_string(path)
        .map_err(|e| SpecError::new(format!("cannot read {}: {e}", path.display())))?;
    parse(&text, &source, 0)
}

/// The tree as serde-saphyr hands it over, before origins get their source name.
struct Raw {
    value: RawValue,
    line: u32,
    column: u32,
}

enum RawValue {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<Raw>),
    Map(Vec<(Spanned<String>, Raw)>),
}

impl Raw {
    fn into_node(self, source: &Arc<str>, column_offset: u32) -> Node {
        let shift = |line: u32, column: u32| {
            if line == 1 {
                column + column_offset
            } else {
                column
            }
        };
        let origin = Origin::new(source, self.line, shift(self.line, self.column));
        let value = match self.value {
            RawValue::Null => Value::Null,
            RawValue::Bool(b) => Value::Bool(b),
            RawValue::Int(i) => Value::Int(i),
            RawValue::Float(x) => Value::Float(x),
            RawValue::Str(s) => Value::Str(s),
            RawValue::Seq(items) => Value::Seq(
                items
                    .into_iter()
                    .map(|r| r.into_node(source, column_offset))
                    .collect(),
            ),
            RawValue::Map(entries) => Value::Map(
                entries
                    .into_iter()
                    .map(|(k, v)| {
                        let (line, column) =
                            (k.referenced.line() as u32, k.referenced.column() as u32);
                        Entry {
                            key: k.value,
                            key_origin: Origin::new(source, line, shift(line, column)),
                            value: v.into_node(source, column_offset),
                        }
                    })
                    .collect(),
            ),
        };
        Node { value, origin }
    }
}

impl<'de> Deserialize<'de> for Raw {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let spanned = Spanned::<RawValue>::deserialize(d)?;
        Ok(Raw {
            value: spanned.value,
            line: spanned.referenced.line() as u32,
            column: spanned.referenced.column() as u32,
        })
    }
}

impl<'de> Deserialize<'de> for RawValue {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(RawVisitor)
    }
}

struct RawVisitor;

impl<'de> Visitor<'de> for RawVisitor {
    type Value = RawValue;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any YAML value")
    }
    fn visit_unit<E>(self) -> Result<RawValue, E> {
        Ok(RawValue::Null)
    }
    fn visit_none<E>(self) -> Result<RawValue, E> {
        Ok(RawValue::Null)
    }
    fn visit_some<D: de::Deserializer<'de>>(self, d: D) -> Result<RawValue, D::Error> {
        RawValue::deserialize(d)
    }
    fn visit_bool<E>(self, b: bool) -> Result<RawValue, E> {
        Ok(RawValue::Bool(b))
    }
    fn visit_i64<E>(self, i: i64) -> Result<RawValue, E> {
        Ok(RawValue::Int(i))
    }
    fn visit_u64<E: de::Error>(self, u: u64) -> Result<RawValue, E> {
        i64::try_from(u)
            .map(RawValue::Int)
            .map_err(|_| E::custom(format!("integer {u} is too large")))
    }
    fn visit_f64<E>(self, x: f64) -> Result<RawValue, E> {
        Ok(RawValue::Float(x))
    }
    fn visit_str<E>(self, s: &str) -> Result<RawValue, E> {
        Ok(RawValue::Str(s.to_owned()))
    }
    fn visit_string<E>(self, s: String) -> Result<RawValue, E> {
        Ok(RawValue::Str(s))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawValue, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element::<Raw>()? {
            items.push(item);
        }
        Ok(RawValue::Seq(items))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RawValue, A::Error> {
        let mut entries: Vec<(Spanned<String>, Raw)> = Vec::new();
        while let Some(key) = map.next_key::<Spanned<String>>()? {
            let value = map.next_value::<Raw>()?;
            entries.push((key, value));
        }
        Ok(RawValue::Map(entries))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src() -> Arc<str> {
        Arc::from("t.yaml")
    }

    #[test]
    fn nodes_remember_line_and_column() {
        let node = parse("a:\n  b: 3\n  c: [1, x]\n", &src(), 0).unwrap();
        let b = node.get("a").unwrap().get("b").unwrap();
        assert_eq!(b.value, Value::Int(3));
        assert_eq!((b.origin.line, b.origin.column), (2, 6));
        let entry = &node.get("a").unwrap().entries().unwrap()[1];
        assert_eq!((entry.key_origin.line, entry.key_origin.column), (3, 3));
    }

    #[test]
    fn merge_is_deep_for_mappings_and_replaces_the_rest() {
        let base = parse("a: {x: 1, y: 2}\nl: [1, 2]\n", &src(), 0).unwrap();
        let over = parse("a: {y: 3}\nl: [9]\n", &src(), 0).unwrap();
        let merged = merge(base, over);
        let a = merged.get("a").unwrap();
        assert_eq!(a.get("x").unwrap().value, Value::Int(1));
        assert_eq!(a.get("y").unwrap().value, Value::Int(3));
        assert_eq!(merged.get("l").unwrap().entries(), None);
        assert!(matches!(&merged.get("l").unwrap().value, Value::Seq(v) if v.len() == 1));
    }

    #[test]
    fn syntax_errors_carry_a_location() {
        let err = parse("a: [1, 2\n", &src(), 0).unwrap_err();
        assert!(err.origin.is_some(), "{err}");
        assert!(err.to_string().starts_with("t.yaml:"), "{err}");
    }

    #[test]
    fn duplicate_keys_are_rejected() {
        let err = parse("a: 1\na: 2\n", &src(), 0).unwrap_err();
        assert_eq!(err.message, "duplicate mapping key: a");
        assert_eq!(err.origin.unwrap().line, 2);
    }

    #[test]
    fn empty_text_is_an_empty_mapping() {
        assert_eq!(parse("  \n", &src(), 0).unwrap().entries(), Some(&[][..]));
    }
}
