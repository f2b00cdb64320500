//! Keys: the content address of a task's result.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value as Json;

/// A blake3 digest, shown as 64 hex digits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key(pub [u8; 32]);

impl Key {
    pub fn hex(&self) -> String {
        self.to_string()
    }

    /// The first 12 hex digits, enough to name a key to a person.
    pub fn short(&self) -> String {
        self.to_string()[..12].to_string()
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Key({})", self.short())
    }
}

impl FromStr for Key {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("`{s}` is not a key (64 hex digits)"));
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
        }
        Ok(Key(out))
    }
}

impl Serialize for Key {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Key {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// What a task's key is computed from. Everything the result depends on must be here, and
/// nothing else: a field too many reruns work needlessly, a field too few serves stale results.
pub struct KeyInputs<'a> {
    pub kind: &'a str,
    pub version: u32,
    pub params: &'a Json,
    /// Each input by its role, with the key of what fills it (a task's key or a file's hash).
    pub inputs: &'a [(String, Key)],
}

/// Bumped when the encoding below changes, so old caches are not misread.
const ENCODING: &str = "orchestrate/task-key/1";

pub fn task_key(k: &KeyInputs) -> Key {
    let mut h = blake3::Hasher::new();
    write_str(&mut h, ENCODING);
    write_str(&mut h, k.kind);
    h.update(&k.version.to_le_bytes());
    write_json(&mut h, k.params);
    h.update(&(k.inputs.len() as u64).to_le_bytes());
    let mut inputs: Vec<&(String, Key)> = k.inputs.iter().collect();
    inputs.sort_by(|a, b| a.0.cmp(&b.0));
    for (role, key) in inputs {
        write_str(&mut h, role);
        h.update(&key.0);
    }
    Key(*h.finalize().as_bytes())
}

/// The key of a file's contents.
pub fn content_key(bytes: &[u8]) -> Key {
    Key(*blake3::hash(bytes).as_bytes())
}

fn write_str(h: &mut blake3::Hasher, s: &str) {
    h.update(&(s.len() as u64).to_le_bytes());
    h.update(s.as_bytes());
}

/// A canonical, self-delimiting encoding of JSON: mapping keys sorted, every item tagged and
/// length-prefixed, so no two different values share an encoding whatever serde_json's map
/// ordering feature is.
fn write_json(h: &mut blake3::Hasher, v: &Json) {
    match v {
        Json::Null => {
            h.update(b"n");
        }
        Json::Bool(b) => {
            h.update(if *b { b"t" } else { b"f" });
        }
        Json::Number(n) => {
            h.update(b"#");
            write_str(h, &n.to_string());
        }
        Json::String(s) => {
            h.update(b"s");
            write_str(h, s);
        }
        Json::Array(items) => {
            h.update(b"[");
            h.update(&(items.len() as u64).to_le_bytes());
            for item in items {
                write_json(h, item);
            }
        }
        Json::Object(map) => {
            h.update(b"{");
            h.update(&(map.len() as u64).to_le_bytes());
            let mut entries: Vec<_> = map.iter().collect();
            entries.sort_by(|a, b| a.0.cmp(b.0));
            for (k, v) in entries {
                write_str(h, k);
                write_json(h, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn key(params: Json, inputs: &[(String, Key)]) -> Key {
        task_key(&KeyInputs {
            kind: "render",
            version: 1,
            params: &params,
            inputs,
        })
    }

    #[test]
    fn key_ignores_map_order_but_not_values() {
        assert_eq!(
            key(json!({"a": 1, "b": 2}), &[]),
            key(json!({"b": 2, "a": 1}), &[])
        );
        assert_ne!(key(json!({"a": 1}), &[]), key(json!({"a": 2}), &[]));
        assert_ne!(key(json!({"a": "1"}), &[]), key(json!({"a": 1}), &[]));
        assert_ne!(key(json!(["ab", "c"]), &[]), key(json!(["a", "bc"]), &[]));
    }

    #[test]
    fn key_covers_kind_version_and_input_roles() {
        let base = key(json!({}), &[]);
        let other_kind = task_key(&KeyInputs {
            kind: "build",
            version: 1,
            params: &json!({}),
            inputs: &[],
        });
        let other_version = task_key(&KeyInputs {
            kind: "render",
            version: 2,
            params: &json!({}),
            inputs: &[],
        });
        assert_ne!(base, other_kind);
        assert_ne!(base, other_version);
        let a = content_key(b"a");
        let b = content_key(b"b");
        let ab = key(json!({}), &[("x".into(), a), ("y".into(), b)]);
        assert_eq!(ab, key(json!({}), &[("y".into(), b), ("x".into(), a)]));
        assert_ne!(ab, key(json!({}), &[("x".into(), b), ("y".into(), a)]));
    }

    #[test]
    fn keys_are_stable_across_builds_and_machines() {
        // A cache must stay valid across recompiles; if this changes, bump ENCODING.
        let k = key(
            json!({"crop": 128, "cam": {"fx": 525.0}}),
            &[("mesh".into(), content_key(b"solid"))],
        );
        assert_eq!(k.to_string(), GOLDEN);
    }

    const GOLDEN: &str = "76cc7485c87f0dc54888f5a6e62b73ebe56699dbd483bdd120986a6fdcebc662";

    #[test]
    fn key_round_trips_through_text() {
        let k = content_key(b"hello");
        assert_eq!(k.to_string().parse::<Key>().unwrap(), k);
        assert!("xyz".parse::<Key>().is_err());
    }
}
