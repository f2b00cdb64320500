//! Running a job in the libtorch worker (`orchestrate-torch`) on behalf of a stage: the job as
//! JSON beside the stage's output folder (it names folders of the cache, which are no part of
//! the artifact), the worker's events relayed to the stage's progress and what it measured to
//! the manifest, its stderr into the stage's log.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};

use anyhow::{Context as _, Result, bail};

use crate::engine::{Context, Output};
use crate::model::job::{Job, PlansOutput, TrainedOutput};

pub const WORKER: &str = "orchestrate-torch";
/// Overrides where the worker binary is (tests, installs that split the binaries).
pub const WORKER_ENV: &str = "ORCHESTRATE_TORCH_WORKER";

/// The worker next to the running binary (`target/<profile>/`), or next to its folder for test
/// binaries in `target/<profile>/deps/`.
pub fn worker_path() -> Result<PathBuf> {
    if let Some(path) = std::env::var_os(WORKER_ENV) {
        return Ok(PathBuf::from(path));
    }
    let exe = std::env::current_exe().context("cannot tell where this binary is")?;
    let dir = exe.parent().context("the binary has no folder")?;
    let candidates = [dir.join(WORKER), dir.join("..").join(WORKER)];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .with_context(|| {
            format!(
                "the libtorch worker `{WORKER}` is not next to {} (build it with \
                 `cargo build --release`, which scripts/setup runs, or set {WORKER_ENV})",
                exe.display()
            )
        })
}

/// Runs `orchestrate-torch <command> <job.json>` in the cache folder and waits for it. The job's
/// numerics class, not the scheduler's grant, sets the worker's threads: they are part of the
/// key.
pub fn run_job(ctx: &mut Context, job: Job) -> Result<()> {
    let command = job.command();
    let job = job.relative_to(ctx.store_root());
    let job_path = ctx.beside(&format!("{command}-job.json"));
    std::fs::write(&job_path, job.to_json()?)?;
    let worker = worker_path()?;
    ctx.log(format!(
        "{} {command} {} (in {})",
        worker.display(),
        job_path.display(),
        ctx.store_root().display()
    ));
    let mut child = Command::new(&worker)
        .arg(command)
        .arg(&job_path)
        .current_dir(ctx.store_root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {}", worker.display()))?;
    let stderr = child.stderr.take().expect("piped");
    // stderr is drained on its own thread so that a chatty worker never blocks on a full pipe.
    let log_lines = std::thread::spawn(move || {
        BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
            .collect::<Vec<String>>()
    });
    for line in BufReader::new(child.stdout.take().expect("piped"))
        .lines()
        .map_while(Result::ok)
    {
        let Ok(event) = serde_json::from_str::<serde_json::Value>(&line) else {
            ctx.log(format!("worker: {line}"));
            continue;
        };
        if let Some([done, total]) = event["progress"].as_array().map(Vec::as_slice) {
            ctx.progress(done.as_u64().unwrap_or(0), total.as_u64().unwrap_or(0));
        }
        if let Some(status) = event["status"].as_str() {
            ctx.status(status);
        }
        if let Some(measured) = event.get("measured") {
            ctx.measured(measured.clone());
        }
    }
    let (status, cpu_seconds) = wait_with_cpu(&mut child)?;
    ctx.add_child_cpu_seconds(cpu_seconds);
    let lines = log_lines.join().unwrap_or_default();
    for line in &lines {
        ctx.log(format!("worker: {line}"));
    }
    if !status.success() {
        let error = lines
            .iter()
            .rev()
            .find_map(|l| l.strip_prefix("error: "))
            .unwrap_or("no error message");
        bail!("{WORKER} {command} failed ({status}): {error}");
    }
    Ok(())
}

/// Waits for `child` and returns its exit status and the CPU seconds (user and system) it
/// used, which `std` does not report.
fn wait_with_cpu(child: &mut std::process::Child) -> Result<(std::process::ExitStatus, f64)> {
    use std::os::unix::process::ExitStatusExt as _;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: zeroed is a valid rusage for wait4 to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: `status` and `usage` are valid for writes; `pid` is our unreaped child.
        let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if rc == pid {
            break;
        }
        let err = std::io::Error::last_os_error();
        if err.kind() != std::io::ErrorKind::Interrupted {
            return Err(err).context("waiting for the worker");
        }
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Ok((
        std::process::ExitStatus::from_raw(status),
        seconds(usage.ru_utime) + seconds(usage.ru_stime),
    ))
}

// The worker's jobs write these folders (the model module knows their files); stages read them
// as any other output.
impl Output for TrainedOutput {
    fn at(dir: &std::path::Path) -> Self {
        TrainedOutput::at(dir)
    }
}

impl Output for PlansOutput {
    fn at(dir: &std::path::Path) -> Self {
        PlansOutput::at(dir)
    }
}
