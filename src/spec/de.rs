//! serde's `Deserializer` over the located tree, so that typed experiments get file, line,
//! column and key path in every error, including those found after includes and overrides.

use std::path::Path;

use serde::de::{
    self, DeserializeSeed, EnumAccess, IntoDeserializer, MapAccess, SeqAccess, VariantAccess,
    Visitor,
};

use super::error::SpecError;
use super::tree::{Entry, Node, Value};

/// The newtype name by which [`super::FilePath`] asks for a path resolved against the folder of
/// the file that wrote it.
pub(crate) const FILE_PATH_MARKER: &str = "__orchestrate_file_path";

pub fn from_node<T: de::DeserializeOwned>(node: &Node) -> Result<T, SpecError> {
    T::deserialize(NodeDe {
        node,
        path: String::new(),
    })
}

struct NodeDe<'a> {
    node: &'a Node,
    path: String,
}

impl NodeDe<'_> {
    fn locate(&self, err: SpecError) -> SpecError {
        err.at(self.node.origin.clone()).in_path(&self.path)
    }

    fn child_path(&self, segment: &str) -> String {
        if self.path.is_empty() {
            segment.to_string()
        } else {
            format!("{}.{segment}", self.path)
        }
    }
}

/// The largest magnitude any number of an experiment takes: counts and seeds are integers, and
/// no length, angle, rate or weight comes near it (lengths, in metres, stop at 100 m by their
/// own checks). Beyond it a value is a typo or a fuzzer's, and the geometry it would reach fails
/// in ways no message could explain.
pub const MAX_MAGNITUDE: f64 = 1e6;

fn bounded(x: f64) -> Result<(), SpecError> {
    if !x.is_finite() {
        return Err(SpecError::new(format!(
            "expected a finite number, found {x}"
        )));
    }
    if x.abs() > MAX_MAGNITUDE {
        return Err(SpecError::new(format!(
            "{x:e} is out of range: no setting takes a number beyond {MAX_MAGNITUDE:e} in \
             magnitude (lengths are in metres)"
        )));
    }
    Ok(())
}

macro_rules! forward_to_any {
    ($($method:ident)*) => {
        $(fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SpecError> {
            self.deserialize_any(visitor)
        })*
    };
}

impl<'de> de::Deserializer<'de> for NodeDe<'_> {
    type Error = SpecError;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SpecError> {
        let result = match &self.node.value {
            Value::Null => visitor.visit_unit(),
            Value::Bool(b) => visitor.visit_bool(*b),
            Value::Int(i) => visitor.visit_i64(*i),
            Value::Float(x) => visitor.visit_f64(*x),
            Value::Str(s) => visitor.visit_str(s),
            Value::Seq(items) => visitor.visit_seq(SeqDe {
                items: items.iter(),
                index: 0,
                path: &self.path,
            }),
            Value::Map(entries) => visitor.visit_map(MapDe {
                entries: entries.iter(),
                current: None,
                path: &self.path,
            }),
        };
        result.map_err(|e| self.locate(e))
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SpecError> {
        match self.node.value {
            Value::Null => visitor.visit_none(),
            _ => visitor.visit_some(self),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        if name == FILE_PATH_MARKER {
            let Value::Str(text) = &self.node.value else {
                return Err(self.locate(SpecError::new(format!(
                    "expected a file path, found {}",
                    self.node.value.kind()
                ))));
            };
            let resolved = resolve_against(&self.node.origin.source, text);
            return visitor.visit_string(resolved).map_err(|e| self.locate(e));
        }
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        let result = match &self.node.value {
            Value::Str(s) => visitor.visit_enum(s.as_str().into_deserializer()),
            Value::Map(entries) if entries.len() == 1 || overrides_its_include(entries) => visitor
                .visit_enum(EnumDe {
                    entry: entries.last().expect("a non-empty mapping"),
                    path: &self.path,
                }),
            Value::Map(entries) if entries.len() > 1 => {
                let keys: Vec<String> = entries.iter().map(|e| format!("`{}`", e.key)).collect();
                Err(SpecError::new(format!(
                    "expected a name or a mapping with one key (one of them), found {}",
                    keys.join(", ")
                )))
            }
            other => Err(SpecError::new(format!(
                "expected a name or a mapping with one key, found {}",
                other.kind()
            ))),
        };
        result.map_err(|e| self.locate(e))
    }

    fn deserialize_f64<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SpecError> {
        match &self.node.value {
            Value::Int(i) => bounded(*i as f64),
            Value::Float(x) => bounded(*x),
            _ => Ok(()),
        }
        .map_err(|e| self.locate(e))?;
        self.deserialize_any(visitor)
    }

    fn deserialize_f32<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, SpecError> {
        self.deserialize_f64(visitor)
    }

    forward_to_any! {
        deserialize_bool deserialize_i8 deserialize_i16 deserialize_i32 deserialize_i64
        deserialize_u8 deserialize_u16 deserialize_u32 deserialize_u64 deserialize_char deserialize_str deserialize_string deserialize_bytes
        deserialize_byte_buf deserialize_unit deserialize_seq deserialize_map
        deserialize_identifier deserialize_ignored_any
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        self.deserialize_any(visitor)
    }

    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        self.deserialize_any(visitor)
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        self.deserialize_any(visitor)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        self.deserialize_any(visitor)
    }
}

