//! The stage interface: what a stage declares to the engine, and what the engine hands it when
//! it runs.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{LineWriter, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, Result, anyhow};

use super::declared::Declared;
use super::key::Key;

/// A kind of work (sample, render, fine-tune, ...) with its parameters bound: one stage
/// instance. Implementations are thin adapters that call into a domain module.
/// (`Any`, so that the pipeline that made an instance can read it back as its own type:
/// [`Task::stage_as`](crate::Task::stage_as).)
///
/// The engine keys an instance by `kind`, `version`, `params` and the keys of its `inputs`, so:
/// - `params` must hold every setting the result depends on, and only those: the parameters
///   this stage *declares*, not the whole experiment;
/// - `version` must be bumped whenever the implementation changes what it writes.
pub trait Stage: Declared + std::any::Any + Send + Sync {
    fn kind(&self) -> &'static str;
    fn version(&self) -> u32;
    /// File names, relative to the output folder, that a successful run must have written.
    fn outputs(&self) -> Vec<String>;
    /// The most threads the stage puts to work: 1, a number, or [`ALL_THREADS`]. The scheduler
    /// grants at most its thread budget (`-j`) and starts the stage only when the grant fits;
    /// the stage reads it from [`Context::threads`] and runs its rayon work on a pool of that
    /// size (a worker process is told the number).
    fn threads(&self) -> usize {
        1
    }
    /// How long a run is expected to take alone with its threads (s), for the scheduler's
    /// priorities until a trace of an earlier run says better.
    fn expected_seconds(&self) -> f64 {
        1.0
    }
    /// Memory and time one run needs, for an executor that reserves them up front (a Slurm
    /// job); a local run reserves nothing.
    fn reservation(&self) -> Reservation {
        Reservation::default()
    }
    fn run(&self, ctx: &mut Context) -> Result<()>;

    /// Whether the stage can run with some of its stage inputs missing ([`Context::try_read`]
    /// gives none for them): an aggregate's partial report. Such a run never enters the store.
    fn partial(&self) -> bool {
        false
    }
}

/// A stage that can use every thread it is given.
pub const ALL_THREADS: usize = usize::MAX;

/// What a stage reserves for one run besides its threads: generous for its largest use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reservation {
    pub memory_mb: u64,
    pub time_limit_s: u64,
}

impl Default for Reservation {
    /// Enough for the geometry stages: 2 GB and an hour.
    fn default() -> Self {
        Reservation {
            memory_mb: 2048,
            time_limit_s: 3600,
        }
    }
}

/// The typed view of a stage's output folder: the one type that knows its file names, which
/// its producer writes through and its consumers read through.
pub trait Output {
    fn at(dir: &Path) -> Self;
}

/// A stage whose output folder other stages of its variant read, through `Output`.
pub trait Produces: Stage {
    type Output: Output;
}

/// A stage instance of the variant being wired, by name, as its consumers take it: typed by
/// what it produces, so that wiring a consumer to a producer of another output type, or
/// inserting a stage between them, is an error the compiler points at. Made only by
/// [`Instance::produced`].
///
/// A consumer of frames cannot be handed a producer of labels:
///
/// ```compile_fail,E0308
/// use orchestrate_engine::{Output, Produced, Upstream};
/// struct Frames;
/// struct Labels;
/// impl Output for Frames {
///     fn at(_: &std::path::Path) -> Self { Frames }
/// }
/// impl Output for Labels {
///     fn at(_: &std::path::Path) -> Self { Labels }
/// }
/// fn wire(labels: &Produced<Labels>) -> Upstream<Frames> {
///     labels.as_input("frames")
/// }
/// ```
pub struct Produced<T> {
    task: String,
    output: PhantomData<fn() -> T>,
}

impl<T> Clone for Produced<T> {
    fn clone(&self) -> Self {
        Produced {
            task: self.task.clone(),
            output: PhantomData,
        }
    }
}

impl<T: Output> Produced<T> {
    /// The producer as the input `role` of a consumer.
    pub fn as_input(&self, role: impl Into<String>) -> Upstream<T> {
        Upstream {
            role: role.into(),
            source: Source::Task(self.task.clone()),
            output: PhantomData,
        }
    }
}

