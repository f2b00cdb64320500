//! An assembly built as a robot would build it: episode k takes frame k of every step's
//! evaluation set, in assembly order, and places each part into the scene the earlier ones
//! made (each step's robot check stands in its place scene with the earlier parts at their
//! assembled poses, where a successful place leaves them). An episode succeeds only when every
//! step does; at its first failing step it stops, and the parts after it are never placed.

use std::collections::BTreeMap;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::{Criterion, Rate, Trial};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Each step's frame, in assembly order.
    pub frames: Vec<u64>,
    /// How many parts it placed before it stopped (all of them when it succeeded).
    pub placed: usize,
    /// The step it stopped at, none when it built the whole assembly.
    pub failed_at: Option<String>,
}

/// The episodes of one model on one set, under one criterion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episodes {
    /// Whole assemblies built.
    pub assembly: Rate,
    /// Per step, in order: the episodes it succeeded in among those that reached it.
    pub steps: Vec<(String, Rate)>,
    /// Episodes by the step they stopped at.
    pub failed_at: BTreeMap<String, usize>,
    pub episodes: Vec<Episode>,
}

/// Chains the steps' trials, `(step, trials)` in assembly order, frame by frame: the k-th
/// trial of every step makes episode k.
pub fn episodes(steps: &[(String, Vec<Trial>)], criterion: Criterion) -> Result<Episodes> {
    let Some((_, first)) = steps.first() else {
        bail!("an assembly needs at least one step");
    };
    if let Some((name, t)) = steps.iter().find(|(_, t)| t.len() != first.len()) {
        bail!(
            "step `{name}` has {} trials, step `{}` {}: episodes pair frame k of every step",
            t.len(),
            steps[0].0,
            first.len()
        );
    }
    let mut reached = vec![0usize; steps.len()];
    let mut succeeded = vec![0usize; steps.len()];
    let mut failed_at = BTreeMap::new();
    let episodes: Vec<Episode> = (0..first.len())
        .map(|k| {
            let mut placed = 0;
            let mut failed = None;
            for (i, (name, trials)) in steps.iter().enumerate() {
                reached[i] += 1;
                let v = trials[k].verdict(criterion);
                if v.pick && v.place {
                    succeeded[i] += 1;
                    placed += 1;
                } else {
                    *failed_at.entry(name.clone()).or_insert(0) += 1;
                    failed = Some(name.clone());
                    break;
                }
            }
            Episode {
                frames: steps.iter().map(|(_, t)| t[k].frame).collect(),
                placed,
                failed_at: failed,
            }
        })
        .collect();
    let built = episodes.iter().filter(|e| e.failed_at.is_none()).count();
    Ok(Episodes {
        assembly: Rate::new(built, episodes.len()),
        steps: steps
            .iter()
            .enumerate()
            .map(|(i, (name, _))| (name.clone(), Rate::new(succeeded[i], reached[i])))
            .collect(),
        failed_at,
        episodes,
    })
}

#[cfg(test)]
mod tests {
    use super::super::Verdict;
    use super::*;

    fn trial(frame: u64, ok: bool) -> Trial {
        let verdict = Verdict {
            pick: ok,
            place: ok,
            failed: None,
            cause: None,
            reason: None,
        };
        Trial {
            frame,
            grasp: None,
            quality: None,
            t_world_tcp: None,
            width: None,
            verdicts: Criterion::all()
                .into_iter()
                .map(|c| (c, verdict.clone()))
                .collect(),
        }
    }

    #[test]
    fn an_episode_fails_at_its_first_failing_step_and_places_nothing_after_it() {
        let steps = vec![
            (
                "block".to_string(),
                vec![trial(1000, true), trial(1001, true), trial(1002, false)],
            ),
            (
                "peg".to_string(),
                vec![trial(1000, false), trial(1001, true), trial(1002, true)],
            ),
            (
                "collar".to_string(),
                vec![trial(1000, true), trial(1001, true), trial(1002, true)],
            ),
        ];
        let e = episodes(&steps, Criterion::GEOMETRIC).unwrap();
        assert_eq!(e.assembly.successes, 1);
        assert_eq!(e.assembly.trials, 3);
        let placed: Vec<usize> = e.episodes.iter().map(|x| x.placed).collect();
        assert_eq!(placed, [1, 3, 0]);
        assert_eq!(e.episodes[0].failed_at.as_deref(), Some("peg"));
        // The collar succeeded alone in episode 0, but it was never reached there.
        assert_eq!(e.steps[2].1.successes, 1);
        assert_eq!(e.steps[2].1.trials, 1);
        assert_eq!(e.steps[1].1.trials, 2);
        assert_eq!(e.failed_at["block"], 1);
        let short = vec![
            steps[0].clone(),
            ("peg".to_string(), vec![trial(1000, true)]),
        ];
        assert!(episodes(&short, Criterion::GEOMETRIC).is_err());
    }
}
