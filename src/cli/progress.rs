//! How a run reports progress: bars on a terminal (indicatif), plain lines otherwise.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::engine::{Dag, Key, Observer, Outcome, Outcomes, Task};

pub trait RunReporter: Observer {
    /// The closing summary, after the last task.
    fn finish(&self, dag: &Dag, report: &Outcomes);
}

/// Bars when stderr is a terminal, plain lines when it is a log file or a pipe.
pub fn for_terminal(json: bool) -> Box<dyn RunReporter> {
    if std::io::stderr().is_terminal() && !json {
        Box::new(Bars::new())
    } else {
        Box::new(Lines::default())
    }
}

fn outcome_line(task: &Task, outcome: &Outcome) -> Option<String> {
    let label = task.label();
    match outcome {
        Outcome::Built { seconds } => Some(format!("built   {label} in {seconds:.2} s")),
        Outcome::BuiltElsewhere => {
            Some(format!("cached  {label} (built by another run meanwhile)"))
        }
        Outcome::Failed { error, log } => Some(match log {
            Some(log) => format!("FAILED  {label}: {error}\n        log: {}", log.display()),
            None => format!("FAILED  {label}: {error}"),
        }),
        Outcome::Skipped { because } => Some(format!("skipped {label}: {because}")),
        Outcome::Cached => None,
    }
}

fn summary(report: &Outcomes) -> String {
    format!(
        "{} built, {} cached, {} failed, {} skipped",
        report.built(),
        report.cached(),
        report.failed(),
        report.skipped()
    )
}

/// Plain lines; a stage's status at most every [`STATUS_EVERY`], so a log stays readable.
#[derive(Default)]
struct Lines {
    last_status: Mutex<HashMap<Key, Instant>>,
}

const STATUS_EVERY: Duration = Duration::from_secs(10);

impl Observer for Lines {
    fn status(&self, task: &Task, text: &str) {
        let mut last = self.last_status.lock().unwrap();
        let now = Instant::now();
        if last
            .get(&task.key)
            .is_none_or(|t| now.duration_since(*t) >= STATUS_EVERY)
        {
            last.insert(task.key, now);
            eprintln!("        {}: {text}", task.label());
        }
    }
    fn begin(&self, to_run: usize, cached: usize, expected_seconds: f64) {
        eprintln!(
            "{to_run} stages to run, {cached} cached; about {expected_seconds:.0} s expected"
        );
    }
    fn started(&self, task: &Task) {
        eprintln!("start   {} ({})", task.label(), task.stage.kind());
    }
    fn finished(&self, task: &Task, outcome: &Outcome) {
        if let Some(line) = outcome_line(task, outcome) {
            eprintln!("{line}");
        }
    }
}

impl RunReporter for Lines {
    fn finish(&self, _dag: &Dag, report: &Outcomes) {
        eprintln!("{}", summary(report));
    }
}

struct Bars {
    multi: MultiProgress,
    overall: Mutex<Option<ProgressBar>>,
    /// Cached stages, the expected wall time and when the run began: the overall bar's ETA.
    plan: Mutex<(usize, f64, Instant)>,
    running: Mutex<HashMap<Key, Running>>,
}

struct Running {
    bar: ProgressBar,
    percent: String,
    status: String,
}

impl Running {
    fn show(&self) {
        self.bar.set_message(
            format!("{} {}", self.percent, self.status)
                .trim()
                .to_string(),
        );
    }
}

impl Bars {
    fn new() -> Self {
        Bars {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            overall: Mutex::new(None),
            plan: Mutex::new((0, 0.0, Instant::now())),
            running: Mutex::new(HashMap::new()),
        }
    }
}

impl Bars {
    /// "(3 cached, about 120 s left)": the expected wall time less what has passed.
    fn eta(&self) -> String {
        let (cached, expected, began) = *self.plan.lock().unwrap();
        let left = (expected - began.elapsed().as_secs_f64()).max(0.0);
        format!("({cached} cached, about {left:.0} s left)")
    }
}

impl Observer for Bars {
    fn begin(&self, to_run: usize, cached: usize, expected_seconds: f64) {
        *self.plan.lock().unwrap() = (cached, expected_seconds, Instant::now());
        let bar = self.multi.add(ProgressBar::new(to_run as u64));
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} stages {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_message(self.eta());
        bar.enable_steady_tick(Duration::from_millis(250));
        *self.overall.lock().unwrap() = Some(bar);
    }
    fn started(&self, task: &Task) {
        let bar = self.multi.add(ProgressBar::new_spinner());
        bar.set_style(
            ProgressStyle::with_template("  {spinner} {prefix:<32} {elapsed:>4} {msg}")
                .expect("valid template"),
        );
        bar.set_prefix(task.label().to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        let running = Running {
            bar,
            percent: String::new(),
            status: String::new(),
        };
        self.running.lock().unwrap().insert(task.key, running);
    }
    fn progress(&self, task: &Task, done: u64, total: u64) {
        if let Some(r) = self.running.lock().unwrap().get_mut(&task.key) {
            let percent = if total == 0 { 100 } else { done * 100 / total };
            r.percent = format!("{percent:>3}% ({done}/{total})");
            r.show();
        }
    }
    fn status(&self, task: &Task, text: &str) {
        if let Some(r) = self.running.lock().unwrap().get_mut(&task.key) {
            r.status = text.to_string();
            r.show();
        }
    }
    fn finished(&self, task: &Task, outcome: &Outcome) {
        if let Some(r) = self.running.lock().unwrap().remove(&task.key) {
            r.bar.finish_and_clear();
            self.multi.remove(&r.bar);
        }
        if let Some(line) = outcome_line(task, outcome) {
            let _ = self.multi.println(line);
        }
        if let Some(overall) = &*self.overall.lock().unwrap() {
            overall.inc(1);
            overall.set_message(self.eta());
        }
    }
}

impl RunReporter for Bars {
    fn finish(&self, _dag: &Dag, report: &Outcomes) {
        if let Some(overall) = self.overall.lock().unwrap().take() {
            overall.finish_and_clear();
        }
        eprintln!("{}", summary(report));
    }
}
