//! What Slurm's commands write and read: `squeue`'s and `sacct`'s lines, `sbatch`'s answer,
//! the job names and shell words this executor gives it, and the errors that mean the
//! controller is away.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result};

/// Where a job stands, from `squeue`'s state names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobState {
    /// Not in `squeue`'s answer: right after submission (pending), or finished and forgotten.
    Unknown,
    Active(String),
    Completed,
    Failed(String),
    /// Gone from `squeue` after it listed the job, or never listed after the grace period:
    /// finished and purged, or lost by a controller that restarted; the store and the job's
    /// log tell which.
    Forgotten,
}

impl JobState {
    pub fn parse(state: &str) -> JobState {
        match state {
            "COMPLETED" => JobState::Completed,
            "PENDING" | "CONFIGURING" | "RUNNING" | "COMPLETING" | "SUSPENDED" | "REQUEUED"
            | "RESIZING" | "SIGNALING" | "STAGE_OUT" | "REQUEUE_HOLD" | "REQUEUE_FED"
            | "RESV_DEL_HOLD" | "STOPPED" => JobState::Active(state.to_string()),
            other => JobState::Failed(other.to_string()),
        }
    }
}

/// `squeue -o '%i|%T|%r'` lines as job ids, states and why a job waits (none for `None`);
/// other lines are ignored.
pub fn parse_squeue(text: &str) -> BTreeMap<JobId, (JobState, Option<String>)> {
    text.lines()
        .filter_map(|line| {
            let mut fields = line.trim().splitn(3, '|').map(str::trim);
            let id = fields.next().filter(|id| is_job_id(id))?.to_string();
            let state = JobState::parse(fields.next()?);
            let reason = fields
                .next()
                .filter(|r| !r.is_empty() && *r != "None")
                .map(str::to_string);
            Some((id, (state, reason)))
        })
        .collect()
}

/// A job's id as Slurm writes it: `123`, or `123_4` for an element of an array.
pub type JobId = String;

/// `123` or `123_4`.
fn is_job_id(text: &str) -> bool {
    let mut parts = text.splitn(2, '_');
    let digits =
        |p: Option<&str>| p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    digits(parts.next()) && parts.next().is_none_or(|p| digits(Some(p)))
}

/// `sbatch --parsable`'s answer: `ID` or `ID;CLUSTER`.
pub fn parse_job_id(text: &str) -> Result<u64> {
    let first = text.trim().split(';').next().unwrap_or("");
    first
        .parse()
        .with_context(|| format!("sbatch answered `{}`, not a job id", text.trim()))
}

/// A word for `sh`, quoted only when it must be.
pub fn shell_word(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// A job name from the run and a task label, in characters every Slurm accepts.
pub fn job_name(run: &str, label: &str) -> String {
    let label: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.=[]".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{run}:{label}")
}

/// Whether a Slurm client's error says the controller is down or restarting, which passes.
pub fn controller_unreachable(error: &str) -> bool {
    [
        "Unable to contact slurm controller",
        "Socket timed out",
        "Zero Bytes were transmitted",
        "Connection refused",
        "slurm_receive_msg",
    ]
    .iter()
    .any(|m| error.contains(m))
}

/// A finished job's accounting, from `sacct`: what goes into its artifact's manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Accounting {
    pub job: String,
    pub state: String,
    pub exit_code: String,
    pub elapsed: String,
    /// The largest resident set of its steps (bytes); none where sacct gathered none.
    pub max_rss_bytes: Option<u64>,
}

/// `sacct --noheader --parsable2 --format=JobID,State,ExitCode,Elapsed,MaxRSS` for one job:
/// the job's own line and the peak memory over its steps' lines (`ID.batch`, `ID.extern`).
pub fn parse_sacct(text: &str, id: &str) -> Option<Accounting> {
    let mut job = None;
    let mut max_rss = None;
    for line in text.lines() {
        let fields: Vec<&str> = line.trim().split('|').collect();
        let [job_id, state, exit_code, elapsed, rss, ..] = fields[..] else {
            continue;
        };
        let step_of_job = job_id
            .strip_prefix(id)
            .is_some_and(|rest| rest.is_empty() || rest.starts_with('.'));
        if !step_of_job {
            continue;
        }
        if let Some(bytes) = parse_rss(rss) {
            max_rss = Some(max_rss.map_or(bytes, |m: u64| m.max(bytes)));
        }
        if job_id == id {
            job = Some(Accounting {
                job: id.to_string(),
                // `CANCELLED by 1000`: the state is the first word.
                state: state.split_whitespace().next().unwrap_or(state).to_string(),
                exit_code: exit_code.to_string(),
                elapsed: elapsed.to_string(),
                max_rss_bytes: None,
            });
        }
    }
    job.map(|j| Accounting {
        max_rss_bytes: max_rss,
        ..j
    })
}

