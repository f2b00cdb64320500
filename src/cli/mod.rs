//! The command line: `run`, `plan`, `graph`, `status`, `show`, `gc`, `check`.
//!
//! Generic over the [`Pipeline`], so that the engine's own tests drive exactly this code with
//! their test stages.

mod progress;

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

use anyhow::{Context as _, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;

use crate::engine::slurm::Slurm;
use crate::engine::stage::SweepVariant;
use crate::engine::{self, Dag, Decision, FileHasher, Named, Pipeline, Store};
use crate::spec::{self, BASE_VARIANT, Override};

#[derive(Parser, Debug)]
#[command(
    name = "orchestrate",
    version,
    about = "Task-specific grasp data, GQCNN fine-tuning and evaluation as a cached DAG"
)]
pub struct Cli {
    /// The cache folder [default: ./cache]
    #[arg(long, global = true, env = "ORCHESTRATE_CACHE", value_name = "DIR")]
    cache: Option<PathBuf>,
    /// Where published outputs (the comparison tables) are copied after a run [default:
    /// ./reports]
    #[arg(long, global = true, env = "ORCHESTRATE_REPORTS", value_name = "DIR")]
    reports: Option<PathBuf>,
    /// Override a key of the experiment: path.to.key=value, the value in YAML syntax
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    sets: Vec<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run every stage of an experiment that is not cached
    Run {
        file: PathBuf,
        /// Build only these and what they need: an instance label (`peg/build`), an instance
        /// name in every variant (`build`), a stage kind (`sample`), a variant, or a pattern
        /// with `*` and `?` (`*/label`); quote patterns so the shell leaves them alone
        targets: Vec<String>,
        /// Threads the stages may use at once [default: the number of cores]
        #[arg(short, long)]
        jobs: Option<usize>,
        /// After a failure, still run what does not depend on it
        #[arg(long)]
        keep_going: bool,
        /// Which ready stage starts first: the longest expected path to the end, within the
        /// thread budget; `fifo`, first come first served, `jobs` stages at a time whatever
        /// their threads (the old scheduler, to measure against); `serial`, one at a time
        #[arg(long, value_enum, default_value_t = Schedule::CriticalPath)]
        schedule: Schedule,
        /// Print the result as JSON on stdout
        #[arg(long)]
        json: bool,
        /// Where the stages run: in this process, or each as a Slurm job (`sbatch`) into the
        /// same cache, which must then be on a filesystem the nodes share; with `slurm`,
        /// `-j` is the number of jobs in flight [default: 256]
        #[arg(long, value_enum, default_value_t = ExecutorKind::Local)]
        executor: ExecutorKind,
    },
    /// Build one stage instance, by its key, into the cache: what a Slurm job runs
    #[command(hide = true)]
    BuildKey {
        file: PathBuf,
        key: String,
        /// Threads the stage may use
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// List every stage instance as cached or to run, and why it would run
    Plan {
        file: PathBuf,
        /// Plan only these and what they need (as for `run`)
        targets: Vec<String>,
        #[arg(long)]
        json: bool,
    },
    /// Print the stage graph
    Graph {
        file: PathBuf,
        #[arg(long, value_enum, default_value_t = GraphFormat::Dot)]
        format: GraphFormat,
    },
    /// Summarise the cache, or an experiment's state in it
    Status { file: Option<PathBuf> },
    /// Show an artifact's manifest and where its log and outputs are
    Show {
        /// The key, or a unique prefix of at least 4 hex digits
        key: String,
    },
    /// Delete every artifact that none of the given experiments reaches
    Gc {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        #[arg(long)]
        dry_run: bool,
    },
    /// Validate an experiment without running anything
    Check { file: PathBuf },
    /// Print every key an experiment file may hold: its type, default and meaning (Markdown;
    /// docs/schema.md is this output)
    Schema,
    /// Rebuild an experiment's reports from the cache, running no other stage: a report whose
    /// inputs are all built is built, a sweep's report is written with the variants that are,
    /// and what is still missing is listed (exit status 1 when something is)
    Report { file: PathBuf },
}

/// Where `run` runs the stages.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ExecutorKind {
    Local,
    Slurm,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Schedule {
    CriticalPath,
    Fifo,
    Serial,
}

impl From<Schedule> for engine::scheduler::Order {
    fn from(s: Schedule) -> Self {
        match s {
            Schedule::CriticalPath => engine::scheduler::Order::CriticalPath,
            Schedule::Fifo => engine::scheduler::Order::Fifo,
            Schedule::Serial => engine::scheduler::Order::Serial,
        }
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum GraphFormat {
    Dot,
    Mermaid,
}

/// The default thread budget.
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Parses `args` and runs the command with `pipeline`'s stages.
pub fn main_with<P: Pipeline>(pipeline: &P, args: impl IntoIterator<Item = OsString>) -> ExitCode {
    let args: Vec<OsString> = args.into_iter().collect();
    let cli = match Cli::try_parse_from(&args) {
        Ok(mut cli) => {
            cli.sets = every_set(&args);
            cli
        }
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    match execute(pipeline, &cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Every `--set` on the command line, in order, before the subcommand and after it: clap
/// lets a global option's occurrences after the subcommand replace those before.
fn every_set(args: &[OsString]) -> Vec<String> {
    let mut sets = Vec::new();
    let mut words = args.iter().skip(1).map(|a| a.to_string_lossy());
    while let Some(word) = words.next() {
        if word == "--" {
            break;
        }
        if word == "--set" {
            sets.extend(words.next().map(|v| v.into_owned()));
        } else if let Some(value) = word.strip_prefix("--set=") {
            sets.push(value.to_string());
        }
    }
    sets
}

fn execute<P: Pipeline>(pipeline: &P, cli: &Cli) -> Result<ExitCode> {
    let sets = spec::parse_sets(&cli.sets)?;
    let cache = cli.cache.clone().unwrap_or_else(|| PathBuf::from("cache"));
    match &cli.command {
        Command::Check { file } => {
            let files = FileHasher::open(cache.join("files.json"));
            let (variants, dag) = load(pipeline, file, &sets, &files)?;
            println!(
                "{}: ok ({} variant{}, {} stage instances, {} distinct)",
                file.display(),
                variants,
                if variants == 1 { "" } else { "s" },
                dag.graph
                    .node_weights()
                    .map(|t| t.labels.len())
                    .sum::<usize>(),
                dag.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Schema => {
            print!("{}", pipeline.reference());
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            file,
            targets,
            json,
        } => {
            let (store, dag) = open(pipeline, &cache, file, &sets, targets)?;
            print_plan(&dag, &store, *json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run {
            file,
            targets,
            jobs,
            keep_going,
            schedule,
            json,
            executor,
        } => {
            let (store, dag) = open(pipeline, &cache, file, &sets, targets)?;
            let reporter = progress::for_terminal(*json);
            let mut opts = engine::Options {
                jobs: jobs.unwrap_or_else(cores),
                keep_going: *keep_going,
                order: (*schedule).into(),
            };
            let report = match executor {
                ExecutorKind::Local => {
                    engine::scheduler::run(&dag, &store, &opts, reporter.as_ref())
                }
                ExecutorKind::Slurm => {
                    opts.jobs = jobs.unwrap_or(256);
                    let slurm = slurm_executor(pipeline, file, &cli.sets, &sets, &cache)?;
                    let report =
                        engine::scheduler::run_on(&dag, &store, &opts, reporter.as_ref(), &*slurm);
                    // Its jobs have ended: a signal from here on has nothing to cancel.
                    CANCEL_ON_SIGNAL.lock().unwrap().take();
                    report
                }
            };
            reporter.finish(&dag, &report);
            let reports = cli
                .reports
                .clone()
                .unwrap_or_else(|| PathBuf::from("reports"));
            for path in publish(&dag, &store, &reports)? {
                if !*json {
                    eprintln!("report: {}", path.display());
                }
            }
            if *json {
                print_json(&run_json(&dag, &report))?;
            }
            Ok(if report.ok() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            })
        }
        Command::Graph { file, format } => {
            let files = FileHasher::open(cache.join("files.json"));
            let (_, dag) = load(pipeline, file, &sets, &files)?;
            let text = match format {
                GraphFormat::Dot => to_dot(&dag),
                GraphFormat::Mermaid => to_mermaid(&dag),
            };
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Status { file } => {
            let store = Store::open(&cache)?;
            status(pipeline, &store, file.as_deref(), &sets)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Report { file } => {
            let (store, dag) = open(pipeline, &cache, file, &sets, &[])?;
            let reports = cli
                .reports
                .clone()
                .unwrap_or_else(|| PathBuf::from("reports"));
            let missing = rebuild_reports(&dag, &store, &reports)?;
            for path in publish(&dag, &store, &reports)? {
                eprintln!("report: {}", path.display());
            }
            if missing.is_empty() {
                return Ok(ExitCode::SUCCESS);
            }
            eprintln!(
                "still missing (`orchestrate run {}` builds them):",
                file.display()
            );
            for line in &missing {
                eprintln!("  {line}");
            }
            Ok(ExitCode::from(1))
        }
        Command::BuildKey { file, key, threads } => {
            let (store, dag) = open(pipeline, &cache, file, &sets, &[])?;
            let i = dag
                .graph
                .node_indices()
                .find(|&i| dag.task(i).key.hex() == *key)
                .with_context(|| {
                    format!(
                        "{}: no stage instance has the key {key} (did the experiment, its \
                         files or the --set options change since the job was submitted?)",
                        file.display()
                    )
                })?;
            let task = dag.task(i);
            let absent = absent_inputs(&dag, &store, i);
            if !absent.is_empty() {
                bail!(
                    "{}: its inputs {} are not built",
                    task.label(),
                    absent.join(", ")
                );
            }
            match engine::scheduler::build_one(&dag, &store, i, *threads, &Silent) {
                engine::Outcome::Failed { error, log } => {
                    eprintln!("failed  {}: {error}", task.label());
                    if let Some(log) = log {
                        eprintln!("log:    {}", log.display());
                    }
                    Ok(ExitCode::from(1))
                }
                _ => {
                    eprintln!("built   {} ({})", task.label(), task.key);
                    Ok(ExitCode::SUCCESS)
                }
            }
        }
        Command::Show { key } => {
            let store = Store::open(&cache)?;
            let key = store.resolve_prefix(key)?;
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
            for recording in recordings(&store.out_dir(&key))? {
                println!("recording: {} (open it in Foxglove)", recording.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Gc {
            files: experiments,
            dry_run,
        } => {
            let store = Store::open(&cache)?;
            gc(pipeline, &store, experiments, &sets, *dry_run)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The store, and the experiment's DAG with its files' content keys memoised there.
fn open<P: Pipeline>(
    pipeline: &P,
    cache: &Path,
    file: &Path,
    sets: &[Override],
    targets: &[String],
) -> Result<(Store, Dag)> {
    let store = Store::open(cache)?;
    let files = FileHasher::open(store.file_memo_path());
    let (_, dag) = load(pipeline, file, sets, &files)?;
    files.save()?;
    if targets.is_empty() {
        return Ok((store, dag));
    }
    let dag = dag
        .select(targets)
        .with_context(|| format!("{}", file.display()))?;
    Ok((store, dag))
}

/// Reads an experiment, expands it and builds its DAG. Returns the number of variants too.
pub fn load<P: Pipeline>(
    pipeline: &P,
    file: &Path,
    sets: &[Override],
    files: &FileHasher,
) -> Result<(usize, Dag)> {
    let variants = spec::load::<P::Experiment>(file, sets)?;
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "experiment".into());
    let staged: Vec<(String, Vec<Named>)> = variants
        .iter()
        .map(|v| {
            let prefix = if v.name == BASE_VARIANT {
                stem.clone()
            } else {
                format!("{stem}[{}]", v.name)
            };
            let stages = pipeline.stages(&v.experiment).map_err(|e| {
                // A setting out of range: point at it in the file.
                match e.downcast::<spec::Invalid>() {
                    Ok(invalid) => {
                        let located = spec::locate(&v.tree, &invalid);
                        anyhow::Error::new(if v.name == BASE_VARIANT {
                            located
                        } else {
                            located.with_note(format!("in sweep variant `{}`", v.name))
                        })
                    }
                    Err(e) if v.name == BASE_VARIANT => e.context(file.display().to_string()),
                    Err(e) => e.context(format!("{}: sweep variant `{}`", file.display(), v.name)),
                }
            })?;
            Ok((prefix, stages))
        })
        .collect::<Result<_>>()?;
    let aggregates = if variants.len() > 1 {
        let sweep: Vec<SweepVariant<'_, P::Experiment>> = variants
            .iter()
            .zip(&staged)
            .map(|(v, (label, stages))| SweepVariant {
                label,
                assignments: &v.assignments,
                experiment: &v.experiment,
                stages,
            })
            .collect();
        let stages = pipeline
            .aggregates(&sweep)
            .with_context(|| format!("{}: the sweep's aggregates", file.display()))?;
        (!stages.is_empty()).then_some((stem, stages))
    } else {
        None
    };
    let dag = Dag::build(&staged, aggregates.as_ref(), files)
        .with_context(|| format!("{}", file.display()))?;
    Ok((variants.len(), dag))
}

/// Builds each published task that is not in the store but whose inputs are, one at a time;
/// writes the partial form of one that takes missing inputs (a sweep's report) straight into
/// the reports folder. Returns a line per report still missing or partial, naming what it
/// lacks.
fn rebuild_reports(dag: &Dag, store: &Store, reports: &Path) -> Result<Vec<String>> {
    let mut missing = Vec::new();
    for i in dag.order() {
        let task = dag.task(i);
        if task.published.is_empty() || store.contains(&task.key) {
            continue;
        }
        let absent = absent_inputs(dag, store, i);
        if absent.is_empty() {
            if let engine::Outcome::Failed { error, .. } =
                engine::scheduler::build_one(dag, store, i, 1, &Silent)
            {
                bail!("{}: {error}", task.label());
            }
            eprintln!("built   {}", task.label());
        } else if task.stage.partial() {
            for variant in &task.published {
                let dir = reports.join(variant);
                let staging = dir.join(".partial");
                let _ = std::fs::remove_dir_all(&staging);
                engine::scheduler::run_partial(dag, store, i, &staging)
                    .with_context(|| format!("the partial {}", task.label()))?;
                copy_tree(&staging, &dir, &mut Published::default())?;
                std::fs::remove_dir_all(&staging)?;
            }
            missing.push(format!(
                "{} is partial, without: {}",
                task.label(),
                absent.join(", ")
            ));
        } else {
            missing.push(format!(
                "{} is not written, it needs: {}",
                task.label(),
                absent.join(", ")
            ));
        }
    }
    Ok(missing)
}

/// What publishing last copied, by destination: the source's and the copy's size and
/// modification time. A file whose source and copy both still match is neither read nor
/// written again, so a no-op run does not read megabytes of recordings.
#[derive(Default, serde::Serialize, serde::Deserialize)]
struct Published {
    files: std::collections::BTreeMap<String, [(u64, u128); 2]>,
    #[serde(skip)]
    changed: bool,
}

impl Published {
    const FILE: &'static str = ".published.json";

    /// The record under `reports`; none (everything compared again) when it is unreadable.
    fn load(reports: &Path) -> Published {
        std::fs::read(reports.join(Self::FILE))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default()
    }

    fn save(&self, reports: &Path) -> Result<()> {
        std::fs::create_dir_all(reports)?;
        engine::store::write_atomically(&reports.join(Self::FILE), &serde_json::to_vec(self)?)
    }

    fn fingerprint(path: &Path) -> Option<(u64, u128)> {
        let meta = std::fs::metadata(path).ok()?;
        let mtime = meta
            .modified()
            .ok()?
            .duration_since(std::time::UNIX_EPOCH)
            .ok()?;
        Some((meta.len(), mtime.as_nanos()))
    }

    fn unchanged(&self, from: &Path, to: &Path) -> bool {
        let now = [Self::fingerprint(from), Self::fingerprint(to)];
        match (self.files.get(&to.to_string_lossy().into_owned()), now) {
            (Some(&[a, b]), [Some(x), Some(y)]) => a == x && b == y,
            _ => false,
        }
    }

    fn copied(&mut self, from: &Path, to: &Path) {
        if let (Some(a), Some(b)) = (Self::fingerprint(from), Self::fingerprint(to)) {
            self.files.insert(to.to_string_lossy().into_owned(), [a, b]);
            self.changed = true;
        }
    }
}

/// Copies every file under `from` to the same place under `to`, rewriting only files whose
/// bytes changed; returns the paths written.
fn copy_tree(from: &Path, to: &Path, published: &mut Published) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    if from.is_dir() {
        std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
        let mut entries: Vec<PathBuf> = std::fs::read_dir(from)
            .with_context(|| format!("cannot read {}", from.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<std::io::Result<_>>()?;
        entries.sort();
        for entry in entries {
            let name = entry.file_name().expect("a directory entry has a name");
            written.extend(copy_tree(&entry, &to.join(name), published)?);
        }
    } else {
        if !published.unchanged(from, to) {
            let bytes =
                std::fs::read(from).with_context(|| format!("cannot read {}", from.display()))?;
            if std::fs::read(to).ok().as_deref() != Some(bytes.as_slice()) {
                engine::store::write_atomically(to, &bytes)?;
            }
            published.copied(from, to);
        }
        written.push(to.to_path_buf());
    }
    Ok(written)
}

/// A reporter that reports nothing: for single tasks built outside `run`.
struct Silent;
impl engine::Reporter for Silent {}

/// The labels of task `i`'s inputs that are not in the store.
fn absent_inputs<'d>(dag: &'d Dag, store: &Store, i: petgraph::graph::NodeIndex) -> Vec<&'d str> {
    dag.task(i)
        .inputs
        .iter()
        .filter_map(|input| match input.from {
            engine::dag::InputFrom::Task(g) if !store.contains(&dag.task(g).key) => {
                Some(dag.task(g).label())
            }
            _ => None,
        })
        .collect()
}

/// The run's Slurm executor: each job runs this binary's `build-key` on the same experiment,
/// `--set`s and cache. Ctrl-C or SIGTERM cancels the jobs it submitted before exiting.
fn slurm_executor<P: Pipeline>(
    pipeline: &P,
    file: &Path,
    set_args: &[String],
    sets: &[Override],
    cache: &Path,
) -> Result<Arc<Slurm>> {
    let variants = spec::load::<P::Experiment>(file, sets)?;
    let spec = pipeline.slurm(&variants[0].experiment);
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs();
    let run = format!("orchestrate-{}-{started}", std::process::id());
    let exe = std::env::current_exe().context("cannot find this program's path")?;
    let absolute = |p: &Path| {
        std::fs::canonicalize(p).with_context(|| format!("cannot resolve {}", p.display()))
    };
    let (file, cache) = (absolute(file)?, absolute(cache)?);
    let logs = cache.join("slurm").join(&run);
    let set_args = set_args.to_vec();
    let command = Box::new(move |key: &engine::Key, cpus: usize| {
        let mut words = vec![
            exe.display().to_string(),
            "--cache".to_string(),
            cache.display().to_string(),
        ];
        for s in &set_args {
            words.extend(["--set".to_string(), s.clone()]);
        }
        words.extend([
            "build-key".to_string(),
            file.display().to_string(),
            key.hex(),
            format!("--threads={cpus}"),
        ]);
        words
    });
    let slurm = Slurm::new(spec, run, logs, command)?;
    *CANCEL_ON_SIGNAL.lock().unwrap() = Some(Arc::clone(&slurm));
    static HANDLER: std::sync::Once = std::sync::Once::new();
    let mut installed = Ok(());
    HANDLER.call_once(|| {
        installed = ctrlc::set_handler(|| {
            if let Some(slurm) = CANCEL_ON_SIGNAL.lock().unwrap().take() {
                eprintln!("cancelling the run's Slurm jobs");
                slurm.cancel_all();
            }
            std::process::exit(130);
        });
    });
    installed.context("cannot install the signal handler that cancels the Slurm jobs")?;
    Ok(slurm)
}

/// The Slurm executor of the run in progress, whose jobs a signal cancels.
static CANCEL_ON_SIGNAL: Mutex<Option<Arc<Slurm>>> = Mutex::new(None);

/// The MCAP recordings among an artifact's outputs, at any depth, sorted.
fn recordings(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            found.extend(recordings(&path)?);
        } else if path.extension().is_some_and(|e| e == "mcap") {
            found.push(path);
        }
    }
    found.sort();
    Ok(found)
}

/// Copies the outputs (files, or folders whole) of every published task that is in the store
/// to `<reports>/<variant>/`, rewriting only files whose bytes changed; returns the paths.
fn publish(dag: &Dag, store: &Store, reports: &Path) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut published = Published::load(reports);
    for task in dag.graph.node_weights() {
        if task.published.is_empty() || !store.contains(&task.key) {
            continue;
        }
        for variant in &task.published {
            let dir = reports.join(variant);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            for file in task.stage.outputs() {
                written.extend(copy_tree(
                    &store.out_dir(&task.key).join(&file),
                    &dir.join(&file),
                    &mut published,
                )?);
            }
        }
    }
    if published.changed {
        published.save(reports)?;
    }
    Ok(written)
}

fn print_json(value: &serde_json::Value) -> Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
    Ok(())
}

fn print_plan(dag: &Dag, store: &Store, json: bool) -> Result<()> {
    let plan = engine::plan(dag, store);
    if json {
        let tasks: Vec<_> = plan
            .iter()
            .map(|(i, d)| {
                let t = dag.task(*i);
                let mut entry = json!({
                    "label": t.label(),
                    "labels": t.labels,
                    "stage": t.stage.kind(),
                    "key": t.key,
                    "status": if matches!(d, Decision::Cached) { "cached" } else { "run" },
                });
                if let Decision::Run(reasons) = d {
                    entry["reasons"] = serde_json::to_value(reasons)?;
                }
                Ok(entry)
            })
            .collect::<Result<_>>()?;
        let to_run = plan
            .iter()
            .filter(|(_, d)| matches!(d, Decision::Run(_)))
            .count();
        let (expected, path) = expected_run(dag, store, &plan);
        return print_json(&json!({
            "tasks": tasks,
            "to_run": to_run,
            "cached": plan.len() - to_run,
            "expected": {
                "threads": cores(),
                "wall_seconds": expected.wall_seconds,
                "critical_path": path,
                "critical_path_seconds": expected.critical_seconds,
                "work_thread_seconds": expected.work_seconds,
            },
        }));
    }
    let mut out = std::io::stdout().lock();
    let mut to_run = 0;
    for (i, decision) in &plan {
        let t = dag.task(*i);
        let shared = if t.labels.len() > 1 {
            format!(" (+{} shared)", t.labels.len() - 1)
        } else {
            String::new()
        };
        match decision {
            Decision::Cached => writeln!(out, "cached  {}{shared}  {}", t.label(), t.key.short())?,
            Decision::Run(reasons) => {
                to_run += 1;
                let why: Vec<String> = reasons.iter().map(ToString::to_string).collect();
                writeln!(
                    out,
                    "run     {}{shared}  {}  because {}",
                    t.label(),
                    t.key.short(),
                    why.join("; ")
                )?
            }
        }
    }
    writeln!(out, "{to_run} to run, {} cached", plan.len() - to_run)?;
    if to_run > 0 {
        let (expected, path) = expected_run(dag, store, &plan);
        writeln!(
            out,
            "expected: {:.0} s on {} threads (critical path {:.0} s: {}; work {:.0} \
             thread-seconds); from the last builds' times, else the stages' estimates",
            expected.wall_seconds,
            cores(),
            expected.critical_seconds,
            path.join(" -> "),
            expected.work_seconds
        )?;
    }
    Ok(())
}

/// What running the tasks that `plan` would run is expected to take on this machine's cores,
/// and the labels along its critical path.
fn expected_run<'d>(
    dag: &'d Dag,
    store: &Store,
    plan: &[(petgraph::graph::NodeIndex, Decision)],
) -> (engine::critical::Expected, Vec<&'d str>) {
    let mut runs = vec![false; dag.len()];
    for (i, d) in plan {
        runs[i.index()] = matches!(d, Decision::Run(_));
    }
    let durations = engine::critical::durations(dag, store, &runs);
    let expected = engine::critical::expected(dag, &durations, &runs, cores());
    let path = expected
        .critical_path
        .iter()
        .map(|&i| dag.task(i).label())
        .collect();
    (expected, path)
}

fn run_json(dag: &Dag, report: &engine::Report) -> serde_json::Value {
    let tasks: Vec<_> = dag
        .order()
        .into_iter()
        .map(|i| {
            let t = dag.task(i);
            json!({
                "label": t.label(),
                "labels": t.labels,
                "stage": t.stage.kind(),
                "key": t.key,
                "result": report.outcomes[i.index()],
            })
        })
        .collect();
    json!({
        "ok": report.ok(),
        "built": report.built(),
        "cached": report.cached(),
        "failed": report.failed(),
        "skipped": report.skipped(),
        "tasks": tasks,
    })
}

fn node_name(dag: &Dag, i: petgraph::graph::NodeIndex) -> String {
    let t = dag.task(i);
    if t.labels.len() > 1 {
        format!("{} (x{})", t.label(), t.labels.len())
    } else {
        t.label().to_string()
    }
}

fn to_dot(dag: &Dag) -> String {
    let mut s = String::from("digraph orchestrate {\n  rankdir=LR;\n  node [shape=box];\n");
    for i in dag.graph.node_indices() {
        let t = dag.task(i);
        s.push_str(&format!(
            "  \"{}\" [label=\"{}\\n{} {}\"];\n",
            t.key.short(),
            node_name(dag, i).replace('"', "'"),
            t.stage.kind(),
            t.key.short()
        ));
    }
    for e in dag.graph.edge_indices() {
        let (a, b) = dag.graph.edge_endpoints(e).expect("edge exists");
        s.push_str(&format!(
            "  \"{}\" -> \"{}\";\n",
            dag.task(a).key.short(),
            dag.task(b).key.short()
        ));
    }
    s.push_str("}\n");
    s
}

fn to_mermaid(dag: &Dag) -> String {
    let mut s = String::from("flowchart LR\n");
    for i in dag.graph.node_indices() {
        let t = dag.task(i);
        s.push_str(&format!(
            "  k{}[\"{}<br/>{}\"]\n",
            t.key.short(),
            node_name(dag, i).replace('"', "'"),
            t.stage.kind()
        ));
    }
    for e in dag.graph.edge_indices() {
        let (a, b) = dag.graph.edge_endpoints(e).expect("edge exists");
        s.push_str(&format!(
            "  k{} --> k{}\n",
            dag.task(a).key.short(),
            dag.task(b).key.short()
        ));
    }
    s
}

fn status<P: Pipeline>(
    pipeline: &P,
    store: &Store,
    file: Option<&Path>,
    sets: &[Override],
) -> Result<()> {
    let keys = store.keys()?;
    let bytes: u64 = keys.iter().map(|k| store.size_of(k)).sum();
    println!(
        "cache {}: {} artifacts, {:.1} MB",
        store.root().display(),
        keys.len(),
        bytes as f64 / 1e6
    );
    let abandoned = store.abandoned_staging()?;
    if !abandoned.is_empty() {
        println!(
            "{} staging folders of stages that failed or were interrupted, with their logs (gc removes them)",
            abandoned.len()
        );
    }
    if let Some(file) = file {
        let files = FileHasher::open(store.file_memo_path());
        let (_, dag) = load(pipeline, file, sets, &files)?;
        let mut by_kind: std::collections::BTreeMap<&str, (usize, usize)> = Default::default();
        for t in dag.graph.node_weights() {
            let e = by_kind.entry(t.stage.kind()).or_default();
            e.1 += 1;
            if store.contains(&t.key) {
                e.0 += 1;
            }
        }
        println!("{}:", file.display());
        for (kind, (cached, total)) in by_kind {
            println!("  {kind:<12} {cached}/{total} cached");
        }
    }
    Ok(())
}

fn gc<P: Pipeline>(
    pipeline: &P,
    store: &Store,
    experiments: &[PathBuf],
    sets: &[Override],
    dry_run: bool,
) -> Result<()> {
    let files = FileHasher::open(store.file_memo_path());
    let mut live = std::collections::HashSet::new();
    for file in experiments {
        let (_, dag) = load(pipeline, file, sets, &files)?;
        live.extend(dag.graph.node_weights().map(|t| t.key));
    }
    if live.is_empty() {
        bail!("the given experiments have no stages; refusing to treat every artifact as garbage");
    }
    let mut removed = 0;
    let mut freed = 0u64;
    for key in store.keys()? {
        if live.contains(&key) {
            continue;
        }
        let size = store.size_of(&key);
        let what = store
            .manifest(&key)
            .map(|m| m.labels.join(", "))
            .unwrap_or_else(|_| "(unreadable manifest)".into());
        if dry_run {
            println!("would delete {}  {what}", key.short());
        } else if !store.remove(&key)? {
            println!("kept {} (being built by another run)", key.short());
            continue;
        } else {
            println!("deleted {}  {what}", key.short());
        }
        removed += 1;
        freed += size;
    }
    let abandoned = if dry_run {
        store.abandoned_staging()?
    } else {
        store.remove_abandoned_staging()?
    };
    let verb = if dry_run { "would free" } else { "freed" };
    println!(
        "{removed} artifacts and {} staging folders: {verb} {:.1} MB",
        abandoned.len(),
        freed as f64 / 1e6
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_before_and_after_the_subcommand_all_count_in_order() {
        let args: Vec<OsString> = [
            "orchestrate",
            "--set",
            "finetune=null",
            "plan",
            "experiments/peg.yaml",
            "--set=evaluate=null",
            "--set",
            "seed=3",
        ]
        .iter()
        .map(OsString::from)
        .collect();
        assert_eq!(
            every_set(&args),
            vec!["finetune=null", "evaluate=null", "seed=3"]
        );
    }
}