/// A relative path in a file is relative to that file's folder, wherever it was included from.
fn resolve_against(source: &str, text: &str) -> String {
    let path = Path::new(text);
    if path.is_absolute() {
        return text.to_string();
    }
    match Path::new(source).parent() {
        Some(dir) if Path::new(source).is_file() => dir.join(path).display().to_string(),
        _ => text.to_string(),
    }
}

struct SeqDe<'a, 'p> {
    items: std::slice::Iter<'a, Node>,
    index: usize,
    path: &'p str,
}

impl<'de> SeqAccess<'de> for SeqDe<'_, '_> {
    type Error = SpecError;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, SpecError> {
        let Some(node) = self.items.next() else {
            return Ok(None);
        };
        let path = format!("{}[{}]", self.path, self.index);
        self.index += 1;
        // Errors raised after the value was read (try_from, deserialize_with) still belong here.
        seed.deserialize(NodeDe {
            node,
            path: path.clone(),
        })
        .map(Some)
        .map_err(|e| e.at(node.origin.clone()).in_path(&path))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.items.len())
    }
}

struct MapDe<'a, 'p> {
    entries: std::slice::Iter<'a, Entry>,
    current: Option<&'a Entry>,
    path: &'p str,
}

impl MapDe<'_, '_> {
    fn entry_path(&self, entry: &Entry) -> String {
        NodeDe {
            node: &entry.value,
            path: self.path.to_string(),
        }
        .child_path(&entry.key)
    }
}

impl<'de> MapAccess<'de> for MapDe<'_, '_> {
    type Error = SpecError;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, SpecError> {
        let Some(entry) = self.entries.next() else {
            return Ok(None);
        };
        self.current = Some(entry);
        let key: de::value::StrDeserializer<'_, SpecError> = entry.key.as_str().into_deserializer();
        seed.deserialize(key).map(Some).map_err(|e| {
            e.at(entry.key_origin.clone())
                .in_path(&self.entry_path(entry))
        })
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, SpecError> {
        let entry = self
            .current
            .take()
            .ok_or_else(|| SpecError::new("value requested before its key"))?;
        let path = self.entry_path(entry);
        // Errors raised after the value was read (try_from, deserialize_with) still belong here.
        seed.deserialize(NodeDe {
            node: &entry.value,
            path: path.clone(),
        })
        .map_err(|e| e.at(entry.value.origin.clone()).in_path(&path))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.entries.len())
    }
}

/// Whether a mapping that names one of several alternatives holds a second only because an
/// including file (or `--set`) chose another than its include did: the merge kept the
/// include's key and appended the override's, which must win as every override does. Two
/// keys written in one file are a mistake, not an override.
fn overrides_its_include(entries: &[Entry]) -> bool {
    let (last, rest) = entries.split_last().expect("a non-empty mapping");
    !rest.is_empty()
        && rest
            .iter()
            .all(|e| e.key_origin.source != last.key_origin.source)
}

struct EnumDe<'a, 'p> {
    entry: &'a Entry,
    path: &'p str,
}

impl<'a, 'de> EnumAccess<'de> for EnumDe<'a, '_> {
    type Error = SpecError;
    type Variant = NodeDe<'a>;

    fn variant_seed<V: DeserializeSeed<'de>>(
        self,
        seed: V,
    ) -> Result<(V::Value, NodeDe<'a>), SpecError> {
        let path = if self.path.is_empty() {
            self.entry.key.clone()
        } else {
            format!("{}.{}", self.path, self.entry.key)
        };
        let key: de::value::StrDeserializer<'_, SpecError> =
            self.entry.key.as_str().into_deserializer();
        let variant = seed
            .deserialize(key)
            .map_err(|e| e.at(self.entry.key_origin.clone()).in_path(&path))?;
        Ok((
            variant,
            NodeDe {
                node: &self.entry.value,
                path,
            },
        ))
    }
}

