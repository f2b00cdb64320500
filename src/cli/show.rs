//! `show KEY|LABEL`: what an artifact's stage found, its manifest, and where its files are.

use anyhow::{Context as _, Result};

use super::Global;
use crate::engine::{Pipeline, Store};

pub(super) fn show<P: Pipeline>(pipeline: &P, global: &Global, key: &str) -> Result<()> {
    let store = Store::open(&global.cache)?;
    let key = if key.chars().all(|c| c.is_ascii_hexdigit()) {
        store.resolve_prefix(key)?
    } else {
        store.last_key(key).with_context(|| {
            format!(
                "no artifact was built for `{key}` in {} (give a stage instance's label as \
                 `plan` prints it, or a key)",
                store.root().display()
            )
        })?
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
