//! `poses FILE [--part NAME]`: each part's stable resting poses on the table, most probable
//! first, and how many of its pick grasps the label stage finds valid in each: what to set a
//! part's `pick.resting` to when its most probable pose admits no grasp for the task.
//!
//! Each pose is the experiment with that part's `pick.resting` set to `{stable: N}`, built up
//! to its label stage by the engine: cached like any run, and a pose then chosen reuses it.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context as _, Result, bail};
use clap::Args;

use super::Global;
use crate::engine::{self, Output as _};
use crate::scene::stable_poses;
use crate::spec::{self, Override};
use crate::stages::{AssemblyPipeline, Experiment, LabelOutput, PartSpec};

#[derive(Args, Debug)]
pub struct PosesArgs {
    file: std::path::PathBuf,
    /// Only this part of an assembly (its name in the assembly order)
    #[arg(long)]
    part: Option<String>,
    /// At most this many poses per part, the most probable first
    #[arg(long, default_value_t = 4)]
    max: usize,
}

/// A part of the experiment: its name, its step's part of the labels (`@block`; none for a
/// single part), its model, and the key its resting pose is set at.
struct PosedPart {
    name: String,
    step: String,
    part: PartSpec,
    resting_key: String,
}

fn parts(file: &Path, e: &Experiment) -> Result<Vec<PosedPart>> {
    let Some(assembly) = &e.assembly else {
        let part = e
            .part
            .clone()
            .context("the experiment has no part (`part`, or an `assembly`)")?;
        return Ok(vec![PosedPart {
            name: crate::load::labels_stem(file, None),
            step: String::new(),
            part,
            resting_key: "pick.resting".to_string(),
        }]);
    };
    let steps = assembly
        .steps()
        .map_err(|e| anyhow::Error::new(e.within("assembly")))?;
    Ok(steps
        .into_iter()
        .enumerate()
        .map(|(i, step)| PosedPart {
            step: format!("@{}", step.name),
            resting_key: match &assembly.export {
                Some(_) => format!("assembly.export.parts.{}.pick.resting", step.name),
                None => format!("assembly.parts[{i}].pick.resting"),
            },
            name: step.name,
            part: step.part,
        })
        .collect())
}

pub(super) fn poses(global: &Global, args: &PosesArgs) -> Result<ExitCode> {
    let file = args.file.as_path();
    let mut variants = spec::load::<Experiment>(file, &global.sets)?;
    if variants.len() != 1 {
        bail!(
            "{}: a sweep of {} variants; `poses` lists one experiment's parts (set the swept \
             keys with --set)",
            file.display(),
            variants.len()
        );
    }
    let e = variants.remove(0).experiment;
    let mut parts = parts(file, &e)?;
    if let Some(name) = &args.part {
        let names: Vec<String> = parts.iter().map(|p| p.name.clone()).collect();
        parts.retain(|p| &p.name == name);
        if parts.is_empty() {
            bail!(
                "no part `{name}`; the experiment's are: {}",
                names.join(", ")
            );
        }
    }
    let store = engine::Store::open(&global.cache)?;
    for p in &parts {
        let solid = p
            .part
            .solid()
            .with_context(|| format!("part `{}`", p.name))?;
        let poses = stable_poses(solid.hull_points(), solid.mass_properties().com)?;
        println!(
            "{}: {} stable poses, the {} most probable below",
            p.name,
            poses.len(),
            poses.len().min(args.max)
        );
        println!("  pose  probability  face down (object frame)  pick grasps valid");
        for (i, pose) in poses.iter().take(args.max).enumerate() {
            let n = pose.normal_object;
            let valid = valid_grasps(global, &store, file, p, i)?;
            println!(
                "  {i:<4}  {:<11.3}  [{:5.2}, {:5.2}, {:5.2}]       {valid}",
                pose.probability, n.x, n.y, n.z
            );
        }
        println!("  set one with `{}: {{stable: N}}`", p.resting_key);
    }
    Ok(ExitCode::SUCCESS)
}

/// The part in stable pose `index`, built to its label stage: "8 of 21", or why none. Built
/// as the variant that its `--set` makes, so that it never stands for the file's own build.
fn valid_grasps(
    global: &Global,
    store: &engine::Store,
    file: &Path,
    p: &PosedPart,
    index: usize,
) -> Result<String> {
    let mut written = global.set_args.clone();
    written.push(format!("{}={{stable: {index}}}", p.resting_key));
    let sets: Vec<Override> = spec::parse_sets(&written)?;
    let variation = crate::load::variation_name(None, &written)?;
    let stem = crate::load::labels_stem(file, variation.as_deref());
    let target = format!("{stem}{}/label", p.step);
    let files = engine::FileHasher::open(store.file_memo_path());
    let loaded =
        crate::load::load_variation(&AssemblyPipeline, file, &sets, variation.as_deref(), &files)?;
    files.save()?;
    let dag = loaded.dag.select(std::slice::from_ref(&target))?;
    let opts = engine::Options {
        jobs: super::cores(),
        keep_going: false,
        order: Default::default(),
    };
    let report = engine::scheduler::run(&dag, store, &opts, &engine::Quiet);
    let i = dag
        .by_label(&target)
        .with_context(|| format!("no stage {target}"))?;
    // The sample stage when it keeps no grasp, else the label stage when none is valid.
    let failed = report
        .outcomes
        .iter()
        .enumerate()
        .find_map(|(j, o)| match o {
            engine::scheduler::Outcome::Failed { error, .. } => Some((j, error)),
            _ => None,
        });
    if let Some((j, error)) = failed {
        let stage = dag.task(petgraph::graph::NodeIndex::new(j)).stage.kind();
        // The error's first sentence: what failed and how often; its remedies are the ones
        // this command answers.
        let first = error.lines().next().unwrap_or_default();
        let first = first.split(". ").next().unwrap_or(first);
        return Ok(format!("none ({stage}: {first})"));
    }
    let labels = LabelOutput::at(&store.out_dir(&dag.task(i).key)).labels()?;
    Ok(format!(
        "{} of {}",
        labels.valid.len(),
        labels.valid.len() + labels.invalid.len()
    ))
}
