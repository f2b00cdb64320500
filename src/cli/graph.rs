//! `graph FILE`: the stage graph as Graphviz DOT or Mermaid.

use std::path::Path;

use anyhow::Result;

use super::{Global, GraphFormat};
use crate::engine::{Dag, FileHasher, Pipeline};

pub(super) fn graph<P: Pipeline>(
    pipeline: &P,
    global: &Global,
    file: &Path,
    format: GraphFormat,
) -> Result<()> {
    let files = FileHasher::open(global.cache.join("files.json"));
    let dag = global.load(pipeline, file, &files)?.dag;
    print!(
        "{}",
        match format {
            GraphFormat::Dot => to_dot(&dag),
            GraphFormat::Mermaid => to_mermaid(&dag),
        }
    );
    Ok(())
}

fn node_name(dag: &Dag, i: petgraph::graph::NodeIndex) -> String {
    let t = dag.task(i);
    if t.labels.len() > 1 {
        format!("{} (x{})", t.label(), t.labels.len())
    } else {
        t.label().to_string()
    }
}

/// Every edge as the short keys of its ends, producer first.
fn edges(dag: &Dag) -> impl Iterator<Item = (String, String)> + '_ {
    dag.graph.edge_indices().map(|e| {
        let (a, b) = dag.graph.edge_endpoints(e).expect("edge exists");
        (dag.task(a).key.short(), dag.task(b).key.short())
    })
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
    for (a, b) in edges(dag) {
        s.push_str(&format!("  \"{a}\" -> \"{b}\";\n"));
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
    for (a, b) in edges(dag) {
        s.push_str(&format!("  k{a} --> k{b}\n"));
    }
    s
}