impl<'de> VariantAccess<'de> for NodeDe<'_> {
    type Error = SpecError;

    fn unit_variant(self) -> Result<(), SpecError> {
        match self.node.value {
            Value::Null => Ok(()),
            _ => Err(self.locate(SpecError::new("this variant takes no value"))),
        }
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value, SpecError> {
        seed.deserialize(self)
    }

    fn tuple_variant<V: Visitor<'de>>(
        self,
        _len: usize,
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        de::Deserializer::deserialize_any(self, visitor)
    }

    fn struct_variant<V: Visitor<'de>>(
        self,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, SpecError> {
        de::Deserializer::deserialize_any(self, visitor)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use serde::Deserialize;

    use super::*;
    use crate::spec::tree::parse;

    #[derive(Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Camera {
        fx: f64,
        fy: f64,
        #[serde(default)]
        name: Option<String>,
    }

    #[derive(Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields, rename_all = "snake_case")]
    enum Shape {
        Unit,
        Box { size: [f64; 3] },
    }

    #[derive(Deserialize, Debug, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Top {
        cameras: Vec<Camera>,
        shape: Shape,
    }

    fn load(text: &str) -> Result<Top, SpecError> {
        from_node(&parse(text, &Arc::from("e.yaml"), 0).unwrap())
    }

    #[test]
    fn reads_structs_lists_and_enums() {
        let top =
            load("cameras:\n  - {fx: 525, fy: 525.5}\nshape: {box: {size: [1, 2, 3]}}\n").unwrap();
        assert_eq!(top.cameras[0].fx, 525.0);
        assert_eq!(
            top.shape,
            Shape::Box {
                size: [1.0, 2.0, 3.0]
            }
        );
        assert_eq!(
            load("cameras: []\nshape: unit\n").unwrap().shape,
            Shape::Unit
        );
    }

    #[test]
    fn wrong_type_names_file_line_column_and_path() {
        let err = load("cameras:\n  - fx: 1\n    fy: hello\nshape: unit\n").unwrap_err();
        assert_eq!(
            err.to_string().lines().next().unwrap().split(": ").next(),
            Some("e.yaml:3:9")
        );
        assert_eq!(err.path, "cameras[0].fy");
        assert!(
            err.message.contains("invalid type: string \"hello\""),
            "{err}"
        );
    }

    #[test]
    fn unknown_key_points_at_the_key_with_a_suggestion() {
        let err = load("cameras:\n  - fx: 1\n    fyy: 2\nshape: unit\n").unwrap_err();
        let origin = err.origin.clone().unwrap();
        assert_eq!((origin.line, origin.column), (3, 5));
        assert_eq!(err.path, "cameras[0].fyy");
        assert_eq!(err.note.as_deref(), Some("did you mean `fy`?"));
    }

    #[test]
    fn missing_key_points_at_the_mapping() {
        let err = load("cameras:\n  - fx: 1\nshape: unit\n").unwrap_err();
        assert!(err.message.contains("missing field `fy`"), "{err}");
        assert_eq!(err.path, "cameras[0]");
        assert_eq!(err.origin.unwrap().line, 2);
    }

    #[test]
    fn unknown_variant_gets_a_suggestion() {
        let err = load("cameras: []\nshape: {bx: {size: [1, 2, 3]}}\n").unwrap_err();
        assert_eq!(err.note.as_deref(), Some("did you mean `box`?"), "{err}");
        assert_eq!(err.origin.unwrap().line, 2);
    }

    #[test]
    fn a_number_not_finite_or_beyond_any_setting_is_refused_at_its_value() {
        // The YAML parser refuses `.nan` and `.inf` itself; a tree rewritten after it may not.
        assert!(bounded(f64::NAN).unwrap_err().message.contains("found NaN"));
        assert!(bounded(f64::NEG_INFINITY).is_err());
        for (text, want) in [
            ("1e308", "1e308 is out of range"),
            ("-2000000", "-2e6 is out of range"),
        ] {
            let err = load(&format!(
                "cameras: []\nshape: {{box: {{size: [1, {text}, 3]}}}}\n"
            ))
            .unwrap_err();
            assert!(err.message.contains(want), "{text}: {err}");
            assert_eq!(err.path, "shape.box.size[1]", "{text}");
            let origin = err.origin.unwrap();
            assert_eq!((origin.line, origin.column), (2, 25), "{text}");
        }
        assert!(load("cameras: []\nshape: {box: {size: [1, 1e6, -3]}}\n").is_ok());
    }
}
