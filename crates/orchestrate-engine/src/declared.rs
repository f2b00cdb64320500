//! What a stage declares in its struct: the parameters its key covers and the inputs it
//! reads (`Declared`, derived by `#[derive(Declared)]`), and the field types that name inputs.

pub use serde_json::Value as Json;

use super::stage::{Input, Upstream};

/// What a stage declares in its struct: the parameters its key covers and the inputs it reads.
/// Derived, `#[derive(Declared)]` (crates/orchestrate-derive), from the struct that runs, so
/// that what is keyed is what runs and an upstream field is an input without a second list.
pub trait Declared {
    fn params(&self) -> Json;
    fn inputs(&self) -> Vec<Input>;
}

impl<T: Declared> Declared for Option<T> {
    /// `null` when absent (the field is then usually `absent_if = Option::is_none`).
    fn params(&self) -> Json {
        self.as_ref().map_or(Json::Null, T::params)
    }
    fn inputs(&self) -> Vec<Input> {
        self.as_ref().map(T::inputs).unwrap_or_default()
    }
}

/// A field's type that names inputs of the stage holding it (`#[key(input)]`).
pub trait Inputs {
    fn push_inputs(&self, inputs: &mut Vec<Input>);
}

impl<T> Inputs for Upstream<T> {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.push(self.input());
    }
}

impl<T: Inputs> Inputs for Option<T> {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        if let Some(t) = self {
            t.push_inputs(inputs);
        }
    }
}

impl<K, T: Inputs> Inputs for std::collections::BTreeMap<K, T> {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        for t in self.values() {
            t.push_inputs(inputs);
        }
    }
}

impl<T: Inputs> Inputs for Vec<T> {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        for t in self {
            t.push_inputs(inputs);
        }
    }
}

/// `inputs` with each input named once: two fields of a stage may name the same (role and
/// source) input, a third way to name a role is the DAG's error to report.
pub fn distinct(mut inputs: Vec<Input>) -> Vec<Input> {
    let mut seen = Vec::with_capacity(inputs.len());
    inputs.retain(|input| {
        let new = !seen.contains(input);
        if new {
            seen.push(input.clone());
        }
        new
    });
    inputs
}

/// The parameters a derived [`Declared`] collects: a JSON object, one entry per field.
#[derive(Default)]
pub struct Params(serde_json::Map<String, Json>);

impl Params {
    pub fn insert(&mut self, name: &str, value: &impl serde::Serialize) {
        let value = serde_json::to_value(value).expect("parameters are plain data");
        self.0.insert(name.to_string(), value);
    }

    /// `value`'s fields among the stage's own (`#[key(flatten)]`).
    pub fn flatten(&mut self, value: &impl serde::Serialize) {
        match serde_json::to_value(value).expect("parameters are plain data") {
            Json::Object(fields) => self.0.extend(fields),
            other => panic!("a flattened parameter is an object, not {other}"),
        }
    }

    pub fn into_json(self) -> Json {
        Json::Object(self.0)
    }
}
