//! A reference of every key an experiment file may hold, generated from the schema types'
//! JSON Schema (`schemars`): the key's path, its type, its default and the doc comment of the
//! field that reads it. `orchestrate schema` prints it; `docs/schema.md` is its output, kept in
//! sync by a test.

use serde_json::{Map, Value};

/// One key of the reference.
struct Row {
    path: String,
    kind: String,
    default: String,
    meaning: String,
}

/// The reference of `T` as a Markdown table, one row per key, keys in alphabetical order within
/// each section.
pub fn reference<T: schemars::JsonSchema>() -> String {
    let schema = serde_json::to_value(schemars::schema_for!(T)).expect("a schema is JSON");
    let defs = schema
        .get("$defs")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    let mut rows = Vec::new();
    walk(&schema, &defs, "", &mut rows, 0);
    let mut out = String::from("| key | type | default | meaning |\n|---|---|---|---|\n");
    for r in rows {
        out.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            r.path,
            r.kind,
            r.default,
            r.meaning.replace('\n', " ").replace('|', "\\|")
        ));
    }
    out
}

/// Types nest a few levels deep; deeper is a cycle.
const MAX_DEPTH: usize = 12;

fn resolve<'a>(schema: &'a Value, defs: &'a Map<String, Value>) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => defs
            .get(r.trim_start_matches("#/$defs/"))
            .map(|d| resolve(d, defs))
            .unwrap_or(schema),
        None => schema,
    }
}

/// The schema without `null` among its alternatives (an `Option` field), or itself.
fn non_null<'a>(schema: &'a Value, defs: &'a Map<String, Value>) -> &'a Value {
    let schema = resolve(schema, defs);
    if let Some(any) = schema.get("anyOf").and_then(Value::as_array) {
        let rest: Vec<&Value> = any
            .iter()
            .filter(|s| s.get("type").and_then(Value::as_str) != Some("null"))
            .collect();
        if rest.len() == 1 {
            return resolve(rest[0], defs);
        }
    }
    if let Some(types) = schema.get("type").and_then(Value::as_array)
        && types.iter().any(|t| t == "null")
        && types.len() == 2
    {
        return schema;
    }
    schema
}

fn description(field: &Value, target: &Value) -> String {
    field
        .get("description")
        .or_else(|| target.get("description"))
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_string()
}

/// An enum's alternative: its name, the schema of its content (none for a bare name) and the
/// variant's doc comment.
type Alternative<'a> = (String, Option<&'a Value>, Option<&'a str>);

fn alternatives<'a>(schema: &'a Value, defs: &'a Map<String, Value>) -> Vec<Alternative<'a>> {
    let mut out = Vec::new();
    let arms = schema
        .get("oneOf")
        .or_else(|| schema.get("anyOf"))
        .and_then(Value::as_array);
    let names = |list: &'a Value, doc: Option<&'a str>| -> Vec<Alternative<'a>> {
        list.as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
            .map(|n| (n.to_string(), None, doc))
            .collect()
    };
    for arm in arms.into_iter().flatten() {
        let arm = resolve(arm, defs);
        let doc = arm.get("description").and_then(Value::as_str);
        if let Some(list) = arm.get("enum") {
            out.extend(names(list, doc));
        } else if let Some(name) = arm.get("const").and_then(Value::as_str) {
            out.push((name.to_string(), None, doc));
        } else if let Some(props) = arm.get("properties").and_then(Value::as_object)
            && props.len() == 1
        {
            let (name, content) = props.iter().next().expect("one property");
            out.push((name.clone(), Some(content), doc));
        }
    }
    if let Some(list) = schema.get("enum") {
        out.extend(names(list, None));
    }
    out
}

fn kind(schema: &Value, defs: &Map<String, Value>) -> String {
    let schema = non_null(schema, defs);
    let alts = alternatives(schema, defs);
    if !alts.is_empty() {
        let names: Vec<String> = alts
            .iter()
            .map(|(n, c, _)| {
                if c.is_some() {
                    format!("`{n}: ...`")
                } else {
                    format!("`{n}`")
                }
            })
            .collect();
        return format!("one of {}", names.join(", "));
    }
    let ty = match schema.get("type") {
        Some(Value::String(t)) => t.clone(),
        Some(Value::Array(ts)) => ts
            .iter()
            .filter_map(Value::as_str)
            .filter(|t| *t != "null")
            .collect::<Vec<_>>()
            .join(" or "),
        _ => return "any".to_string(),
    };
    match ty.as_str() {
        "array" => {
            let item = schema
                .get("items")
                .map(|i| kind(i, defs))
                .unwrap_or_else(|| "any".into());
            match (schema.get("minItems"), schema.get("maxItems")) {
                (Some(a), Some(b)) if a == b => format!("{a} x {item}"),
                _ => format!("list of {item}"),
            }
        }
        "object" if schema.get("properties").is_none() => {
            match schema.get("additionalProperties") {
                Some(v) if v.is_object() => format!("map of names to {}", kind(v, defs)),
                _ => "mapping".to_string(),
            }
        }
        "object" => "mapping".to_string(),
        other => other.to_string(),
    }
}

