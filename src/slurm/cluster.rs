//! What the cluster can give: the largest node of the partition the jobs go to (`sinfo`) and
//! the partition's time limit, read once per run, so that no request waits for a node that
//! does not exist.

use anyhow::{Result, bail};

/// The most one job can get in the partition: its largest node's CPUs and memory, and the
/// partition's time limit (none: unlimited).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Partition {
    pub name: String,
    pub cpus: usize,
    pub memory_mb: u64,
    pub time_limit_s: Option<u64>,
}

/// `sinfo --Node --noheader --format=%P|%c|%m|%l` as the partition `wanted`, or the default one
/// (its name marked `*`) when none is named. Nodes of other partitions are ignored.
pub fn partition(text: &str, wanted: Option<&str>) -> Result<Partition> {
    let mut found: Option<Partition> = None;
    let mut names = Vec::new();
    for line in text.lines() {
        let fields: Vec<&str> = line.trim().split('|').map(str::trim).collect();
        let [name, cpus, memory, limit] = fields[..] else {
            continue;
        };
        let default = name.ends_with('*');
        let name = name.trim_end_matches('*');
        if !names.contains(&name) {
            names.push(name);
        }
        let chosen = match wanted {
            Some(w) => w == name,
            None => default,
        };
        let (Ok(cpus), Some(memory_mb)) = (cpus.parse::<usize>(), leading_number(memory)) else {
            continue;
        };
        if !chosen {
            continue;
        }
        let p = found.get_or_insert_with(|| Partition {
            name: name.to_string(),
            cpus: 0,
            memory_mb: 0,
            time_limit_s: time_s(limit),
        });
        p.cpus = p.cpus.max(cpus);
        p.memory_mb = p.memory_mb.max(memory_mb);
    }
    match (found, wanted) {
        (Some(p), _) => Ok(p),
        (None, Some(w)) => bail!(
            "executor.partition: Slurm has no nodes in partition `{w}` (sinfo lists: {})",
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        ),
        (None, None) => bail!(
            "Slurm names no default partition (sinfo lists: {}); set executor.partition",
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        ),
    }
}

fn leading_number(text: &str) -> Option<u64> {
    let digits: String = text.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// An `sbatch --mem` size in megabytes: `500M`, `8G`, `1T`, or a bare number of megabytes.
pub fn memory_mb(text: &str) -> Option<u64> {
    let n = leading_number(text)?;
    let unit = text.trim()[n.to_string().len()..].to_ascii_uppercase();
    match unit.as_str() {
        "" | "M" | "MB" => Some(n),
        "K" | "KB" => Some(n.div_ceil(1024)),
        "G" | "GB" => Some(n * 1024),
        "T" | "TB" => Some(n * 1024 * 1024),
        _ => None,
    }
}

/// A Slurm time in seconds: `minutes`, `minutes:seconds`, `hours:minutes:seconds`,
/// `days-hours`, `days-hours:minutes`, `days-hours:minutes:seconds`; none for `infinite`
/// or `UNLIMITED`.
pub fn time_s(text: &str) -> Option<u64> {
    let text = text.trim();
    let (days, rest) = match text.split_once('-') {
        Some((d, r)) => (d.parse::<u64>().ok()?, r),
        None => (0, text),
    };
    let parts: Vec<u64> = rest
        .split(':')
        .map(|p| p.parse().ok())
        .collect::<Option<_>>()?;
    let dashed = text.contains('-');
    let (h, m, s) = match (dashed, parts.as_slice()) {
        (true, &[h]) => (h, 0, 0),
        (true, &[h, m]) => (h, m, 0),
        (_, &[h, m, s]) => (h, m, s),
        (false, &[m]) => (0, m, 0),
        (false, &[m, s]) => (0, m, s),
        _ => return None,
    };
    Some(((days * 24 + h) * 60 + m) * 60 + s)
}

/// Why a pending job waits, from `squeue`'s `%r`, when the reason cannot clear by itself: the
/// request exceeds what the partition, the account or the QOS allows, or names nothing that
/// exists. What to change, for the error.
pub fn hopeless(reason: &str) -> Option<&'static str> {
    Some(match reason {
        "PartitionConfig" | "PartitionNodeLimit" | "BadConstraints" | "ReqNodeNotAvail" => {
            "no node of the partition can run it: lower executor.cpus or \
             executor.resources.*.mem, or name another executor.partition"
        }
        "PartitionTimeLimit" => {
            "its time limit is above the partition's: lower executor.resources.*.time"
        }
        "InvalidAccount" | "AccountNotAllowed" => "set executor.account to one you may use",
        "InvalidQOS" | "QOSNotAllowed" => "drop or change the --qos in executor.sbatch",
        r if r.contains("MaxCpuPerJob")
            || r.contains("MaxMemPerJob")
            || r.contains("MaxTRESPerJob") =>
        {
            "it asks for more than the account or QOS allows one job: lower executor.cpus or \
             executor.resources.*.mem"
        }
        r if r.contains("MaxWallDurationPerJob") => {
            "its time limit is above the account's or QOS's: lower executor.resources.*.time"
        }
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SINFO: &str =
        "debug*|2|7900|infinite\ndebug*|4|15000|infinite\nlong|64|512000|7-00:00:00\nnoise\n";

    #[test]
    fn the_partition_is_its_largest_node_and_its_time_limit() {
        let p = partition(SINFO, None).unwrap();
        assert_eq!(
            p,
            Partition {
                name: "debug".into(),
                cpus: 4,
                memory_mb: 15000,
                time_limit_s: None
            }
        );
        let p = partition(SINFO, Some("long")).unwrap();
        assert_eq!((p.cpus, p.time_limit_s), (64, Some(7 * 24 * 3600)));
        let err = partition(SINFO, Some("gpu")).unwrap_err().to_string();
        assert!(
            err.contains("no nodes in partition `gpu`") && err.contains("debug, long"),
            "{err}"
        );
        assert!(partition("long|1|100|1:00:00\n", None).is_err());
    }

    #[test]
    fn sizes_and_times_read_as_slurm_writes_them() {
        assert_eq!(memory_mb("500M"), Some(500));
        assert_eq!(memory_mb("8G"), Some(8192));
        assert_eq!(memory_mb("1500"), Some(1500));
        assert_eq!(memory_mb("2x"), None);
        assert_eq!(time_s("30"), Some(1800));
        assert_eq!(time_s("10:30"), Some(630));
        assert_eq!(time_s("2:00:00"), Some(7200));
        assert_eq!(time_s("1-12"), Some(36 * 3600));
        assert_eq!(time_s("1-00:00:01"), Some(86401));
        assert_eq!(time_s("infinite"), None);
    }

    #[test]
    fn only_reasons_that_cannot_clear_are_hopeless() {
        assert!(hopeless("PartitionConfig").is_some());
        assert!(hopeless("QOSMaxCpuPerJobLimit").is_some());
        assert!(hopeless("Resources").is_none());
        assert!(hopeless("Priority").is_none());
        assert!(hopeless("AssocMaxJobsLimit").is_none());
    }
}
