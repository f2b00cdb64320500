//! The files of output folders: a typed JSON record per file, read and written with errors that
//! name the file and what it should have been, and the dataset folder that the dataset kinds
//! (build, corpus) share. Each stage kind's output type (`SampleOutput`, `RenderOutput`,
//! `TrainedOutput`, ...) is built from these and lives with the code that writes it, the only
//! code that spells its file names.

use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::dataset::dexnet;

/// `path` as a `T`; `what` says what the file should be ("a frames file of the render stage").
pub fn read_json<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("{} is not {what}", path.display()))
}

/// `value` as pretty JSON at `path`.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    std::fs::write(path, serde_json::to_vec_pretty(value)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// One JSON file of an output folder, holding a `T`.
pub struct Record<T> {
    name: &'static str,
    /// What the file is, for errors: "a grasps file of the sample stage".
    what: &'static str,
    of: PhantomData<fn() -> T>,
}

impl<T: Serialize + DeserializeOwned> Record<T> {
    pub const fn new(name: &'static str, what: &'static str) -> Self {
        Record {
            name,
            what,
            of: PhantomData,
        }
    }

    /// The name a stage declares among its outputs.
    pub fn declared(&self) -> String {
        self.name.to_string()
    }

    pub fn read(&self, dir: &Path) -> Result<T> {
        read_json(&dir.join(self.name), self.what)
    }

    pub fn write(&self, dir: &Path, value: &T) -> Result<()> {
        write_json(&dir.join(self.name), value)
    }
}

/// The Dex-Net dataset folder in the output of a dataset kind; finetune and pretrain read it
/// without knowing which kind made it.
pub struct DatasetFolder;

impl DatasetFolder {
    const DIR: &'static str = "dataset";

    pub fn at(out: &Path) -> PathBuf {
        out.join(Self::DIR)
    }

    /// The file a dataset kind declares for it (the rest depends on the data).
    pub fn declared() -> String {
        format!("{}/{}", Self::DIR, dexnet::CONFIG_FILE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_reads_what_it_wrote_and_names_the_file_when_it_cannot() {
        let dir = std::env::temp_dir().join(format!("orchestrate-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let record = Record::<Vec<u32>>::new("numbers.json", "a list of numbers");
        record.write(&dir, &vec![1, 2, 3]).unwrap();
        assert_eq!(record.read(&dir).unwrap(), vec![1, 2, 3]);
        std::fs::write(dir.join("numbers.json"), b"{").unwrap();
        let err = format!("{:#}", record.read(&dir).unwrap_err());
        assert!(
            err.contains("numbers.json is not a list of numbers"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