/// sacct's `MaxRSS` (`10240K`, `1.50M`, `2G`, bytes without a suffix) in bytes.
fn parse_rss(text: &str) -> Option<u64> {
    let text = text.trim();
    let (number, unit) = match text.char_indices().last()? {
        (i, c) if c.is_ascii_alphabetic() => (&text[..i], c.to_ascii_uppercase()),
        _ => (text, 'B'),
    };
    let scale = match unit {
        'B' => 1.0,
        'K' => 1024.0,
        'M' => 1024.0 * 1024.0,
        'G' => 1024.0 * 1024.0 * 1024.0,
        'T' => 1024.0f64.powi(4),
        _ => return None,
    };
    Some((number.parse::<f64>().ok()? * scale).round() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_become_states_and_other_lines_are_ignored() {
        let states = parse_squeue(
            "12|RUNNING|None\n13|COMPLETED|None\n  14|PENDING |PartitionConfig\n15|FAILED|\n\
             16|TIMEOUT|None\n17_3|PENDING|BeginTime\n18_|RUNNING|None\nnoise\n",
        );
        assert_eq!(states["12"], (JobState::Active("RUNNING".into()), None));
        assert_eq!(states["13"].0, JobState::Completed);
        assert_eq!(
            states["14"],
            (
                JobState::Active("PENDING".into()),
                Some("PartitionConfig".into())
            )
        );
        assert_eq!(states["15"], (JobState::Failed("FAILED".into()), None));
        assert_eq!(states["16"].0, JobState::Failed("TIMEOUT".into()));
        // An array's element, as `squeue --array` lists it.
        assert_eq!(states["17_3"].1.as_deref(), Some("BeginTime"));
        assert_eq!(states.len(), 6);
    }

    #[test]
    fn sacct_lines_become_the_jobs_accounting_with_its_steps_peak_memory() {
        let text = "41|COMPLETED|0:0|00:01:05|\n\
                    41.batch|COMPLETED|0:0|00:01:05|1.50M\n\
                    41.extern|COMPLETED|0:0|00:01:05|10240K\n\
                    412|FAILED|1:0|00:00:01|\n";
        assert_eq!(
            parse_sacct(text, "41"),
            Some(Accounting {
                job: "41".into(),
                state: "COMPLETED".into(),
                exit_code: "0:0".into(),
                elapsed: "00:01:05".into(),
                max_rss_bytes: Some(10_485_760),
            })
        );
        assert_eq!(parse_sacct(text, "412").unwrap().state, "FAILED");
        let cancelled = parse_sacct("7|CANCELLED by 1000|0:15|00:00:03|\n", "7").unwrap();
        assert_eq!(
            (cancelled.state.as_str(), cancelled.max_rss_bytes),
            ("CANCELLED", None)
        );
        assert_eq!(parse_sacct(text, "5"), None);
        assert_eq!(parse_rss("2G"), Some(2 << 30));
        assert_eq!(parse_rss("512"), Some(512));
        assert_eq!(parse_rss(""), None);
    }

    #[test]
    fn sbatch_answers_with_an_id_and_maybe_a_cluster() {
        assert_eq!(parse_job_id("42\n").unwrap(), 42);
        assert_eq!(parse_job_id("42;local").unwrap(), 42);
        assert!(parse_job_id("sbatch: error").is_err());
    }

    #[test]
    fn words_are_quoted_only_when_the_shell_would_split_or_expand_them() {
        assert_eq!(shell_word("/a/b-c.yaml"), "/a/b-c.yaml");
        assert_eq!(shell_word("render.frames=2"), "render.frames=2");
        assert_eq!(shell_word("sweep={grid: [1, 2]}"), "'sweep={grid: [1, 2]}'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }

    #[test]
    fn a_job_name_carries_the_run_and_the_label() {
        assert_eq!(
            job_name("orchestrate-7", "peg[angle_deg=10]/sample.pick"),
            "orchestrate-7:peg[angle_deg=10]_sample.pick"
        );
    }

    #[test]
    fn a_down_controller_is_told_from_other_errors() {
        assert!(controller_unreachable(
            "sbatch: error: Batch job submission failed: Unable to contact slurm controller \
             (connect failure)"
        ));
        assert!(!controller_unreachable(
            "sbatch: error: Batch job submission failed: Invalid account or account/partition"
        ));
    }
}
