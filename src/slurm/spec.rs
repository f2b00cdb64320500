//! `executor:` in an experiment: the Slurm settings, and the memory and time each stage kind
//! asks of `sbatch`, checked against the partition.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};

use super::cluster::{self, Partition};
use crate::engine::stage::{ALL_THREADS, Reservation};
use crate::spec::Invalid;

/// The key of `executor.resources` that holds for every kind without its own.
const DEFAULT_RESOURCES: &str = "default";

/// `executor:` in an experiment: how its stages are submitted to Slurm.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SlurmSpec {
    #[serde(default)]
    pub partition: Option<String>,
    #[serde(default)]
    pub account: Option<String>,
    /// Further `sbatch` options as written, such as `--qos=short` or `--gres=gpu:1`.
    #[serde(default)]
    pub sbatch: Vec<String>,
    /// CPUs for a stage that uses all it is given (libtorch, render, the corpus); a stage
    /// that declares fewer threads asks for those.
    #[serde(default = "default_cpus")]
    pub cpus: usize,
    /// `mem` and `time` by stage kind (`finetune`, `policy`, ...) or `default`, over what
    /// each stage reserves (the learning stages a day and 8 GB, the policy and the corpus 2
    /// hours and 4 GB, the rest an hour and 2 GB).
    #[serde(default)]
    pub resources: BTreeMap<String, Resources>,
    /// Seconds between two `squeue` calls.
    #[serde(default = "default_poll")]
    pub poll_seconds: f64,
    /// Submit the stage instances of one kind that become ready together and ask for the same
    /// CPUs, memory and time as one job array (`sbatch --array`): one call for a sweep's wave
    /// instead of one per instance.
    #[serde(default)]
    pub arrays: bool,
}

fn default_cpus() -> usize {
    4
}
fn default_poll() -> f64 {
    2.0
}

impl Default for SlurmSpec {
    fn default() -> Self {
        SlurmSpec {
            partition: None,
            account: None,
            sbatch: Vec::new(),
            cpus: default_cpus(),
            resources: BTreeMap::new(),
            poll_seconds: default_poll(),
            arrays: false,
        }
    }
}

/// A job's memory (`sbatch --mem`, such as `4G`) and time limit (`--time`, such as `2:00:00`).
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Resources {
    #[serde(default)]
    pub mem: Option<String>,
    #[serde(default)]
    pub time: Option<String>,
}

impl SlurmSpec {
    pub fn validate(&self) -> Result<()> {
        if self.cpus == 0 {
            bail!("executor.cpus: a job needs at least one CPU");
        }
        if !(self.poll_seconds.is_finite() && self.poll_seconds > 0.0) {
            bail!(
                "executor.poll_seconds: {} is not a positive number of seconds",
                self.poll_seconds
            );
        }
        Ok(())
    }

    /// Refuses a resource set for a stage kind that `kinds` (the pipeline's) does not have: a
    /// misspelt kind would leave its jobs at the default silently.
    pub fn check_kinds(&self, kinds: &[&str]) -> Result<(), Invalid> {
        if kinds.is_empty() {
            return Ok(());
        }
        for name in self.resources.keys() {
            if name == DEFAULT_RESOURCES || kinds.contains(&name.as_str()) {
                continue;
            }
            let hint = match crate::spec::did_you_mean(name, kinds.iter().copied()) {
                Some(k) => format!(" (did you mean `{k}`?)"),
                None => String::new(),
            };
            return Err(Invalid::new(
                format!("executor.resources.{name}"),
                format!(
                    "no stage kind is called `{name}`{hint}; the kinds: {}, or \
                     `{DEFAULT_RESOURCES}` for every kind",
                    kinds.join(", ")
                ),
            ));
        }
        Ok(())
    }

    /// The CPUs a stage kind's job asks for, given the threads the stage declares: at most
    /// `executor.cpus` and what the partition's largest node has. A stage given fewer CPUs
    /// than its numerics' threads runs them all the same (its bytes depend on its key), slower.
    pub fn cpus_for(&self, threads: usize, partition: Option<&Partition>) -> usize {
        let most = self
            .cpus
            .min(partition.map_or(usize::MAX, |p| p.cpus.max(1)));
        if threads == ALL_THREADS {
            most
        } else {
            threads.clamp(1, most)
        }
    }

    /// The experiment's own `mem` and `time` that no node of `partition` can give: refused
    /// before anything is submitted, since such a job would wait for ever.
    pub fn check_against(&self, partition: &Partition) -> Result<()> {
        for (kind, r) in &self.resources {
            if let Some(mem) = &r.mem {
                let mb = cluster::memory_mb(mem).with_context(|| {
                    format!(
                        "executor.resources.{kind}.mem: `{mem}` is not a size such as 4G or 500M"
                    )
                })?;
                if mb > partition.memory_mb {
                    bail!(
                        "executor.resources.{kind}.mem: {mem}, but the largest node of partition \
                         `{}` has {} MB; ask for at most that",
                        partition.name,
                        partition.memory_mb
                    );
                }
            }
            if let Some(time) = &r.time {
                let s = cluster::time_s(time).with_context(|| {
                    format!(
                        "executor.resources.{kind}.time: `{time}` is not a time such as 2:00:00"
                    )
                })?;
                if let Some(limit) = partition.time_limit_s.filter(|&l| s > l) {
                    bail!(
                        "executor.resources.{kind}.time: {time}, but partition `{}` allows {}; ask \
                         for at most that",
                        partition.name,
                        sbatch_time(limit)
                    );
                }
            }
        }
        Ok(())
    }