/// An input of a consumer from another stage instance: its role, the producer (by name in the
/// consumer's variant, or by label in another), and (in the type) the producer's output type,
/// which [`Context::read`] returns.
pub struct Upstream<T> {
    role: String,
    source: Source,
    output: PhantomData<fn() -> T>,
}

impl<T> Clone for Upstream<T> {
    fn clone(&self) -> Self {
        Upstream {
            role: self.role.clone(),
            source: self.source.clone(),
            output: PhantomData,
        }
    }
}

impl<T> PartialEq for Upstream<T> {
    fn eq(&self, other: &Self) -> bool {
        (&self.role, &self.source) == (&other.role, &other.source)
    }
}

impl<T> std::fmt::Debug for Upstream<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} <- {:?}", self.role, self.source)
    }
}

impl<T: Output> Upstream<T> {
    /// Stage instance `task` of the variant labelled `variant`, whose output the caller
    /// declares to be a `T` (as [`Input::of_variant`], typed): how the stages over an
    /// assembly's steps read a step's instances.
    pub fn of_variant(role: &str, variant: &str, task: &str) -> Self {
        Upstream {
            role: role.to_string(),
            source: Input::of_variant(role, variant, task).source,
            output: PhantomData,
        }
    }
}

impl<T> Upstream<T> {
    /// The input the engine wires and keys.
    pub fn input(&self) -> Input {
        Input {
            role: self.role.clone(),
            source: self.source.clone(),
        }
    }

    pub fn role(&self) -> &str {
        &self.role
    }
}

/// A stage instance's label: its variant's label and its name, `variant/name`, or the name
/// alone in the unnamed variant (the engine's tests). Joined and split here only; what a variant
/// label holds is the pipeline's (`orchestrate::load::VariantLabel`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Label<'a> {
    pub variant: &'a str,
    pub name: &'a str,
}

impl<'a> Label<'a> {
    pub fn new(variant: &'a str, name: &'a str) -> Self {
        Label { variant, name }
    }

    /// `variant/name` split at its first `/` (a variant's label has none); a label without one
    /// is a name in the unnamed variant.
    pub fn parse(label: &'a str) -> Self {
        match label.split_once('/') {
            Some((variant, name)) => Label { variant, name },
            None => Label {
                variant: "",
                name: label,
            },
        }
    }
}

impl std::fmt::Display for Label<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.variant {
            "" => f.write_str(self.name),
            variant => write!(f, "{variant}/{}", self.name),
        }
    }
}

/// One input of a stage: a role name and what fills it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Input {
    pub role: String,
    pub source: Source,
}

impl Input {
    pub fn task(role: &str, task: &str) -> Self {
        Input {
            role: role.to_string(),
            source: Source::Task(task.to_string()),
        }
    }

    /// The output folder of stage instance `task` of another variant, by the variant's label
    /// (`experiment[crop_size=64]`): how an aggregate stage reads every variant of a sweep.
    pub fn of_variant(role: &str, variant: &str, task: &str) -> Self {
        Input {
            role: role.to_string(),
            source: Source::Label(Label::new(variant, task).to_string()),
        }
    }

    pub fn file(role: &str, path: impl Into<PathBuf>) -> Self {
        Input {
            role: role.to_string(),
            source: Source::File(path.into()),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// The output folder of another stage instance of the same variant, by its name.
    Task(String),
    /// A file that enters by content (a mesh, a base model).
    File(PathBuf),
    /// The output folder of a stage instance of any variant, by its label (`variant/name`).
    Label(String),
}

/// Receives a running stage's own progress.
pub trait ProgressSink: Sync {
    fn progress(&self, done: u64, total: u64);
    /// A short line on where the work stands ("epoch 3/60, loss 0.12").
    fn status(&self, text: &str);
}

/// What a running stage may touch: its inputs (read only), its own output folder, and files
/// beside it that are no part of the artifact (a worker's job).
pub struct Context<'a> {
    key: Key,
    inputs: BTreeMap<String, (PathBuf, Key)>,
    out_dir: PathBuf,
    /// The cache folder the inputs and the output lie in.
    store_root: PathBuf,
    /// What the stage measured of its own run, for the manifest.
    measured: Option<serde_json::Value>,
    // One write per line: whole lines for a reader tailing the log, few syscalls.
    log: LineWriter<File>,
    progress: &'a dyn ProgressSink,
    threads: usize,
    /// CPU seconds of the processes the stage ran and waited for (a worker), reported by it.
    child_cpu_seconds: f64,
}

impl<'a> Context<'a> {
    pub(crate) fn new(
        key: Key,
        inputs: BTreeMap<String, (PathBuf, Key)>,
        out_dir: PathBuf,
        store_root: &Path,
        log_path: &Path,
        progress: &'a dyn ProgressSink,
        threads: usize,
    ) -> Result<Self> {
        let log = File::create(log_path)
            .with_context(|| format!("cannot create the log {}", log_path.display()))?;
        Ok(Context {
            key,
            inputs,
            out_dir,
            store_root: store_root.to_path_buf(),
            measured: None,
            log: LineWriter::new(log),
            progress,
            threads,
            child_cpu_seconds: 0.0,
        })
    }

