//! The command line: parsing and dispatch; each command in a file of its own. Loading an
//! experiment is [`crate::load`]'s.
//!
//! Generic over the [`Pipeline`], so that the engine's own tests drive exactly this code with
//! their test stages.

mod build_key;
mod check;
mod gc;
mod graph;
mod grasp;
mod plan;
mod poses;
mod progress;
mod publish;
mod report;
mod run;
mod runs;
mod show;
mod status;

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::engine::{self, Pipeline, Store};
use crate::spec::{self, Override};

/// The crate's version and the commit it was built from (`build.rs`), as Rust tools print it:
/// `0.4.0 (fbb5d13 2026-12-22)`.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (",
    env!("ORCHESTRATE_COMMIT"),
    ")"
);

#[derive(Parser, Debug)]
#[command(
    name = "orchestrate",
    version = VERSION,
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
    #[command(flatten)]
    sets: Sets,
    /// The name of the variant that `--set`s make [default: the settings as written]: its
    /// labels are `<file>+<name>/...` and its reports go to `reports/<file>+<name>/`
    #[arg(long, global = true, value_name = "NAME")]
    name: Option<String>,
    #[command(subcommand)]
    command: Command,
}

/// `--set`, before the subcommand or after it: every one counts, in the order written (a
/// global option's occurrences after the subcommand would replace those before).
#[derive(Args, Debug, Default)]
struct Sets {
    /// Override a key of the experiment: path.to.key=value, the value in YAML syntax
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run every stage of an experiment that is not cached
    Run {
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
        /// Build only these and what they need: an instance label (`peg/build`), an instance
        /// name in every variant (`build`), a stage kind (`sample`), a variant, or a pattern
        /// with `*` and `?` (`*/label`); quote patterns so the shell leaves them alone
        targets: Vec<String>,
        /// Threads the stages may use at once [default: the number of cores]; with `--executor
        /// slurm`, jobs in flight [default: 256]
        #[arg(short, long)]
        jobs: Option<usize>,
        /// After a failure, still run what does not depend on it
        #[arg(long)]
        keep_going: bool,
        /// Which ready stage starts first: the longest expected path to the end, within the
        /// thread budget; `fifo`, first come first served, `jobs` stages at a time whatever
        /// their threads (a baseline to measure against); `serial`, one at a time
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
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
        key: String,
        /// Threads the stage may use
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// List every stage instance as cached or to run, and why it would run
    Plan {
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
        /// Plan only these and what they need (as for `run`)
        targets: Vec<String>,
        #[arg(long)]
        json: bool,
    },
    /// Print the stage graph
    Graph {
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
        #[arg(long, value_enum, default_value_t = GraphFormat::Dot)]
        format: GraphFormat,
    },
    /// Summarise the cache, or an experiment's state in it
    Status {
        #[command(flatten)]
        sets: Sets,
        file: Option<PathBuf>,
    },
    /// Show an artifact's manifest and where its log and outputs are
    Show {
        #[command(flatten)]
        sets: Sets,
        /// The key (a unique prefix of at least 4 hex digits), or a stage instance's label as
        /// `plan` prints it (`peg/sample.place`): the artifact last built for it, under the
        /// file's own settings unless `--set`s or `--name` name a variant
        key: String,
    },
    /// Table the recorded runs of an experiment side by side: the file's own and each variant
    /// that `--set`s made, with their settings and headline results
    Runs {
        /// Only the runs of this experiment file
        file: Option<PathBuf>,
    },
    /// Delete every artifact that neither the given experiments nor a recorded run reaches
    /// (every `run` is recorded, with its `--set`s: `runs` lists them)
    Gc {
        #[command(flatten)]
        sets: Sets,
        files: Vec<PathBuf>,
        /// Keep only what the given experiments reach, and forget the other recorded runs
        #[arg(long)]
        forget_runs: bool,
        /// Say what would be deleted and kept, and why, deleting nothing
        #[arg(long)]
        dry_run: bool,
    },
    /// Validate an experiment without running anything
    Check {
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
    },
    /// Print every key an experiment file may hold: its type, default and meaning (Markdown;
    /// docs/schema.md is this output)
    Schema,
    /// Rebuild an experiment's reports from the cache, running no other stage: a report whose
    /// inputs are all built is built, a sweep's report is written with the variants that are,
    /// and what is still missing is listed (exit status 1 when something is)
    Report {
        #[command(flatten)]
        sets: Sets,
        file: PathBuf,
    },
    /// Plan one grasp on a depth image you bring, with a fine-tuned or base model; print it
    /// as JSON (gqcnn's grasp service fields)
    Grasp(grasp::GraspArgs),
    /// Serve `grasp` over HTTP: POST /grasp with a JSON request, GET /health
    Serve(grasp::ServeArgs),
    /// List each part's stable resting poses, the most probable first, and how many pick
    /// grasps the label stage finds valid in each (built up to `label`, cached)
    Poses {
        #[command(flatten)]
        sets: Sets,
        #[command(flatten)]
        args: poses::PosesArgs,
    },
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
        Ok(cli) => cli,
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

impl Cli {
    /// Every `--set`, those before the subcommand first.
    fn sets(&self) -> Vec<String> {
        let after = match &self.command {
            Command::Run { sets, .. }
            | Command::BuildKey { sets, .. }
            | Command::Plan { sets, .. }
            | Command::Graph { sets, .. }
            | Command::Status { sets, .. }
            | Command::Gc { sets, .. }
            | Command::Check { sets, .. }
            | Command::Report { sets, .. }
            | Command::Show { sets, .. }
            | Command::Poses { sets, .. } => sets.sets.as_slice(),
            Command::Runs { .. } | Command::Schema | Command::Grasp(_) | Command::Serve(_) => &[],
        };
        self.sets.sets.iter().chain(after).cloned().collect()
    }
}

/// What every command shares: the folders, the parsed `--set`s and the variant they make.
struct Global {
    cache: PathBuf,
    reports: PathBuf,
    sets: Vec<Override>,
    /// The `--set`s as written, for the commands of Slurm jobs.
    set_args: Vec<String>,
    /// `--name` as given, and the variant's name (`--name`, else from the `--set`s; none for
    /// the file's own settings).
    name_arg: Option<String>,
    variation: Option<String>,
}

impl Global {
    /// The store, and the experiment's DAG under this command line's settings and labels.
    fn open<P: Pipeline>(
        &self,
        pipeline: &P,
        file: &std::path::Path,
        targets: &[String],
    ) -> Result<(Store, crate::load::Loaded)> {
        crate::load::open(
            pipeline,
            &self.cache,
            file,
            &self.sets,
            self.variation.as_deref(),
            targets,
        )
    }

    /// The experiment's DAG under this command line's settings and labels.
    fn load<P: Pipeline>(
        &self,
        pipeline: &P,
        file: &std::path::Path,
        files: &crate::engine::FileHasher,
    ) -> Result<crate::load::Loaded> {
        crate::load::load_variation(pipeline, file, &self.sets, self.variation.as_deref(), files)
    }

    /// The stem of the experiment's labels under this command line's settings.
    fn labels_stem(&self, file: &std::path::Path) -> String {
        crate::load::labels_stem(file, self.variation.as_deref())
    }

    /// `orchestrate COMMAND FILE` as this command was given it: the same folders and `--set`s,
    /// so that a suggestion to run it builds what this command looked at.
    fn command_line(&self, command: &str, file: &std::path::Path) -> String {
        let mut words = vec![
            "orchestrate".to_string(),
            command.to_string(),
            crate::slurm::shell_word(&file.display().to_string()),
        ];
        for (flag, dir, default) in [
            ("--cache", &self.cache, "cache"),
            ("--reports", &self.reports, "reports"),
        ] {
            if dir.as_path() != std::path::Path::new(default) {
                words.extend([
                    flag.to_string(),
                    crate::slurm::shell_word(&dir.display().to_string()),
                ]);
            }
        }
        for set in &self.set_args {
            words.extend(["--set".to_string(), crate::slurm::shell_word(set)]);
        }
        if let Some(name) = &self.name_arg {
            words.extend(["--name".to_string(), crate::slurm::shell_word(name)]);
        }
        words.join(" ")
    }
}

fn execute<P: Pipeline>(pipeline: &P, cli: &Cli) -> Result<ExitCode> {
    let global = Global {
        cache: cli.cache.clone().unwrap_or_else(|| PathBuf::from("cache")),
        reports: cli
            .reports
            .clone()
            .unwrap_or_else(|| PathBuf::from("reports")),
        sets: spec::parse_sets(&cli.sets())?,
        set_args: cli.sets(),
        name_arg: cli.name.clone(),
        variation: crate::load::variation_name(cli.name.as_deref(), &cli.sets())?,
    };
    let done = |()| ExitCode::SUCCESS;
    match &cli.command {
        Command::Check { file, .. } => check::check(pipeline, &global, file).map(done),
        Command::Schema => {
            print!("{}", pipeline.reference());
            Ok(ExitCode::SUCCESS)
        }
        Command::Plan {
            file,
            targets,
            json,
            ..
        } => plan::plan(pipeline, &global, file, targets, *json).map(done),
        Command::Run {
            file,
            targets,
            jobs,
            keep_going,
            schedule,
            json,
            executor,
            ..
        } => run::run(
            pipeline,
            &global,
            file,
            run::RunArgs {
                targets,
                jobs: *jobs,
                keep_going: *keep_going,
                schedule: *schedule,
                json: *json,
                executor: *executor,
            },
        ),
        Command::Graph { file, format, .. } => {
            graph::graph(pipeline, &global, file, *format).map(done)
        }
        Command::Status { file, .. } => {
            let store = Store::open(&global.cache)?;
            status::status(pipeline, &global, &store, file.as_deref()).map(done)
        }
        Command::Report { file, .. } => report::report(pipeline, &global, file),
        Command::BuildKey {
            file, key, threads, ..
        } => build_key::build_key(pipeline, &global, file, key, *threads),
        Command::Show { key, .. } => show::show(pipeline, &global, key).map(done),
        Command::Runs { file } => runs::runs(pipeline, &global, file.as_deref()).map(done),
        Command::Grasp(args) => grasp::grasp(&global, args),
        Command::Serve(args) => grasp::serve(&global, args),
        Command::Poses { args, .. } => poses::poses(&global, args),
        Command::Gc {
            files: experiments,
            forget_runs,
            dry_run,
            ..
        } => {
            let store = Store::open(&global.cache)?;
            gc::gc(
                pipeline,
                &global,
                &store,
                experiments,
                *forget_runs,
                *dry_run,
            )
            .map(done)
        }
    }
}

fn print_json(value: &serde_json::Value) -> Result<()> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, value)?;
    writeln!(out)?;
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
            Cli::try_parse_from(&args).unwrap().sets(),
            vec!["finetune=null", "evaluate=null", "seed=3"]
        );
    }

    #[test]
    fn a_suggested_command_keeps_the_folders_and_sets_given() {
        let global = Global {
            cache: PathBuf::from("/tmp/my cache"),
            reports: PathBuf::from("reports"),
            sets: Vec::new(),
            set_args: vec![
                "render.frames=2".into(),
                "evaluate.sets[0].title=It's".into(),
            ],
            name_arg: Some("two frames".into()),
            variation: Some("two frames".into()),
        };
        assert_eq!(
            global.command_line("run", std::path::Path::new("my-part.yaml")),
            "orchestrate run my-part.yaml --cache '/tmp/my cache' --set render.frames=2 --set \
             'evaluate.sets[0].title=It'\\''s' --name 'two frames'"
        );
    }
}
