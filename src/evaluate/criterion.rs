//! The criteria as data: a criterion is a name with a [`Judge`] behind it, registered once in
//! [`JUDGES`](super::JUDGES); trials and summaries hold their verdicts in maps by criterion, and every table,
//! plot, sheet, sweep and episode iterates [`Criterion::all`], so a new criterion is its judge's
//! module and one line in that list. A judge from outside the crate (a test's, a study's)
//! joins with [`register`].

use std::collections::BTreeSet;
use std::sync::{LazyLock, Mutex, RwLock};

use anyhow::Result;
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use super::{Evaluator, JUDGES, OnFrame, Verdict, Verdicts};
use crate::dynamics::Sample;
use crate::robot::pick_place::PickPlaceOutcome;

/// A way of judging a trial, by its name: the key in `trials.json` and `summary.json`, the word
/// after "Task, " in the tables. Criteria order as their judges are registered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Criterion(&'static str);

impl Criterion {
    /// The paper's: collisions and reachability only.
    pub const GEOMETRIC: Criterion = Criterion("geometric");
    /// The geometric criterion after the closed hand holds the part.
    pub const PHYSICAL: Criterion = Criterion("physical");
    /// The pick, the carry and the insertion simulated with contacts.
    pub const DYNAMIC: Criterion = Criterion("dynamic");
    /// The criterion closest to what a robot meets: an assembly's recorded episodes are the
    /// robot's under it.
    pub const EXECUTED: Criterion = Criterion::DYNAMIC;

    /// A criterion named by its judge (a `const`, so that it can name one of its own).
    pub const fn named(name: &'static str) -> Criterion {
        Criterion(name)
    }

    pub fn name(self) -> &'static str {
        self.0
    }

    /// Every registered criterion, in the order tables show them.
    pub fn all() -> Vec<Criterion> {
        judges().iter().map(|j| j.criterion()).collect()
    }

    /// Where it is registered; one read back from a file that no judge of this build names
    /// comes after every registered one.
    fn rank(self) -> usize {
        // Read in place: every map by criterion compares through this.
        REGISTRY
            .read()
            .expect("the judges' registry")
            .iter()
            .position(|j| j.criterion() == self)
            .unwrap_or(usize::MAX)
    }
}

impl PartialOrd for Criterion {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Criterion {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.rank(), self.0).cmp(&(other.rank(), other.0))
    }
}

impl Serialize for Criterion {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0)
    }
}

impl<'de> Deserialize<'de> for Criterion {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Ok(Criterion::all()
            .into_iter()
            .find(|c| c.0 == name)
            .unwrap_or_else(|| Criterion(intern(name))))
    }
}

/// A name read back that no judge registers (an artifact of a build with another criterion),
/// kept once for the life of the process.
fn intern(name: String) -> &'static str {
    static NAMES: LazyLock<Mutex<BTreeSet<&'static str>>> = LazyLock::new(Default::default);
    let mut names = NAMES.lock().expect("the interned names");
    match names.get(name.as_str()) {
        Some(n) => n,
        None => {
            let n: &'static str = Box::leak(name.into_boxed_str());
            names.insert(n);
            n
        }
    }
}

/// What a judge sees of a trial: the grasp on the part in the frame's pick scene, the width the
/// pads stop at, and the robot's geometric check of it (the motion every criterion shares).
pub struct Grasp<'a> {
    pub t_object_tcp: &'a Pose3,
    pub width: f64,
    pub outcome: &'a PickPlaceOutcome,
    pub on: &'a OnFrame<'a>,
}

/// A trial judged by one criterion, with the bodies over time where it was simulated.
pub struct Judgement {
    pub verdict: Verdict,
    pub samples: Vec<Sample>,
}

impl From<Verdict> for Judgement {
    fn from(verdict: Verdict) -> Self {
        Judgement {
            verdict,
            samples: Vec::new(),
        }
    }
}

/// One criterion's judge.
pub trait Judge: Send + Sync {
    fn criterion(&self) -> Criterion;

    /// Whether an evaluation judges by it: the dynamic criterion needs its physics.
    fn applies(&self, evaluator: &Evaluator) -> bool {
        let _ = evaluator;
        true
    }

    /// The grasp's verdict, given the verdicts of the criteria registered before this one.
    fn judge(&self, grasp: &Grasp, before: &Verdicts) -> Result<Judgement>;
}

static REGISTRY: LazyLock<RwLock<Vec<&'static dyn Judge>>> =
    LazyLock::new(|| RwLock::new(JUDGES.to_vec()));

/// Every registered judge, built-in first.
pub fn judges() -> Vec<&'static dyn Judge> {
    REGISTRY.read().expect("the judges' registry").clone()
}

/// Adds a judge after the registered ones, for the rest of the process: every evaluation then
/// judges by it (and its key says so), and every output shows it.
pub fn register(judge: &'static dyn Judge) {
    let mut judges = REGISTRY.write().expect("the judges' registry");
    if judges.iter().all(|j| j.criterion() != judge.criterion()) {
        judges.push(judge);
    }
}

/// The criteria registered beyond the built-in ones, by name: empty unless a judge joined with
/// [`register`], and then part of an evaluation's key.
pub fn registered_beyond_built_in() -> Vec<&'static str> {
    judges()
        .iter()
        .skip(JUDGES.len())
        .map(|j| j.criterion().name())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_order_as_registered_and_read_back_by_name() {
        assert_eq!(
            Criterion::all()[..3],
            [
                Criterion::GEOMETRIC,
                Criterion::PHYSICAL,
                Criterion::DYNAMIC
            ]
        );
        assert!(Criterion::GEOMETRIC < Criterion::PHYSICAL);
        assert!(Criterion::PHYSICAL < Criterion::DYNAMIC);
        let json = serde_json::to_string(&Criterion::all()[..3]).unwrap();
        assert_eq!(json, r#"["geometric","physical","dynamic"]"#);
        let back: Vec<Criterion> = serde_json::from_str(&json).unwrap();
        assert_eq!(back, Criterion::all()[..3]);
        // A name no judge registers sorts after every registered one.
        let other: Criterion = serde_json::from_str(r#""lost""#).unwrap();
        assert_eq!(other.name(), "lost");
        assert!(Criterion::DYNAMIC < other);
    }
}
