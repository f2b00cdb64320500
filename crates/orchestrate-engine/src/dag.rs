//! The task graph: every variant's stage instances, keyed and deduplicated.
//!
//! A pipeline names its stages per variant; their inputs refer to other stages of the same
//! variant by name, and an aggregate's (a sweep's report) to any variant's by label. Keys are computed in dependency order (a key needs its inputs' keys), and
//! instances with equal keys in several variants become one task: a sweep over a late stage's
//! parameter shares all its early stages.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Result, bail};
use petgraph::algo::{tarjan_scc, toposort};
use petgraph::graph::{DiGraph, NodeIndex};
use serde_json::Value as Json;

use super::files::FileHasher;
use super::key::{Key, KeyInputs, task_key};
use super::stage::{Instance, Label, Source, Stage};

/// One node: a stage instance with its key.
pub struct Task {
    pub key: Key,
    pub stage: Arc<dyn Stage>,
    pub params: Json,
    pub inputs: Vec<TaskInput>,
    /// `variant/name` of every instance this task stands for.
    pub labels: Vec<String>,
    /// The variants that publish this task's outputs as reports.
    pub published: Vec<String>,
    /// Labels whose builds stand in for this task's own history while it has none: a
    /// variant's first build is explained and timed against the instances it varies.
    pub baselines: Vec<String>,
}

impl Task {
    /// The name people see: the first label.
    pub fn label(&self) -> &str {
        &self.labels[0]
    }

    /// Its stage as the type the pipeline made it with, if it is one.
    pub fn stage_as<S: Stage>(&self) -> Option<&S> {
        let stage: &dyn std::any::Any = &*self.stage;
        stage.downcast_ref()
    }

    /// Its labels, then its baselines: where to look for the last build like it.
    pub fn history_labels(&self) -> impl Iterator<Item = &String> {
        self.labels.iter().chain(&self.baselines)
    }
}

#[derive(Clone)]
pub struct TaskInput {
    pub role: String,
    pub key: Key,
    pub from: InputFrom,
}

#[derive(Clone)]
pub enum InputFrom {
    Task(NodeIndex),
    File(PathBuf),
}

/// Edges run from an input task to the task that reads it.
pub struct Dag {
    pub graph: DiGraph<Task, ()>,
    by_key: HashMap<Key, NodeIndex>,
    by_label: HashMap<String, NodeIndex>,
}

impl Dag {
    pub fn len(&self) -> usize {
        self.graph.node_count()
    }

    pub fn is_empty(&self) -> bool {
        self.graph.node_count() == 0
    }

    pub fn task(&self, i: NodeIndex) -> &Task {
        &self.graph[i]
    }

    pub fn find(&self, key: &Key) -> Option<NodeIndex> {
        self.by_key.get(key).copied()
    }

    /// Gives each task the baselines `of` names for its labels ([`Task::baselines`]).
    pub fn set_baselines(&mut self, of: impl Fn(&str) -> Option<String>) {
        for task in self.graph.node_weights_mut() {
            task.baselines = task.labels.iter().filter_map(|l| of(l)).collect();
        }
    }

    /// Tasks in an order where every task comes after its inputs.
    pub fn order(&self) -> Vec<NodeIndex> {
        toposort(&self.graph, None).expect("the DAG was checked for cycles when built")
    }

    /// The task that stands for the instance `label` (`variant/name`).
    pub fn by_label(&self, label: &str) -> Option<NodeIndex> {
        self.by_label.get(label).copied()
    }

    /// The targets and every task they need, as a graph of its own: what `run` and `plan` do
    /// when told what to build. A target names an instance (`peg/build`), an instance in
    /// every variant (`build`, `policy.base.same-camera`), a stage kind (`sample`), a variant
    /// (`peg-crop-sweep[crop=64]`), or is a pattern over instance labels with `*` and `?`
    /// (`*/build`).
    pub fn select(&self, targets: &[String]) -> Result<Dag> {
        let mut wanted = BTreeSet::new();
        for target in targets {
            let matched: Vec<NodeIndex> = self
                .graph
                .node_indices()
                .filter(|&i| matches_target(&self.graph[i], target))
                .collect();
            if matched.is_empty() {
                bail!("{}", self.unknown_target(target));
            }
            wanted.extend(matched);
        }
        let mut keep = BTreeSet::new();
        let mut stack: Vec<NodeIndex> = wanted.into_iter().collect();
        while let Some(i) = stack.pop() {
            if keep.insert(i) {
                stack.extend(
                    self.graph
                        .neighbors_directed(i, petgraph::Direction::Incoming),
                );
            }
        }
        Ok(self.subgraph(&keep))
    }

