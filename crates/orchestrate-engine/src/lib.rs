//! The engine: a content-addressed DAG of cached stages, in the vocabulary of "Build Systems
//! à la Carte" (Mokhov, Mitchell, Peyton Jones).
//!
//! - a *task* ([`dag::Task`]) is a stage instance: a [`stage::Stage`] with its parameters
//!   bound and its inputs wired;
//! - its *key* ([`key::Key`]) is blake3 over the stage kind, version, declared parameters and
//!   the keys of its inputs (other tasks' keys, input files' content hashes);
//! - the *store* ([`store::Store`]) maps keys to finished artifacts in the cache folder;
//! - the *rebuilder* ([`rebuild`]) decides per task: stored under its key, or to run (and why);
//! - the *scheduler* ([`scheduler`]) runs what is out of date, in parallel, in dependency order,
//!   through an [`Executor`]: [`Local`], the threads of this process, or one from outside
//!   the engine (the Slurm executor, `orchestrate::slurm`, which the engine does not know);
//! - the *trace* ([`trace::Manifest`]) records how each artifact was made.
//!
//! The engine knows nothing of grasps or cameras: stages are adapters supplied by a
//! [`stage::Pipeline`].

pub mod build;
pub mod critical;
pub mod dag;
pub mod declared;
pub mod events;
pub mod files;
pub mod key;
pub mod rebuild;
pub mod scheduler;
pub mod stage;
pub mod store;
pub mod text;
pub mod trace;

pub use dag::{Dag, Task};
pub use declared::{Declared, Inputs};
pub use files::FileHasher;
pub use key::Key;
/// The derive of [`stage::Declared`], under the trait's name as serde's derives are.
pub use orchestrate_derive::Declared;
pub use rebuild::{Decision, Reason};
pub use scheduler::{Executor, Local, Observer, Options, Outcome, Outcomes, Quiet};
pub use stage::{
    Context, Input, Instance, Label, Output, Pipeline, Produced, Produces, Reservation, Source,
    Stage, Upstream,
};
pub use store::Store;
pub use text::did_you_mean;

use petgraph::graph::NodeIndex;

/// The rebuilder's decision for every task, in dependency order.
pub fn plan(dag: &Dag, store: &Store) -> Vec<(NodeIndex, Decision)> {
    dag.order()
        .into_iter()
        .map(|i| (i, rebuild::decide(store, dag.task(i))))
        .collect()
}
