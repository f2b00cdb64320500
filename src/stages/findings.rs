//! What a built stage found, in sentences: `orchestrate show KEY` prints them, and the stages
//! log the same ones, so a person reads counts and rates rather than records.

use std::path::Path;

use anyhow::Result;

use crate::engine::Output;

use super::build::{BuildOutput, BuildRecord};
use super::evaluate::EvaluationOutput;
use super::label::LabelOutput;
use super::render::{FramesRecord, RenderOutput};
use super::sample::SampleOutput;
use crate::evaluate::{Rate, Rates};
use crate::grasp::record::{LabelCounts, SceneGrasps};
use crate::model::job::{PlansOutput, TrainedOutput};

/// The findings of an artifact of stage kind `kind` from its output folder; none for kinds
/// whose outputs are read elsewhere (reports, the corpus).
pub fn findings(kind: &str, out: &Path) -> Result<Vec<String>> {
    Ok(match kind {
        "sample" => sampled(&SampleOutput::at(out).grasps()?),
        "label" => vec![labelled(&LabelOutput::at(out).labels()?.counts)],
        "render" => vec![rendered(&RenderOutput::at(out).record()?)],
        "build" => built(&BuildOutput::at(out).record()?),
        "finetune" | "train" => trained(&TrainedOutput::at(out))?,
        "policy" => {
            let p = PlansOutput::at(out).plans()?;
            let planned = p.frames.iter().filter(|f| f.plan.is_some()).count();
            vec![format!(
                "{planned} of {} frames planned; mixture fits that fell back: {} (in {} frames)",
                p.frames.len(),
                p.fallbacks,
                p.frames_with_fallbacks
            )]
        }
        "evaluate" => {
            let s = EvaluationOutput::at(out).record()?.summary;
            let mut lines = vec![
                format!("geometric: {}", rates(&s.geometric)),
                format!("physical:  {}", rates(&s.physical)),
            ];
            if let Some(q) = s.quality {
                lines.push(format!(
                    "quality of the chosen grasps: mean {:.3}, {:.3} to {:.3}",
                    q.mean, q.min, q.max
                ));
            }
            lines
        }
        _ => Vec::new(),
    })
}

pub fn sampled(g: &SceneGrasps) -> Vec<String> {
    let sum =
        |f: fn(&crate::grasp::sampler::SampleStats) -> usize| g.runs.iter().map(f).sum::<usize>();
    vec![format!(
        "scene `{}`: {} grasps kept in {} runs; of {} candidates, {} antipodal, {} with a \
         collision-free approach",
        g.scene,
        g.grasps.len(),
        g.runs.len(),
        sum(|s| s.candidates),
        sum(|s| s.antipodal),
        sum(|s| s.collision_free),
    )]
}

pub fn labelled(c: &LabelCounts) -> String {
    let kept = c.pick_sampled - c.pick_duplicates_dropped;
    format!(
        "{} pick grasps ({} near-duplicates dropped), {} place grasps; {} of the {kept} kept \
         pick grasps valid ({:.0}%)",
        c.pick_sampled,
        c.pick_duplicates_dropped,
        c.place_sampled,
        c.valid,
        percent(c.valid, kept)
    )
}

pub fn rendered(r: &FramesRecord) -> String {
    format!(
        "{} frames with the part in view, {} without; {} labelled grasps in them ({} out of \
         view, {} hidden)",
        r.frames.len(),
        r.invisible_frames.len(),
        r.grasps.projected,
        r.grasps.out_of_view,
        r.grasps.hidden
    )
}

pub fn built(b: &BuildRecord) -> Vec<String> {
    let d = &b.dataset;
    let mut lines = vec![format!(
        "{} frames, {} grasps in them: {} datapoints, {} positive ({:.2}%); {} to train, {} to \
         validate",
        b.frames,
        b.grasps,
        d.datapoints,
        d.positives,
        100.0 * d.positive_rate,
        d.train,
        d.val
    )];
    if let Some(depths) = &b.depths {
        lines.push(format!(
            "depth datapoints: {}, of which the hand holds the part in {}, {} of these clear of \
             the place scene, and {} are valid",
            depths.datapoints, depths.held, depths.held_and_placeable, depths.positives
        ));
    }
    lines
}

fn trained(out: &TrainedOutput) -> Result<Vec<String>> {
    let curves = out.curves()?;
    let Some(last) = curves.epochs.last() else {
        return Ok(vec!["no epoch recorded".into()]);
    };
    let v = &last.val;
    let auc = v
        .roc_auc
        .map_or("undefined (one class)".to_string(), |a| format!("{a:.3}"));
    Ok(vec![format!(
        "after epoch {} on {} datapoints: validation loss {:.3}, balanced accuracy {:.3}, ROC \
         AUC {auc} ({} validation datapoints)",
        last.epoch, curves.train_size, v.loss, v.balanced_accuracy, curves.val_size
    )])
}

fn rates(r: &Rates) -> String {
    let one = |name: &str, rate: &Rate| {
        format!(
            "{name} {:.2} ({}/{}, 95% [{:.2}, {:.2}])",
            rate.rate, rate.successes, rate.trials, rate.ci95[0], rate.ci95[1]
        )
    };
    format!(
        "{}, {}, {}",
        one("task", &r.task),
        one("pick", &r.pick),
        one("place", &r.place)
    )
}

fn percent(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn label_counts_read_as_a_sentence() {
        let c = LabelCounts {
            pick_sampled: 30,
            pick_duplicates_dropped: 8,
            place_sampled: 200,
            valid: 4,
            invalid: 18,
        };
        assert_eq!(
            labelled(&c),
            "30 pick grasps (8 near-duplicates dropped), 200 place grasps; 4 of the 22 kept pick \
             grasps valid (18%)"
        );
    }
}
