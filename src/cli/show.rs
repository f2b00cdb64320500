//! `show KEY|LABEL`: what an artifact's stage found, its manifest, and where its files are.

use anyhow::{Context as _, Result};

use super::Global;
use crate::engine::trace::FailureTrace;
use crate::engine::{Pipeline, Store};

/// How much of a failed build's log `show` prints.
const LOG_TAIL_LINES: usize = 20;

/// A failed build: its error, and the end of its log where the staging folder still holds it.
fn print_failure(f: &FailureTrace) {
    println!("{} FAILED (key {})\n  {}", f.label, f.key.hex(), f.error);
    match std::fs::read_to_string(&f.log) {
        Ok(log) => {
            let lines: Vec<&str> = log.lines().collect();
            let tail = &lines[lines.len().saturating_sub(LOG_TAIL_LINES)..];
            println!(
                "log:      {} (its last {} lines)",
                f.log.display(),
                tail.len()
            );
            for line in tail {
                println!("  | {line}");
            }
        }
        Err(_) => println!(
            "log:      {} is gone (the key was rebuilt since, or `gc` removed it)",
            f.log.display()
        ),
    }
}

pub(super) fn show<P: Pipeline>(pipeline: &P, global: &Global, key: &str) -> Result<()> {
    let store = Store::open(&global.cache)?;
    let key = if key.chars().all(|c| c.is_ascii_hexdigit()) {
        store.resolve_prefix(key)?
    } else {
        let label = match &global.variation {
            Some(v) => crate::load::label_in_variation(key, v),
            None => key.to_string(),
        };
        let key = label.as_str();
        match crate::load::variation_of(key) {
            Some(v) => {
                println!("`{key}`: the variant `{v}` (a run with `--set`; `runs` lists them)")
            }
            None => println!(
                "`{key}`: the experiment file's own settings (a run with `--set` builds under \
                 its own labels: give its `--set`s or `--name`, or `runs` to list them)"
            ),
        }
        let failed = store.last_failure(key);
        if let Some(f) = &failed {
            print_failure(f);
        }
        match (store.last_key(key), failed) {
            (Some(built), Some(_)) => {
                println!("\nthe last build of `{key}` that succeeded, under another key:\n");
                built
            }
            (Some(built), None) => built,
            (None, Some(_)) => return Ok(()),
            (None, None) => anyhow::bail!(
                "no artifact was built for `{key}` in {} (give a stage instance's label as \
                 `plan` prints it, or a key)",
                store.root().display()
            ),
        }
    };
    let manifest = store.manifest(&key)?;
    println!(
        "{} ({} v{}), built in {:.1} s",
        manifest.labels.join(", "),
        manifest.stage,
        manifest.version,
        manifest.seconds
    );
    let found = pipeline
        .findings(&manifest.stage, &store.out_dir(&key))
        .with_context(|| format!("the outputs of {}", key.hex()))?;
    for line in &found {
        println!("  {line}");
    }
    println!("manifest: {}", serde_json::to_string_pretty(&manifest)?);
    println!("artifact: {}", store.artifact_dir(&key).display());
    println!("outputs:  {}", store.out_dir(&key).display());
    println!(
        "log:      {}",
        store.artifact_dir(&key).join(&manifest.log).display()
    );
    for recording in crate::recording::in_folder(&store.out_dir(&key))? {
        println!("recording: {} (open it in Foxglove)", recording.display());
    }
    Ok(())
}
