//! `isolation`: a step's pick grasps labelled in its place scene against the same grasps
//! labelled with the part alone in its assembled pose (`grasp::order`): what modelling the
//! part in isolation, as the paper's GraspIt! setup does, gets wrong at the place.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

use super::label::LabelOutput;
use crate::artifact::Record;
use crate::engine::{Context, Declared, Output, Produces, Stage, Upstream};
use crate::grasp::order::{OrderCost, order_cost};

/// This stage kind's name (`stages::kinds`).
pub const KIND: &str = "isolation";

/// `isolation.json` and its one-row table `isolation.md`.
pub struct IsolationOutput {
    dir: PathBuf,
}

impl Output for IsolationOutput {
    fn at(dir: &Path) -> Self {
        IsolationOutput {
            dir: dir.to_path_buf(),
        }
    }
}

impl IsolationOutput {
    const RECORD: Record<OrderCost> = Record::new(
        "isolation.json",
        "the isolation comparison of a step's labels",
    );
    const TABLE: &'static str = "isolation.md";

    pub fn cost(&self) -> Result<OrderCost> {
        Self::RECORD.read(&self.dir)
    }

    /// The table, as Markdown.
    pub fn table(&self) -> Result<String> {
        let path = self.dir.join(Self::TABLE);
        std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read the isolation table {}", path.display()))
    }
}

/// What `show` says of an isolation artifact.
pub fn findings(out: &Path) -> Result<Vec<String>> {
    Ok(vec![IsolationOutput::at(out).cost()?.sentence()])
}

/// No parameters: what it compares is all in its inputs.
#[derive(Declared)]
pub struct IsolationStage {
    /// The labels made in the place scene, and with the part alone.
    #[key(input)]
    pub in_scene: Upstream<LabelOutput>,
    #[key(input)]
    pub alone: Upstream<LabelOutput>,
}

impl Produces for IsolationStage {
    type Output = IsolationOutput;
}

/// The table's head; [`row`] gives a step's line under it.
pub const HEAD: &str = "| step | pick grasps | valid alone | valid in the scene | taken away by the \
scene (95% CI) | valid only in the scene |\n|---|---|---|---|---|---|\n";

/// What [`HEAD`]'s columns mean, printed under the table.
pub const LEGEND: &str = "*Taken away*: of the grasps valid with the part alone, the share the \
place scene makes invalid (the fixture or an earlier part in the way of the fingers, the hand or \
the arm). *Valid only in the scene*: grasps labelled valid in the scene but not alone; nothing a \
scene adds can make a grasp valid, so these come from sampling (a matching place grasp found in \
one scene's sample and not the other's) and are 0 under `label.method: feasibility`.\n\n";

/// A step's comparison as a row of [`HEAD`]'s table.
pub fn row(step: &str, c: &OrderCost) -> String {
    let t = &c.taken_away;
    format!(
        "| {step} | {} | {} | {} | {:.2} [{:.2}, {:.2}] ({}/{}) | {} |\n",
        c.pick_grasps,
        c.valid_alone,
        c.valid_in_scene,
        t.rate,
        t.ci95[0],
        t.ci95[1],
        t.successes,
        t.trials,
        c.valid_only_in_scene
    )
}

impl Stage for IsolationStage {
    fn kind(&self) -> &'static str {
        KIND
    }
    fn expected_seconds(&self) -> f64 {
        0.01
    }
    fn version(&self) -> u32 {
        1
    }
    fn outputs(&self) -> Vec<String> {
        vec![
            IsolationOutput::RECORD.declared(),
            IsolationOutput::TABLE.to_string(),
        ]
    }
    fn run(&self, ctx: &mut Context) -> Result<()> {
        let in_scene = ctx.read(&self.in_scene)?.labels()?;
        let alone = ctx.read(&self.alone)?.labels()?;
        let cost = order_cost(&in_scene, &alone);
        ctx.log(cost.sentence());
        let out = ctx.out_dir();
        std::fs::write(
            out.join(IsolationOutput::TABLE),
            format!("{HEAD}{}", row("this step", &cost)),
        )?;
        IsolationOutput::RECORD.write(out, &cost)
    }
}
