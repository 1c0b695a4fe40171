//! The `Prior` record: a (goal, trajectory) pair taken from an explored graph.

use std::fmt::Write as _;

use sage_graph::{Action, LaunchOverlay, ScreenId};
use serde::{Deserialize, Serialize};

/// Version of the `priors.jsonl` record format.
pub const PRIOR_FORMAT_VERSION: u32 = 1;

/// One step of a prior: an executed edge of the graph, described in words.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PriorStep {
    /// Index of the transition in the graph (its position in `graph.json`'s `transitions`).
    pub edge: u32,
    /// Screen before the step.
    pub from: ScreenId,
    /// Screen after the step.
    pub to: ScreenId,
    /// The action performed.
    pub action: Action,
    /// Pre-state description, e.g. "On the Settings screen".
    pub pre: String,
    /// Action description, e.g. "tap \"Notifications\"".
    pub act: String,
    /// Post-state description, e.g. "the Notifications screen opens".
    pub post: String,
    /// The overlays the step passed through (the mid-path overlay rule,
    /// `sage_explore::pass_overlays`): when the exploration met a promo or a system dialog
    /// after this action, `edge` lands on the first of them, each is dismissed by its
    /// recorded transition, and the last dismissal lands on `to`. Empty (and left out of
    /// the file) for a step whose edge lands on `to` itself.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overlays: Vec<LaunchOverlay>,
}

/// A (goal, trajectory) prior.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Prior {
    /// Record format version ([`PRIOR_FORMAT_VERSION`]).
    pub format_version: u32,
    /// Stable id, unique within a priors file.
    pub id: String,
    /// The goal this path achieves, in words.
    pub goal: String,
    /// The steps, in order.
    pub steps: Vec<PriorStep>,
    /// The steps' texts joined, as an agent reads them.
    pub text: String,
    /// Screen ids along the path: `steps[0].from`, then each step's `to`.
    pub path: Vec<ScreenId>,
    /// The app package.
    pub app: String,
    /// The graph the prior was taken from (file name or id).
    pub graph: String,
}

impl PriorStep {
    /// The screen the step's recorded edge lands on: the first overlay passed through,
    /// else `to`.
    pub fn edge_target(&self) -> ScreenId {
        self.overlays.first().map_or(self.to, |o| o.screen)
    }

    /// The step as one sentence, numbered from 1: `2. On the Settings screen, tap
    /// "Notifications"; the Notifications screen opens.`
    pub fn sentence(&self, index: usize) -> String {
        format!("{}. {}, {}; {}.", index + 1, self.pre, self.act, self.post)
    }
}

impl Prior {
    /// A prior of the current format version; `text` and `path` are derived from `steps`.
    pub fn new(
        id: String,
        goal: String,
        steps: Vec<PriorStep>,
        app: String,
        graph: String,
    ) -> Self {
        let text = Self::join_steps(&steps);
        let path = Self::path_of(&steps);
        Prior {
            format_version: PRIOR_FORMAT_VERSION,
            id,
            goal,
            steps,
            text,
            path,
            app,
            graph,
        }
    }

    /// The steps' sentences ([`PriorStep::sentence`]), one per line.
    pub fn join_steps(steps: &[PriorStep]) -> String {
        let mut out = String::with_capacity(steps.len() * 96);
        for (i, s) in steps.iter().enumerate() {
            if i > 0 {
                out.push('\n');
            }
            let _ = write!(out, "{}. {}, {}; {}.", i + 1, s.pre, s.act, s.post);
        }
        out
    }

    /// `steps[0].from`, then each step's `to`; empty for no steps.
    pub fn path_of(steps: &[PriorStep]) -> Vec<ScreenId> {
        let mut path = Vec::with_capacity(steps.len() + 1);
        if let Some(first) = steps.first() {
            path.push(first.from);
        }
        path.extend(steps.iter().map(|s| s.to));
        path
    }

    /// Recomputes `text` and `path` after `steps` changed.
    pub fn refresh(&mut self) {
        self.text = Self::join_steps(&self.steps);
        self.path = Self::path_of(&self.steps);
    }

    /// The screen the prior ends at.
    pub fn endpoint(&self) -> Option<ScreenId> {
        self.steps.last().map(|s| s.to)
    }

    /// The transition indices of the steps, in order.
    pub fn edges(&self) -> impl Iterator<Item = u32> + '_ {
        self.steps.iter().map(|s| s.edge)
    }

    /// What a retriever indexes: the goal, then the text.
    pub fn search_text(&self) -> String {
        format!("{}\n{}", self.goal, self.text)
    }
}