    /// The threads the scheduler granted this run: the size of the pool its rayon work runs
    /// on, and what it tells a worker process to use.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Counts a finished child process's CPU time (user and system) as the stage's.
    pub fn add_child_cpu_seconds(&mut self, seconds: f64) {
        self.child_cpu_seconds += seconds;
    }

    pub(crate) fn child_cpu_seconds(&self) -> f64 {
        self.child_cpu_seconds
    }

    pub fn key(&self) -> Key {
        self.key
    }

    /// The output folder of an input stage, or the path of an input file.
    pub fn input(&self, role: &str) -> Result<&Path> {
        self.input_entry(role).map(|(path, _)| path.as_path())
    }

    /// The output of an input stage, as the producer's output type.
    pub fn read<T: Output>(&self, from: &Upstream<T>) -> Result<T> {
        self.input(&from.role).map(T::at)
    }

    /// The output of an input stage, or none where the run goes on without it: only an
    /// aggregate's partial report (`orchestrate report` on a sweep not fully built) runs with
    /// inputs missing, and writes to the reports folder, never to the store.
    pub fn try_read<T: Output>(&self, from: &Upstream<T>) -> Option<T> {
        self.inputs.get(&from.role).map(|(path, _)| T::at(path))
    }

    /// The key of an input: the stage instance's, or the file's content key.
    pub fn input_key(&self, role: &str) -> Result<Key> {
        self.input_entry(role).map(|(_, key)| *key)
    }

    fn input_entry(&self, role: &str) -> Result<&(PathBuf, Key)> {
        self.inputs.get(role).ok_or_else(|| {
            anyhow!(
                "this stage has no input `{role}` (it has: {})",
                self.inputs.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })
    }

    /// The folder to write outputs into; it becomes visible in the store only if the run
    /// succeeds.
    pub fn out_dir(&self) -> &Path {
        &self.out_dir
    }

    /// A file beside the output folder, in the artifact's own folder with its log and
    /// manifest: what a stage writes about its run that is no part of its output (a worker's
    /// job, which names the cache's folders).
    pub fn beside(&self, name: &str) -> PathBuf {
        self.out_dir.with_file_name(name)
    }

    /// The cache folder: where the paths of [`Context::input`] and [`Context::out_dir`] lie.
    pub fn store_root(&self) -> &Path {
        &self.store_root
    }

    /// Records what the stage measured of its run (a training's samples per second) in the
    /// manifest, never in the output: two builds of one key differ in it.
    pub fn measured(&mut self, value: serde_json::Value) {
        self.measured = Some(value);
    }

    pub(crate) fn take_measured(&mut self) -> Option<serde_json::Value> {
        self.measured.take()
    }

    /// A line in this stage's log file.
    pub fn log(&mut self, line: impl AsRef<str>) {
        let stamp = humantime::format_rfc3339_millis(std::time::SystemTime::now());
        // A full disk surfaces when the outputs are written; the log must not fail the stage.
        let _ = writeln!(self.log, "{stamp} {}", line.as_ref());
    }

    pub fn progress(&self, done: u64, total: u64) {
        self.progress.progress(done, total);
    }

    /// Shown next to the stage's progress; keep it short and call it as often as `progress`.
    pub fn status(&self, text: &str) {
        self.progress.status(text);
    }
}

/// A stage instance as the pipeline names it within one variant.
#[derive(Clone)]
pub struct Instance {
    pub name: String,
    pub stage: Arc<dyn Stage>,
    /// Whether its outputs are copied to the reports folder after a run (tables, plots).
    pub publish: bool,
}

impl Instance {
    pub fn new(name: impl Into<String>, stage: impl Stage + 'static) -> Self {
        Instance {
            name: name.into(),
            stage: Arc::new(stage),
            publish: false,
        }
    }