    /// `mem` and `time` for a stage: the experiment's for its kind, else its `default`, else
    /// what the stage reserves, at most what the partition has (the experiment's own values
    /// are checked against it when the run starts: `Slurm::new`).
    pub fn resources_for(
        &self,
        kind: &str,
        reserved: Reservation,
        partition: Option<&Partition>,
    ) -> (String, String) {
        let reserved = match partition {
            Some(p) => Reservation {
                memory_mb: reserved.memory_mb.min(p.memory_mb),
                time_limit_s: reserved
                    .time_limit_s
                    .min(p.time_limit_s.unwrap_or(u64::MAX)),
            },
            None => reserved,
        };
        let pick = |f: fn(&Resources) -> &Option<String>, reserved: String| {
            [
                self.resources.get(kind),
                self.resources.get(DEFAULT_RESOURCES),
            ]
            .into_iter()
            .flatten()
            .find_map(|r| f(r).clone())
            .unwrap_or(reserved)
        };
        (
            pick(|r| &r.mem, sbatch_memory(reserved.memory_mb)),
            pick(|r| &r.time, sbatch_time(reserved.time_limit_s)),
        )
    }
}

/// Megabytes as `sbatch --mem` reads them: `8G`, or `1500M`.
fn sbatch_memory(mb: u64) -> String {
    if mb.is_multiple_of(1024) {
        format!("{}G", mb / 1024)
    } else {
        format!("{mb}M")
    }
}

/// Seconds as `sbatch --time` reads them: `hours:minutes:seconds`.
pub(super) fn sbatch_time(s: u64) -> String {
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resource_for_a_kind_that_does_not_exist_is_refused_with_the_nearest() {
        let mut spec = SlurmSpec::default();
        let kinds = ["sample", "finetune", "policy"];
        spec.resources
            .insert("default".into(), Resources::default());
        spec.resources
            .insert("finetune".into(), Resources::default());
        assert!(spec.check_kinds(&kinds).is_ok());
        spec.resources
            .insert("finetun".into(), Resources::default());
        let err = spec.check_kinds(&kinds).unwrap_err().to_string();
        assert!(
            err.starts_with("executor.resources.finetun: no stage kind is called `finetun` (did you mean `finetune`?)"),
            "{err}"
        );
        assert!(
            spec.check_kinds(&[]).is_ok(),
            "a pipeline that names no kinds"
        );
    }

    #[test]
    fn resources_come_from_the_kind_then_the_default_then_the_stage() {
        let mut spec = SlurmSpec::default();
        let learning = Reservation {
            memory_mb: 8192,
            time_limit_s: 24 * 3600,
        };
        let small = Reservation {
            memory_mb: 1500,
            time_limit_s: 90,
        };
        assert_eq!(
            spec.resources_for("finetune", learning, None),
            ("8G".into(), "24:00:00".into())
        );
        assert_eq!(
            spec.resources_for("sample", small, None),
            ("1500M".into(), "0:01:30".into())
        );
        // What a stage reserves is capped to the partition; the experiment's own values were
        // checked against it.
        let node = Partition {
            name: "debug".into(),
            cpus: 2,
            memory_mb: 7900,
            time_limit_s: Some(4 * 3600),
        };
        assert_eq!(
            spec.resources_for("finetune", learning, Some(&node)),
            ("7900M".into(), "4:00:00".into())
        );
        assert_eq!(spec.cpus_for(ALL_THREADS, Some(&node)), 2);
        assert_eq!(spec.cpus_for(1, Some(&node)), 1);
        spec.resources.insert(
            "default".into(),
            Resources {
                mem: Some("1G".into()),
                time: None,
            },
        );
        spec.resources.insert(
            "finetune".into(),
            Resources {
                mem: None,
                time: Some("4:00:00".into()),
            },
        );
        assert_eq!(
            spec.resources_for("finetune", learning, None),
            ("1G".into(), "4:00:00".into())
        );
        assert_eq!(
            spec.resources_for("sample", Reservation::default(), None),
            ("1G".into(), "1:00:00".into())
        );
        assert_eq!(spec.cpus_for(ALL_THREADS, None), 4);
        assert_eq!(spec.cpus_for(1, None), 1);
        assert_eq!(spec.cpus_for(16, None), 4);
        assert!(spec.check_against(&node).is_ok());
        spec.resources.get_mut("finetune").unwrap().time = Some("1-00:00:00".into());
        let err = spec.check_against(&node).unwrap_err().to_string();
        assert!(
            err.starts_with(
                "executor.resources.finetune.time: 1-00:00:00, but partition `debug` allows 4:00:00"
            ),
            "{err}"
        );
        spec.resources.get_mut("default").unwrap().mem = Some("64G".into());
        let err = spec.check_against(&node).unwrap_err().to_string();
        assert!(
            err.contains("largest node of partition `debug` has 7900 MB"),
            "{err}"
        );
    }
}