    fn unknown_target(&self, target: &str) -> String {
        let mut names: Vec<String> = Vec::new();
        for task in self.graph.node_weights() {
            names.push(task.stage.kind().to_string());
            for label in &task.labels {
                names.push(label.clone());
                let label = Label::parse(label);
                if !label.variant.is_empty() {
                    names.push(label.variant.to_string());
                    names.push(label.name.to_string());
                }
            }
        }
        names.sort();
        names.dedup();
        let mut msg = format!(
            "no stage instance matches the target `{target}`: a target is an instance label (`{}`), an instance name, a stage kind, a variant, or a pattern with `*` and `?`",
            self.graph
                .node_weights()
                .last()
                .map(|t| t.label())
                .unwrap_or("variant/name")
        );
        if let Some(best) = crate::did_you_mean(target, names.iter().map(String::as_str)) {
            msg.push_str(&format!(" (did you mean `{best}`?)"));
        }
        msg
    }

    /// The tasks in `keep` with the edges between them; `keep` must hold every input of each.
    fn subgraph(&self, keep: &BTreeSet<NodeIndex>) -> Dag {
        let mut dag = Dag {
            graph: DiGraph::new(),
            by_key: HashMap::new(),
            by_label: HashMap::new(),
        };
        let mut moved: HashMap<NodeIndex, NodeIndex> = HashMap::new();
        for old in self.order().into_iter().filter(|i| keep.contains(i)) {
            let task = &self.graph[old];
            let inputs: Vec<TaskInput> = task
                .inputs
                .iter()
                .map(|input| TaskInput {
                    from: match &input.from {
                        InputFrom::Task(g) => InputFrom::Task(moved[g]),
                        file => file.clone(),
                    },
                    ..input.clone()
                })
                .collect();
            let new = dag.graph.add_node(Task {
                key: task.key,
                stage: Arc::clone(&task.stage),
                params: task.params.clone(),
                inputs,
                labels: task.labels.clone(),
                published: task.published.clone(),
                baselines: task.baselines.clone(),
            });
            for source in dag.graph[new]
                .inputs
                .iter()
                .filter_map(|t| match t.from {
                    InputFrom::Task(g) => Some(g),
                    InputFrom::File(_) => None,
                })
                .collect::<Vec<_>>()
            {
                dag.graph.update_edge(source, new, ());
            }
            dag.by_key.insert(task.key, new);
            for label in &task.labels {
                dag.by_label.insert(label.clone(), new);
            }
            moved.insert(old, new);
        }
        dag
    }

    /// Builds the graph from each variant's stage instances, then the aggregates' (a group
    /// like a variant, after all of them, whose inputs may name any variant's instances).
    pub fn build(
        variants: &[(String, Vec<Instance>)],
        aggregates: Option<&(String, Vec<Instance>)>,
        files: &FileHasher,
    ) -> Result<Dag> {
        let mut dag = Dag {
            graph: DiGraph::new(),
            by_key: HashMap::new(),
            by_label: HashMap::new(),
        };
        for (variant, stages) in variants.iter().chain(aggregates) {
            dag.add_variant(variant, stages, files)?;
        }
        Ok(dag)
    }