    /// A stage instance, and the handle its consumers take it by.
    pub fn produced<S: Produces + 'static>(
        name: impl Into<String>,
        stage: S,
    ) -> (Self, Produced<S::Output>) {
        let instance = Instance::new(name, stage);
        let handle = Produced {
            task: instance.name.clone(),
            output: PhantomData,
        };
        (instance, handle)
    }

    /// Marks the instance's outputs for `reports/<variant>/`.
    pub fn published(mut self) -> Self {
        self.publish = true;
        self
    }
}

/// Turns a typed experiment into its stage instances. The binary's pipeline is
/// `orchestrate::stages::AssemblyPipeline`; the engine's tests bring their own.
pub trait Pipeline: Sync {
    type Experiment: serde::de::DeserializeOwned;
    fn stages(&self, experiment: &Self::Experiment) -> Result<Vec<Instance>>;

    /// The experiments one variant is made of, each wired apart under the label
    /// `<variant>@<name>` (an assembly's steps); none for an experiment that is one, whose
    /// instances [`Pipeline::stages`] makes.
    fn split(&self, _experiment: &Self::Experiment) -> Result<Vec<(String, Self::Experiment)>> {
        Ok(Vec::new())
    }

    /// Stages over the experiments `whole` was split into (an assembly's episodes), read
    /// through [`Input::of_variant`] and labelled `<variant>/<name>`.
    fn combine(
        &self,
        _whole: &Self::Experiment,
        _parts: &[SweepVariant<'_, Self::Experiment>],
    ) -> Result<Vec<Instance>> {
        Ok(Vec::new())
    }

    /// Stages over every variant of a sweep (its report), read through
    /// [`Input::of_variant`]; asked only when the experiment has more than one variant. A
    /// variant that was split brings its parts.
    fn aggregates(&self, _sweep: &[SweepVariant<'_, Self::Experiment>]) -> Result<Vec<Instance>> {
        Ok(Vec::new())
    }

    /// Every key an experiment file may hold, as a Markdown table (`orchestrate schema`).
    fn reference(&self) -> String {
        String::new()
    }

    /// Every stage kind the pipeline can make, to check names given by kind (an executor's
    /// resources) against; none: not checked.
    fn kinds(&self) -> Vec<&'static str> {
        Vec::new()
    }

    /// What an artifact of stage kind `kind` found, as sentences for `show`, from its output
    /// folder.
    fn findings(&self, _kind: &str, _out: &std::path::Path) -> Result<Vec<String>> {
        Ok(Vec::new())
    }

    /// The headline results of an artifact of stage kind `kind`, by name, from its output
    /// folder: what `runs` tables side by side across an experiment's runs.
    fn metrics(&self, _kind: &str, _out: &std::path::Path) -> Result<Vec<(String, String)>> {
        Ok(Vec::new())
    }
}

/// One variant of a sweep, as an aggregate stage sees it.
pub struct SweepVariant<'a, E> {
    /// The prefix of its stage instances' labels: `experiment[crop_size=64]`.
    pub label: &'a str,
    /// The swept keys as written and this variant's values.
    pub assignments: &'a [(String, serde_json::Value)],
    pub experiment: &'a E,
    /// Its stage instances, by the names the pipeline gave them: for a variant split into
    /// parts, the stages combining them.
    pub stages: &'a [Instance],
    /// The experiments it was split into ([`Pipeline::split`]), each under
    /// `<label>@<name>`; none when it is one.
    pub parts: Vec<SweepVariant<'a, E>>,
    /// For one of those parts, its name.
    pub part: Option<&'a str>,
}
