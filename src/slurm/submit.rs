//! Submitting a task's job: its size and command line, `sbatch` alone or as an array of the
//! instances of one kind that become ready together, and the controller's restarts waited out.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};

use super::text::{JobId, job_name, parse_job_id, shell_word};
use super::{CONTROLLER_PATIENCE, Slurm, controller_unreachable};
use crate::engine::Task;

/// Where a batched submission's job id (or why there is none) goes.
pub(super) type Reply = std::sync::mpsc::Sender<Result<JobId, String>>;

/// A job's CPUs, `--mem` and `--time`: what instances of one array share.
type Size = (usize, String, String);

/// One task's job, before it is submitted.
pub(super) struct Submission {
    label: String,
    kind: String,
    size: Size,
    /// Its command line, quoted for the shell.
    line: String,
    log: PathBuf,
}

/// How long the array submitter waits for more instances after the first becomes ready: the
/// scheduler hands over a wave's ready instances within milliseconds of each other.
pub(super) const ARRAY_GATHER: Duration = Duration::from_millis(200);

impl Slurm {
    /// What a task's job asks for and runs.
    fn submission(&self, task: &Task, log: &Path) -> Submission {
        let partition = self.partition.as_ref();
        let cpus = self.spec.cpus_for(task.stage.threads(), partition);
        let (mem, time) =
            self.spec
                .resources_for(task.stage.kind(), task.stage.reservation(), partition);
        let line = (self.command)(&task.key, cpus)
            .iter()
            .map(|w| shell_word(w))
            .collect::<Vec<_>>()
            .join(" ");
        Submission {
            label: task.label().to_string(),
            kind: task.stage.kind().to_string(),
            size: (cpus, mem, time),
            line,
            log: log.to_path_buf(),
        }
    }

    /// Submits a task's job, in an array with others where `executor.arrays` says so.
    pub(super) fn submit(&self, task: &Task, log: &Path) -> Result<JobId> {
        let submission = self.submission(task, log);
        if !self.spec.arrays {
            return self.submit_one(&submission);
        }
        let (reply, answer) = std::sync::mpsc::channel();
        self.batch.lock().unwrap().push((submission, reply));
        self.batched.notify_all();
        answer
            .recv()
            .context("the array submitter stopped")?
            .map_err(anyhow::Error::msg)
    }

    /// The options every job of this run gets.
    fn common_options(&self, (cpus, mem, time): &Size) -> Result<Vec<String>> {
        let mut options = vec![
            "--parsable".to_string(),
            format!("--cpus-per-task={cpus}"),
            format!("--mem={mem}"),
            format!("--time={time}"),
            "--export=ALL".to_string(),
            format!("--chdir={}", std::env::current_dir()?.display()),
        ];
        options.extend(
            self.spec
                .partition
                .iter()
                .map(|p| format!("--partition={p}")),
        );
        options.extend(self.spec.account.iter().map(|a| format!("--account={a}")));
        options.extend(self.spec.sbatch.iter().cloned());
        Ok(options)
    }

    fn submit_one(&self, s: &Submission) -> Result<JobId> {
        let mut options = self.common_options(&s.size)?;
        options.extend([
            format!("--job-name={}", job_name(&self.run, &s.label)),
            format!("--output={}", s.log.display()),
            format!("--wrap={}", s.line),
        ]);
        Ok(self.sbatch(&options, &s.label)?.to_string())
    }

    /// One job array for submissions of one size: element `i` runs line `i` of a file of
    /// command lines, its output in its own log as a single job's would be.
    fn submit_array(&self, batch: &[&Submission]) -> Result<Vec<JobId>> {
        let [first, ..] = batch else {
            return Ok(Vec::new());
        };
        let lines: String = batch
            .iter()
            .map(|s| {
                format!(
                    "exec > {} 2>&1; {}\n",
                    shell_word(&s.log.display().to_string()),
                    s.line
                )
            })
            .collect();
        let file = self.logs.join(format!(
            "array-{}.sh",
            blake3::hash(lines.as_bytes()).to_hex()
        ));
        std::fs::write(&file, &lines)
            .with_context(|| format!("cannot write {}", file.display()))?;
        let label = format!("{} x{}", first.kind, batch.len());
        let mut options = self.common_options(&first.size)?;
        options.extend([
            format!("--array=0-{}", batch.len() - 1),
            format!("--job-name={}", job_name(&self.run, &label)),
            format!("--output={}", self.logs.join("array-%A_%a.log").display()),
            format!(
                "--wrap=eval \"$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {})\"",
                shell_word(&file.display().to_string())
            ),
        ]);
        let base = self.sbatch(&options, &label)?;
        Ok((0..batch.len()).map(|i| format!("{base}_{i}")).collect())
    }

    /// Submits what waits in the batch, a job array per stage kind and size; every waiting
    /// task gets its job's id or the error.
    pub(super) fn submit_batch(&self) {
        let waiting = std::mem::take(&mut *self.batch.lock().unwrap());
        // One array per stage kind and size: its name then says what its elements are.
        let mut groups: Vec<((&str, &Size), Vec<usize>)> = Vec::new();
        for (i, (s, _)) in waiting.iter().enumerate() {
            let of = (s.kind.as_str(), &s.size);
            match groups.iter_mut().find(|(group, _)| *group == of) {
                Some((_, members)) => members.push(i),
                None => groups.push((of, vec![i])),
            }
        }
        for (_, members) in groups {
            let batch: Vec<&Submission> = members.iter().map(|&i| &waiting[i].0).collect();
            let ids = match batch.as_slice() {
                [one] => self.submit_one(one).map(|id| vec![id]),
                _ => self.submit_array(&batch),
            };
            for (k, &i) in members.iter().enumerate() {
                let answer = match &ids {
                    Ok(ids) => Ok(ids[k].clone()),
                    Err(e) => Err(format!("{e:#}")),
                };
                let _ = waiting[i].1.send(answer);
            }
        }
    }

    /// `sbatch OPTIONS`, again while the controller does not answer; the job's id.
    fn sbatch(&self, options: &[String], label: &str) -> Result<u64> {
        let mut pause = Duration::from_secs(1);
        loop {
            let clock = Instant::now();
            let out = Command::new("sbatch")
                .args(options)
                .output()
                .context("cannot run sbatch (is Slurm's client on PATH?)")?;
            let took = clock.elapsed().as_secs_f64();
            self.costs.lock().unwrap().sbatch.push(took);
            if out.status.success() {
                return parse_job_id(&String::from_utf8_lossy(&out.stdout));
            }
            let error = String::from_utf8_lossy(&out.stderr).trim().to_string();
            if !controller_unreachable(&error) || pause > CONTROLLER_PATIENCE {
                bail!("sbatch refused the job: {error}");
            }
            eprintln!(
                "slurm: {label}: the controller does not answer ({error}); submitting again in {} s",
                pause.as_secs()
            );
            std::thread::sleep(pause);
            pause *= 2;
        }
    }
}
