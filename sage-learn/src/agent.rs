//! The learned agent behind the [`Agent`] seam: it answers in the dataset's response
//! format, so the standard parser and scorers read it like any model.

use std::fmt::Write as _;
use std::sync::{Arc, Mutex};

use sage_eval::{Agent, ModelInput, render_decision, render_tool_call};
use sage_graph::Screen;
use sage_perturb::Reliability;

use crate::example::Example;
use crate::features::featurize;
use crate::model::Model;

/// A trained [`Model`] answering steps.
#[derive(Clone, Debug)]
pub struct LearnedAgent {
    model: Arc<Model>,
    name: String,
    trace: Option<Arc<Mutex<Vec<serde_json::Value>>>>,
}

impl LearnedAgent {
    /// The agent of `model`, named `learned-<regime>` in reports.
    pub fn new(model: Arc<Model>) -> Self {
        let name = format!("learned-{}", model.config.regime);
        LearnedAgent {
            model,
            name,
            trace: None,
        }
    }

    /// Records every step answered through [`Agent::respond`] into `sink` (goal,
    /// history, the prior's goal, the screen's element count, the response): the
    /// episode log of an online run. Clones share the sink.
    pub fn with_trace(mut self, sink: Arc<Mutex<Vec<serde_json::Value>>>) -> Self {
        self.trace = Some(sink);
        self
    }

    /// Names the agent in reports.
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The response to one step as a dataset target is written: `Thought:`,
    /// `Decision:` (regime `sage`, when a prior is shown), `Action:`, tool call.
    pub fn answer(&self, ex: &Example) -> sage_eval::Result<String> {
        let regime = self.model.config.regime;
        let mut ex = ex.clone();
        if !regime.reads_prior() {
            ex.prior = None;
        }
        let f = featurize(&ex);
        let pred = self
            .model
            .predict_full(&f)
            .map_err(|e| sage_eval::EvalError::Agent {
                agent: self.name.clone(),
                message: e.to_string(),
            })?;
        let rel = pred.reliability;
        let (tool, text) = f.candidates[pred.best].render(&ex);
        let mut out = String::with_capacity(256);
        let decision = match (&ex.prior, regime.states_decision()) {
            (Some(p), true) => {
                let k = (0..3).fold(0, |b, i| if rel[i] > rel[b] { i } else { b });
                let r = Reliability::ALL[k];
                // FOLLOW trusts every step and IGNORE none, as the dataset's answers
                // state them; PARTIAL lists the steps the learned trust head keeps.
                let trusted: Vec<usize> = match r {
                    Reliability::Follow => (0..p.steps.len()).collect(),
                    Reliability::Partial => (0..p.steps.len())
                        .filter(|&j| pred.trust.get(j).is_some_and(|t| *t > 0.5))
                        .collect(),
                    Reliability::Ignore => Vec::new(),
                };
                Some((r, trusted, rel[k]))
            }
            _ => None,
        };
        out.push_str("Thought: ");
        match &decision {
            Some((r, _, p)) => {
                let _ = writeln!(
                    out,
                    "The learned reliability head says {} (p = {p:.2}).",
                    r.as_str()
                );
            }
            None if ex.prior.is_some() => out.push_str("The prior is read as given.\n"),
            None => out.push_str("No prior is used.\n"),
        }
        if let Some((r, trusted, _)) = &decision {
            out.push_str(&render_decision(*r, trusted));
            out.push('\n');
        }
        out.push_str("Action: ");
        out.push_str(&text);
        out.push('\n');
        out.push_str(&render_tool_call(&tool));
        Ok(out)
    }
}

impl Agent for LearnedAgent {
    fn name(&self) -> &str {
        &self.name
    }

    fn respond(&mut self, input: &ModelInput, screen: &Screen) -> sage_eval::Result<String> {
        let ex = Example::from_input(input, screen);
        let response = self.answer(&ex)?;
        if let Some(sink) = &self.trace {
            let line = serde_json::json!({
                "goal": ex.goal,
                "history": ex.history,
                "prior_goal": ex.prior.as_ref().map(|p| p.goal.clone()),
                "elements": ex.elements.len(),
                "screen": format!("{}x{}", ex.width, ex.height),
                "response": response,
            });
            if let Ok(mut v) = sink.lock() {
                v.push(line);
            }
        }
        Ok(response)
    }
}
