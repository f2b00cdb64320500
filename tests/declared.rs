//! `#[derive(Declared)]`: what a stage's key covers and what it reads, read off the struct that
//! runs. Every attribute as the shipped stages use it, on structs of this test crate: the
//! derive's code names the engine `::orchestrate`, so a stage of another crate derives it as the
//! shipped ones do.

use std::path::PathBuf;

use orchestrate::engine::{Declared, Input, Inputs, Output, Source, Upstream};
use serde_json::json;

struct Folder;

impl Output for Folder {
    fn at(_: &std::path::Path) -> Self {
        Folder
    }
}

fn upstream(role: &str) -> Upstream<Folder> {
    Upstream::of_variant(role, "probe", role)
}

/// A file that a nested declaration and its stage both read.
#[derive(Clone)]
struct Mesh(PathBuf);

impl Inputs for Mesh {
    fn push_inputs(&self, inputs: &mut Vec<Input>) {
        inputs.push(Input::file("mesh", self.0.clone()));
    }
}

#[derive(Declared)]
struct Check {
    tolerance_mm: f64,
    #[key(input)]
    mesh: Mesh,
}

#[derive(serde::Serialize)]
struct Recipe {
    epochs: usize,
    device: &'static str,
}

/// The recipe without where it runs.
fn recipe_key(r: &Recipe) -> serde_json::Value {
    json!({ "epochs": r.epochs })
}

fn millimetres(m: &f64) -> f64 {
    (m * 1000.0).round()
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

fn roles(builds: &[Upstream<Folder>]) -> Vec<&str> {
    builds.iter().map(Upstream::role).collect()
}

#[derive(Declared)]
struct Probe {
    seed: u64,
    #[key(rename = "depth_mm", with = millimetres)]
    depth_m: f64,
    #[key(absent_if = is_zero)]
    replicate: u64,
    /// An estimate's hint: neither parameter nor input.
    #[key(skip)]
    #[allow(dead_code)]
    expected_s: f64,
    #[key(input)]
    frames: Upstream<Folder>,
    #[key(input)]
    resume: Option<Upstream<Folder>>,
    #[key(input, rename = "order", with = roles)]
    builds: Vec<Upstream<Folder>>,
    #[key(nested, absent_if = Option::is_none)]
    check: Option<Check>,
    #[key(flatten, with = recipe_key)]
    recipe: Recipe,
    /// The mesh `check` reads too.
    #[key(input)]
    part: Mesh,
}

fn probe() -> Probe {
    Probe {
        seed: 7,
        depth_m: 0.0025,
        replicate: 2,
        expected_s: 3.0,
        frames: upstream("frames"),
        resume: Some(upstream("resume")),
        builds: vec![upstream("peg"), upstream("collar")],
        check: Some(Check {
            tolerance_mm: 5.0,
            mesh: Mesh("part.stl".into()),
        }),
        recipe: Recipe {
            epochs: 60,
            device: "cuda",
        },
        part: Mesh("part.stl".into()),
    }
}

fn roles_of(inputs: &[Input]) -> Vec<&str> {
    inputs.iter().map(|i| i.role.as_str()).collect()
}

#[test]
fn every_field_is_a_parameter_under_its_name_unless_its_attribute_says_otherwise() {
    let p = probe();
    assert_eq!(p.recipe.device, "cuda");
    assert_eq!(
        p.params(),
        json!({
            "seed": 7,
            "depth_mm": 3.0,
            "replicate": 2,
            "order": ["peg", "collar"],
            "check": {"tolerance_mm": 5.0},
            "epochs": 60,
        })
    );
}

#[test]
fn a_field_absent_as_it_was_before_it_existed_leaves_the_key_as_it_was() {
    let p = Probe {
        replicate: 0,
        check: None,
        ..probe()
    };
    assert_eq!(
        p.params(),
        json!({"seed": 7, "depth_mm": 3.0, "order": ["peg", "collar"], "epochs": 60})
    );
}

#[test]
fn upstream_fields_are_the_inputs_and_an_input_named_twice_is_one() {
    let inputs = probe().inputs();
    assert_eq!(
        roles_of(&inputs),
        ["frames", "resume", "peg", "collar", "mesh"]
    );
    assert_eq!(inputs[4].source, Source::File("part.stl".into()));
    let without = Probe {
        resume: None,
        check: None,
        ..probe()
    };
    assert_eq!(
        roles_of(&without.inputs()),
        ["frames", "peg", "collar", "mesh"]
    );
}

#[test]
fn a_stage_with_no_parameter_is_keyed_by_null() {
    #[derive(Declared)]
    struct Compare {
        #[key(input)]
        in_scene: Upstream<Folder>,
        #[key(input)]
        alone: Upstream<Folder>,
    }
    let c = Compare {
        in_scene: upstream("in_scene"),
        alone: upstream("alone"),
    };
    assert_eq!(c.params(), serde_json::Value::Null);
    assert_eq!(roles_of(&c.inputs()), ["in_scene", "alone"]);
}