    fn add_variant(
        &mut self,
        variant: &str,
        stages: &[Instance],
        files: &FileHasher,
    ) -> Result<()> {
        let label = |name: &str| Label::new(variant, name).to_string();
        let mut local: DiGraph<usize, ()> = DiGraph::new();
        let mut by_name: HashMap<&str, NodeIndex> = HashMap::new();
        for (i, s) in stages.iter().enumerate() {
            if by_name.insert(s.name.as_str(), local.add_node(i)).is_some() {
                bail!("two stages are named `{}`", label(&s.name));
            }
        }
        let declared: Vec<_> = stages.iter().map(|s| s.stage.inputs()).collect();
        for (i, inputs) in declared.iter().enumerate() {
            for input in inputs {
                if let Source::Task(from) = &input.source {
                    let Some(&j) = by_name.get(from.as_str()) else {
                        let mut msg = format!(
                            "stage `{}` takes its input `{}` from stage `{from}`, which is not defined",
                            label(&stages[i].name),
                            input.role
                        );
                        let names = stages.iter().map(|s| s.name.as_str());
                        if let Some(best) = crate::did_you_mean(from, names) {
                            msg.push_str(&format!(" (did you mean `{best}`?)"));
                        }
                        bail!(msg);
                    };
                    local.add_edge(j, NodeIndex::new(i), ());
                }
            }
        }
        let order = match toposort(&local, None) {
            Ok(order) => order,
            Err(_) => bail!(
                "the stages form a cycle: {}",
                describe_cycle(&local, stages, &label)
            ),
        };
        let mut global: Vec<Option<NodeIndex>> = vec![None; stages.len()];
        for local_index in order {
            let i = local[local_index];
            let stage = &stages[i].stage;
            let mut inputs = Vec::new();
            for input in &declared[i] {
                let (key, from) = match &input.source {
                    Source::Task(name) => {
                        let g = global[by_name[name.as_str()].index()]
                            .expect("inputs come first in topological order");
                        (self.graph[g].key, InputFrom::Task(g))
                    }
                    Source::Label(name) => {
                        let Some(&g) = self.by_label.get(name) else {
                            bail!(
                                "stage `{}` takes its input `{}` from `{name}`, which no variant defines",
                                label(&stages[i].name),
                                input.role
                            );
                        };
                        (self.graph[g].key, InputFrom::Task(g))
                    }
                    Source::File(path) => {
                        let key = files.key(path).map_err(|e| {
                            anyhow::anyhow!(
                                "stage `{}`, input `{}`: {e:#}",
                                label(&stages[i].name),
                                input.role
                            )
                        })?;
                        (key, InputFrom::File(path.clone()))
                    }
                };
                inputs.push(TaskInput {
                    role: input.role.clone(),
                    key,
                    from,
                });
            }
            let params = stage.params();
            let input_keys: Vec<(String, Key)> =
                inputs.iter().map(|t| (t.role.clone(), t.key)).collect();
            let key = task_key(&KeyInputs {
                kind: stage.kind(),
                version: stage.version(),
                params: &params,
                inputs: &input_keys,
            });
            let node = match self.by_key.get(&key) {
                Some(&existing) => {
                    self.graph[existing].labels.push(label(&stages[i].name));
                    if stages[i].publish {
                        self.graph[existing].published.push(variant.to_string());
                    }
                    existing
                }
                None => {
                    let sources: Vec<NodeIndex> = inputs
                        .iter()
                        .filter_map(|t| match t.from {
                            InputFrom::Task(g) => Some(g),
                            InputFrom::File(_) => None,
                        })
                        .collect();
                    let node = self.graph.add_node(Task {
                        key,
                        stage: Arc::clone(stage),
                        params,
                        inputs,
                        labels: vec![label(&stages[i].name)],
                        published: if stages[i].publish {
                            vec![variant.to_string()]
                        } else {
                            Vec::new()
                        },
                        baselines: Vec::new(),
                    });
                    for source in sources {
                        self.graph.update_edge(source, node, ());
                    }
                    self.by_key.insert(key, node);
                    node
                }
            };
            global[i] = Some(node);
            self.by_label.insert(label(&stages[i].name), node);
        }
        Ok(())
    }
}

fn matches_target(task: &Task, target: &str) -> bool {
    if task.stage.kind() == target {
        return true;
    }
    let pattern = wildmatch::WildMatch::new(target);
    task.labels.iter().any(|label| {
        let Label { variant, name } = Label::parse(label);
        label == target || variant == target || name == target || pattern.matches(label)
    })
}

fn describe_cycle(
    local: &DiGraph<usize, ()>,
    stages: &[Instance],
    label: &dyn Fn(&str) -> String,
) -> String {
    let cycle = tarjan_scc(local)
        .into_iter()
        .find(|scc| scc.len() > 1 || local.contains_edge(scc[0], scc[0]))
        .unwrap_or_default();
    let mut names: Vec<String> = cycle
        .iter()
        .map(|n| label(&stages[local[*n]].name))
        .collect();
    names.reverse();
    if let Some(first) = names.first().cloned() {
        names.push(first);
    }
    names.join(" -> ")
}
