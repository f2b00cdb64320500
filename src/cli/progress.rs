//! How a run reports progress: bars on a terminal (indicatif), plain lines otherwise.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::engine::{Dag, Key, Outcome, Report, Reporter, Task};

pub trait RunReporter: Reporter {
    /// The closing summary, after the last task.
    fn finish(&self, dag: &Dag, report: &Report);
}

/// Bars when stderr is a terminal, plain lines when it is a log file or a pipe.
pub fn for_terminal(json: bool) -> Box<dyn RunReporter> {
    if std::io::stderr().is_terminal() && !json {
        Box::new(Bars::new())
    } else {
        Box::new(Lines)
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

fn summary(report: &Report) -> String {
    format!(
        "{} built, {} cached, {} failed, {} skipped",
        report.built(),
        report.cached(),
        report.failed(),
        report.skipped()
    )
}

struct Lines;

impl Reporter for Lines {
    fn begin(&self, to_run: usize, cached: usize) {
        eprintln!("{to_run} stages to run, {cached} cached");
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
    fn finish(&self, _dag: &Dag, report: &Report) {
        eprintln!("{}", summary(report));
    }
}

struct Bars {
    multi: MultiProgress,
    overall: Mutex<Option<ProgressBar>>,
    running: Mutex<HashMap<Key, ProgressBar>>,
}

impl Bars {
    fn new() -> Self {
        Bars {
            multi: MultiProgress::with_draw_target(ProgressDrawTarget::stderr()),
            overall: Mutex::new(None),
            running: Mutex::new(HashMap::new()),
        }
    }
}

impl Reporter for Bars {
    fn begin(&self, to_run: usize, cached: usize) {
        let bar = self.multi.add(ProgressBar::new(to_run as u64));
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} stages {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_message(format!("({cached} cached)"));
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
        self.running.lock().unwrap().insert(task.key, bar);
    }
    fn progress(&self, task: &Task, done: u64, total: u64) {
        if let Some(bar) = self.running.lock().unwrap().get(&task.key) {
            let percent = if total == 0 { 100 } else { done * 100 / total };
            bar.set_message(format!("{percent:>3}% ({done}/{total})"));
        }
    }
    fn finished(&self, task: &Task, outcome: &Outcome) {
        if let Some(bar) = self.running.lock().unwrap().remove(&task.key) {
            bar.finish_and_clear();
            self.multi.remove(&bar);
        }
        if let Some(line) = outcome_line(task, outcome) {
            let _ = self.multi.println(line);
        }
        if let Some(overall) = &*self.overall.lock().unwrap() {
            overall.inc(1);
        }
    }
}

impl RunReporter for Bars {
    fn finish(&self, _dag: &Dag, report: &Report) {
        if let Some(overall) = self.overall.lock().unwrap().take() {
            overall.finish_and_clear();
        }
        eprintln!("{}", summary(report));
    }
}
