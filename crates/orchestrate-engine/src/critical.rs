//! Expected durations and the critical path: what the scheduler starts first among the ready
//! tasks, and what `plan` and the progress bar expect of a run.

use petgraph::Direction;
use petgraph::graph::NodeIndex;

use super::dag::Dag;
use super::store::Store;

/// Each task's expected seconds: its label's last build when the store recorded one, else its
/// stage's own estimate; zero for the tasks that will not run (their traces are not read).
pub fn durations(dag: &Dag, store: &Store, runs: &[bool]) -> Vec<f64> {
    (0..dag.len())
        .map(|i| {
            if !runs[i] {
                return 0.0;
            }
            let task = dag.task(NodeIndex::new(i));
            task.history_labels()
                .find_map(|l| store.last_seconds(l))
                .unwrap_or_else(|| task.stage.expected_seconds())
        })
        .collect()
}

/// Each task's bottom level: its own duration plus the longest chain of durations after it
/// to the end of the DAG, counting only the tasks that will run (`runs`). Zero for the rest.
pub fn bottom_levels(dag: &Dag, durations: &[f64], runs: &[bool]) -> Vec<f64> {
    let mut level = vec![0.0; dag.len()];
    for i in dag.order().into_iter().rev() {
        if !runs[i.index()] {
            continue;
        }
        let after = dag
            .graph
            .neighbors_directed(i, Direction::Outgoing)
            .map(|j| level[j.index()])
            .fold(0.0, f64::max);
        level[i.index()] = durations[i.index()] + after;
    }
    level
}

/// What a run is expected to take: the critical path, the work, and the wall time it cannot
/// beat on `threads` threads, max(critical path, work / threads).
#[derive(Clone, Debug, PartialEq)]
pub struct Expected {
    pub critical_path: Vec<NodeIndex>,
    pub critical_seconds: f64,
    /// Thread-seconds: each task's duration times the threads it is granted.
    pub work_seconds: f64,
    pub wall_seconds: f64,
}

pub fn expected(dag: &Dag, durations: &[f64], runs: &[bool], threads: usize) -> Expected {
    let levels = bottom_levels(dag, durations, runs);
    let threads = threads.max(1);
    let start = (0..dag.len())
        .filter(|&i| runs[i])
        .max_by(|&a, &b| levels[a].total_cmp(&levels[b]).then(b.cmp(&a)));
    let mut path = Vec::new();
    let mut at = start.map(NodeIndex::new);
    while let Some(i) = at {
        path.push(i);
        at = dag
            .graph
            .neighbors_directed(i, Direction::Outgoing)
            .filter(|j| runs[j.index()])
            .max_by(|a, b| levels[a.index()].total_cmp(&levels[b.index()]));
    }
    let critical_seconds = start.map_or(0.0, |i| levels[i]);
    let work_seconds: f64 = (0..dag.len())
        .filter(|&i| runs[i])
        .map(|i| durations[i] * dag.task(NodeIndex::new(i)).stage.threads().min(threads) as f64)
        .sum::<f64>()
        // An empty f64 sum is -0.0, which `plan --json` would print.
        + 0.0;
    Expected {
        critical_path: path,
        critical_seconds,
        work_seconds,
        wall_seconds: critical_seconds.max(work_seconds / threads as f64),
    }
}