fn walk(schema: &Value, defs: &Map<String, Value>, path: &str, rows: &mut Vec<Row>, depth: usize) {
    if depth > MAX_DEPTH {
        return;
    }
    let schema = non_null(schema, defs);
    if let Some(props) = schema.get("properties").and_then(Value::as_object) {
        let required: Vec<&str> = schema
            .get("required")
            .and_then(Value::as_array)
            .map(|r| r.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        for (name, field) in props {
            let child = if path.is_empty() {
                name.clone()
            } else {
                format!("{path}.{name}")
            };
            let target = non_null(field, defs);
            let default = match field.get("default") {
                Some(Value::Null) => "none".to_string(),
                // A section's default is its keys' defaults, listed below it.
                Some(Value::Object(_)) => "its keys'".to_string(),
                Some(v) => format!("`{}`", v),
                None if required.contains(&name.as_str()) => "required".to_string(),
                None => "none".to_string(),
            };
            rows.push(Row {
                path: child.clone(),
                kind: kind(field, defs),
                default,
                meaning: description(field, target),
            });
            descend(target, defs, &child, rows, depth);
        }
    }
}

/// Into what a key holds: a mapping's keys, an enum's alternatives, a list's items.
fn descend(
    schema: &Value,
    defs: &Map<String, Value>,
    path: &str,
    rows: &mut Vec<Row>,
    depth: usize,
) {
    let alts = alternatives(schema, defs);
    if !alts.is_empty() {
        for (name, content, doc) in alts {
            let Some(content) = content else { continue };
            let child = format!("{path}.{name}");
            let target = non_null(content, defs);
            rows.push(Row {
                path: child.clone(),
                kind: kind(content, defs),
                default: String::new(),
                meaning: doc.map_or_else(|| description(content, target), str::to_string),
            });
            descend(target, defs, &child, rows, depth + 1);
        }
        return;
    }
    match schema.get("type").and_then(Value::as_str) {
        Some("array") => {
            if let Some(items) = schema.get("items") {
                let items = non_null(items, defs);
                if items.get("properties").is_some() || !alternatives(items, defs).is_empty() {
                    descend(items, defs, &format!("{path}[]"), rows, depth + 1);
                }
            }
        }
        Some("object") => {
            if let Some(values) = schema.get("additionalProperties").filter(|v| v.is_object()) {
                descend(
                    non_null(values, defs),
                    defs,
                    &format!("{path}.NAME"),
                    rows,
                    depth + 1,
                );
            }
            walk(schema, defs, path, rows, depth + 1);
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    use super::*;

    #[derive(Deserialize, schemars::JsonSchema)]
    #[serde(rename_all = "snake_case", deny_unknown_fields)]
    #[allow(dead_code)] // Only its schema is read.
    enum Shape {
        /// Edge lengths (m).
        Box {
            size: [f64; 3],
        },
        Point,
    }

    #[derive(Deserialize, schemars::JsonSchema)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Exp {
        /// The seed of every random choice.
        seed: u64,
        /// How many frames.
        #[serde(default = "twenty")]
        frames: u32,
        shapes: Vec<Shape>,
    }

    fn twenty() -> u32 {
        20
    }

    #[test]
    fn every_key_gets_its_type_default_and_meaning() {
        let text = reference::<Exp>();
        assert!(
            text.contains("| `seed` | integer | required | The seed of every random choice. |"),
            "{text}"
        );
        assert!(
            text.contains("| `frames` | integer | `20` | How many frames. |"),
            "{text}"
        );
        assert!(
            text.contains("| `shapes` | list of one of `point`, `box: ...` | required |"),
            "{text}"
        );
        assert!(
            text.contains("| `shapes[].box.size` | 3 x number |"),
            "{text}"
        );
    }
}
