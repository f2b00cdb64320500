//! The registry of stage kinds: each kind's name, as its stage's `kind()` returns it, with what
//! `show` and `runs` read from its artifacts. `show`'s findings and `runs`' figures dispatch
//! through it, `executor.resources` is checked against it, and `tests/digests.rs` asks for a
//! recorded digest of every kind in it. A new kind is one line here.

use std::path::Path;

use anyhow::Result;

use super::{
    build, corpus, episodes, evaluate, finetune, isolation, label, policy, render, report, sample,
    sweep, train,
};

/// What a built artifact found, in sentences.
pub type Findings = fn(&Path) -> Result<Vec<String>>;
/// The figures a run of it is tabled by (`orchestrate runs`).
pub type Metrics = fn(&Path) -> Result<Vec<(String, String)>>;

/// A stage kind.
pub struct Kind {
    pub name: &'static str,
    /// Where a kind's findings are read where it is published instead (reports, the corpus),
    /// none.
    pub findings: Option<Findings>,
    pub metrics: Option<Metrics>,
}

const fn kind(name: &'static str, findings: Option<Findings>, metrics: Option<Metrics>) -> Kind {
    Kind {
        name,
        findings,
        metrics,
    }
}

/// Every stage kind, in the pipeline's order.
pub const KINDS: &[Kind] = &[
    kind(corpus::KIND, None, None),
    kind(train::KIND, Some(finetune::findings), None),
    kind(sample::KIND, Some(sample::findings), None),
    kind(label::KIND, Some(label::findings), None),
    kind(isolation::KIND, Some(isolation::findings), None),
    kind(render::KIND, Some(render::findings), None),
    kind(build::KIND, Some(build::findings), None),
    kind(build::MERGE_KIND, Some(build::findings), None),
    kind(finetune::KIND, Some(finetune::findings), None),
    kind(policy::KIND, Some(policy::findings), None),
    kind(evaluate::KIND, Some(evaluate::findings), None),
    kind(report::KIND, None, Some(report::metrics)),
    kind(episodes::KIND, None, Some(episodes::metrics)),
    kind(sweep::KIND, None, None),
];

/// The kind of this name, if there is one.
pub fn by_name(name: &str) -> Option<&'static Kind> {
    KINDS.iter().find(|k| k.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_registered_once() {
        let mut names: Vec<&str> = KINDS.iter().map(|k| k.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), KINDS.len());
        assert!(by_name("build").is_some_and(|k| k.findings.is_some()));
        assert!(by_name("report").is_some_and(|k| k.metrics.is_some()));
        assert!(by_name("finetun").is_none());
    }
}
