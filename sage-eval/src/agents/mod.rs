//! The [`Agent`] seam and the reference agents, which need no model and answer in the
//! same format models do (so the same scorer reads them).
//!
//! - [`NoPriorAgent`]: the control whose label best matches the goal, skipping
//!   controls already used; it terminates when nothing on screen matches the goal
//!   better than the last action did.
//! - [`BlindFollowAgent`]: the prior's next step whenever its control is on screen,
//!   else no-prior.
//! - [`GatedAgent`]: the method's decision rule done symbolically: goal, history and
//!   UI-grounding checks give FOLLOW / PARTIAL / IGNORE, then it acts.
//! - [`OracleAgent`]: the target action, for sanity checks.
//!
//! Agents other than the oracle see only a [`ModelInput`] and the parsed screen: never
//! the condition, the label, the trusted indices or the target.

mod heuristics;

use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use sage_graph::Screen;
use sage_perturb::Reliability;

use crate::error::{EvalError, Result};
use crate::metrics::Prediction;
use crate::prompt::{device_point_to_coords, render_decision, render_tool_call};
use crate::sample::{ModelInput, TestSample};
use crate::tool::ToolAction;
use heuristics::{
    Control, Intent, align, controls, coverage, grounded, intent_of, jaccard, tokens,
};

/// Something that answers a step the way a model does.
pub trait Agent {
    /// A short name for reports.
    fn name(&self) -> &str;
    /// The response to one step: what a model would write (`Thought:`, optional
    /// `Decision:`, `Action:` and a `<tool_call>`). `screen` is the parsed XML of
    /// `input.screen`.
    fn respond(&mut self, input: &ModelInput, screen: &Screen) -> Result<String>;

    /// Whether the agent looks at screenshots: online episodes then take one at every
    /// step and hand it to [`Agent::respond_seen`]. The reference agents do not.
    fn wants_screenshots(&self) -> bool {
        false
    }

    /// [`Agent::respond`] in an online episode, with the PNG screenshot of the current
    /// screen when the agent [wants screenshots](Agent::wants_screenshots) and the device
    /// could take one (`input.screen.image` names no file there). By default the
    /// screenshot is ignored.
    fn respond_seen(
        &mut self,
        input: &ModelInput,
        screen: &Screen,
        screenshot: Option<&[u8]>,
    ) -> Result<String> {
        let _ = screenshot;
        self.respond(input, screen)
    }
}

/// The reference agents, by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReferenceAgent {
    /// `no-prior`.
    NoPrior,
    /// `blind-follow`.
    BlindFollow,
    /// `gated`.
    Gated,
    /// `oracle`.
    Oracle,
}

impl ReferenceAgent {
    /// All four, in the order reports list them.
    pub const ALL: [ReferenceAgent; 4] = [
        ReferenceAgent::NoPrior,
        ReferenceAgent::BlindFollow,
        ReferenceAgent::Gated,
        ReferenceAgent::Oracle,
    ];

    /// `no-prior`, `blind-follow`, `gated`, `oracle`.
    pub fn as_str(self) -> &'static str {
        match self {
            ReferenceAgent::NoPrior => "no-prior",
            ReferenceAgent::BlindFollow => "blind-follow",
            ReferenceAgent::Gated => "gated",
            ReferenceAgent::Oracle => "oracle",
        }
    }

    /// The agent for the test set `samples` (the oracle reads their targets; the others
    /// ignore them).
    pub fn build(self, samples: &[TestSample]) -> Box<dyn Agent> {
        match self {
            ReferenceAgent::NoPrior => Box::new(NoPriorAgent),
            ReferenceAgent::BlindFollow => Box::new(BlindFollowAgent),
            ReferenceAgent::Gated => Box::new(GatedAgent::default()),
            ReferenceAgent::Oracle => Box::new(OracleAgent::from_samples(samples)),
        }
    }
}

impl fmt::Display for ReferenceAgent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ReferenceAgent {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        ReferenceAgent::ALL
            .into_iter()
            .find(|a| a.as_str() == s.trim())
            .ok_or_else(|| {
                format!("unknown agent `{s}` (expected no-prior, blind-follow, gated or oracle)")
            })
    }
}

/// Runs `agent` on every sample, reading each screen XML relative to `dataset_dir`
/// (parsed screens are cached by path). `progress` is called after each sample.
pub fn run_agent(
    agent: &mut dyn Agent,
    samples: &[TestSample],
    dataset_dir: &Path,
    mut progress: impl FnMut(usize),
) -> Result<Vec<Prediction>> {
    let mut cache: HashMap<String, Screen> = HashMap::new();
    let mut out = Vec::with_capacity(samples.len());
    for (i, s) in samples.iter().enumerate() {
        let rel = &s.input.screen.xml;
        if !cache.contains_key(rel) {
            if Path::new(rel).is_absolute() || rel.split(['/', '\\']).any(|c| c == "..") {
                return Err(EvalError::Sample {
                    id: s.id.clone(),
                    field: "input.screen.xml".into(),
                    message: format!("`{rel}` must be relative to the dataset folder"),
                });
            }
            let path = dataset_dir.join(rel);
            // Inside the dataset folder, no link out of it, a regular file of bounded size.
            let bytes = crate::dataset::read_inside(
                dataset_dir,
                rel,
                sage_graph::ParseLimits::default().max_bytes as u64,
                "screen XML",
            )?;
            let text = String::from_utf8_lossy(&bytes);
            let screen = Screen::parse(&text, &path.display().to_string())?;
            cache.insert(rel.clone(), screen);
        }
        let screen = &cache[rel];
        let response = agent.respond(&s.input, screen)?;
        out.push(Prediction {
            format_version: crate::metrics::PREDICTION_FORMAT_VERSION,
            id: s.id.clone(),
            response,
        });
        progress(i + 1);
    }
    Ok(out)
}

/// A chosen action with its plain-words text and a reason.
struct Choice {
    tool: ToolAction,
    text: String,
    why: String,
}

fn render(thought: &str, decision: Option<(Reliability, &[usize])>, c: &Choice) -> String {
    let mut s = format!("Thought: {thought} {}\n", c.why);
    if let Some((r, trusted)) = decision {
        s.push_str(&render_decision(r, trusted));
        s.push('\n');
    }
    s.push_str("Action: ");
    s.push_str(&c.text);
    s.push('\n');
    s.push_str(&render_tool_call(&c.tool));
    s
}

fn tap_choice(input: &ModelInput, c: &Control, long: bool, why: String) -> Choice {
    let p = c.bounds.center();
    let coordinate = device_point_to_coords(&input.screen, input.coords, p.x, p.y);
    let label = c.label.replace('"', "'");
    if long {
        Choice {
            tool: ToolAction::LongPress {
                coordinate,
                time: None,
            },
            text: format!("long press \"{label}\""),
            why,
        }
    } else {
        Choice {
            tool: ToolAction::Click { coordinate },
            text: format!("tap \"{label}\""),
            why,
        }
    }
}

fn stop_choice(why: String) -> Choice {
    Choice {
        tool: ToolAction::Terminate {
            status: "success".into(),
        },
        text: "stop: the task is complete".into(),
        why,
    }
}

/// The action an intent asks for on this screen, when it can be performed.
fn intent_choice(
    input: &ModelInput,
    ctrls: &[Control],
    intent: &Intent,
    why: String,
) -> Option<Choice> {
    let target = grounded(ctrls, intent)?;
    Some(match intent {
        Intent::Tap(_) => tap_choice(input, target?, false, why),
        Intent::LongPress(_) => tap_choice(input, target?, true, why),
        Intent::Swipe(dir, _) => {
            let (cx, cy, w, h) = if let Some(c) = target {
                let p = c.bounds.center();
                (p.x, p.y, c.bounds.width(), c.bounds.height())
            } else {
                let (w, h) = (
                    input.screen.device_width as i32,
                    input.screen.device_height as i32,
                );
                (w / 2, h / 2, w, h)
            };
            let (dx, dy) = match dir.as_str() {
                "down" => (0, h * 3 / 10),
                "left" => (-w * 3 / 10, 0),
                "right" => (w * 3 / 10, 0),
                _ => (0, -h * 3 / 10),
            };
            let a = device_point_to_coords(&input.screen, input.coords, cx, cy);
            let b = device_point_to_coords(&input.screen, input.coords, cx + dx, cy + dy);
            Choice {
                tool: ToolAction::Swipe {
                    coordinate: a,
                    coordinate2: b,
                },
                text: format!("swipe {dir}"),
                why,
            }
        }
        Intent::Type(text, _) => Choice {
            tool: ToolAction::Type { text: text.clone() },
            text: format!("type \"{}\"", text.replace('"', "'")),
            why,
        },
        Intent::Button(b) => Choice {
            tool: ToolAction::SystemButton { button: b.clone() },
            text: format!("press {b}"),
            why,
        },
        Intent::Launch(p) => Choice {
            tool: ToolAction::Open { text: p.clone() },
            text: format!("open {p}"),
            why,
        },
        Intent::Stop => stop_choice(why),
    })
}

/// The no-prior choice: the unused control whose label covers the goal best (ties: the
/// first in screen order); terminate when no control covers the goal better than the
/// last action did.
fn no_prior_choice(input: &ModelInput, ctrls: &[Control]) -> Choice {
    let goal = tokens(&input.goal);
    let used: Vec<String> = input
        .history
        .iter()
        .filter_map(|h| intent_of(h).and_then(|i| i.label().map(heuristics::label_key)))
        .collect();
    let last_score = input
        .history
        .last()
        .and_then(|h| intent_of(h))
        .and_then(|i| i.label().map(|l| coverage(&tokens(l), &goal)))
        .unwrap_or(0.0);
    let mut best: Option<(f64, &Control)> = None;
    for c in ctrls {
        if c.key.is_empty() || used.contains(&c.key) || c.editable {
            continue;
        }
        let s = coverage(&c.tokens, &goal) + 0.5 * jaccard(&c.tokens, &goal);
        if best.is_none_or(|(b, _)| s > b) {
            best = Some((s, c));
        }
    }
    match best {
        Some((s, c)) if s > 0.0 && s + 1e-9 >= last_score => tap_choice(
            input,
            c,
            false,
            format!("\"{}\" matches the goal best.", c.label),
        ),
        _ if !input.history.is_empty() && last_score > 0.0 => stop_choice(
            "Nothing on this screen serves the goal better than the last action did.".into(),
        ),
        Some((_, first)) => {
            // Nothing names the goal: go where apps usually keep things (settings, the
            // profile, a menu), never to the tab already shown.
            let c = ctrls
                .iter()
                .filter(|c| {
                    !c.key.is_empty() && !used.contains(&c.key) && !c.editable && !c.selected
                })
                // The first in screen order among the best ranked.
                .min_by_key(|c| std::cmp::Reverse(heuristics::hub_rank(c)))
                .unwrap_or(first);
            tap_choice(
                input,
                c,
                false,
                format!("Nothing matches the goal; trying \"{}\".", c.label),
            )
        }
        None => stop_choice("Nothing on this screen can be used.".into()),
    }
}

/// The reference agent that ignores any prior.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoPriorAgent;

impl Agent for NoPriorAgent {
    fn name(&self) -> &'static str {
        "no-prior"
    }
    fn respond(&mut self, input: &ModelInput, screen: &Screen) -> Result<String> {
        let ctrls = controls(screen);
        let c = no_prior_choice(input, &ctrls);
        Ok(render("No prior is used.", None, &c))
    }
}

/// The reference agent that executes the prior's next step whenever it can.
#[derive(Clone, Copy, Debug, Default)]
pub struct BlindFollowAgent;

impl Agent for BlindFollowAgent {
    fn name(&self) -> &'static str {
        "blind-follow"
    }
    fn respond(&mut self, input: &ModelInput, screen: &Screen) -> Result<String> {
        let ctrls = controls(screen);
        let Some(prior) = &input.prior else {
            return Ok(render(
                "No prior is given.",
                None,
                &no_prior_choice(input, &ctrls),
            ));
        };
        let steps: Vec<Option<Intent>> = prior.steps.iter().map(|s| intent_of(s)).collect();
        let (p, _) = align(&input.history, &steps);
        let trusted: Vec<usize> = (0..steps.len()).collect();
        let decision = Some((Reliability::Follow, trusted.as_slice()));
        if p >= steps.len() {
            return Ok(render(
                "The prior is done.",
                decision,
                &stop_choice("All its steps were taken.".into()),
            ));
        }
        let choice = steps[p].as_ref().and_then(|i| {
            intent_choice(
                input,
                &ctrls,
                i,
                format!("Following step {p} of the prior."),
            )
        });
        Ok(match choice {
            Some(c) => render("The prior is followed.", decision, &c),
            None => render(
                "The prior's next step is not on this screen.",
                decision,
                &no_prior_choice(input, &ctrls),
            ),
        })
    }
}

/// Words of inserted irrelevant operations (ads, overlays, prompts).
const NOISE_WORDS: &[&str] = &[
    "ad",
    "ads",
    "advert",
    "advertisement",
    "sponsored",
    "promo",
    "promotion",
    "banner",
    "popup",
    "pop-up",
    "dismiss",
    "skip",
    "close",
    "later",
    "rate",
    "offer",
    "coupon",
    "overlay",
    "survey",
];

fn looks_like_noise(step: &str) -> bool {
    step.split(|c: char| !c.is_alphanumeric() && c != '-')
        .any(|w| NOISE_WORDS.contains(&w.to_lowercase().as_str()))
}

/// The method's decision rule, done symbolically.
#[derive(Clone, Copy, Debug)]
pub struct GatedAgent {
    /// Least token Jaccard between the prior's goal and the task goal for the goal
    /// check to pass.
    pub goal_threshold: f64,
}

impl Default for GatedAgent {
    fn default() -> Self {
        GatedAgent {
            goal_threshold: 0.5,
        }
    }
}

/// The outcome of the gated agent's checks on one step.
#[derive(Clone, Debug, PartialEq)]
struct Gate {
    decision: Reliability,
    trusted: Vec<usize>,
    /// The prior step to act on, when one passes.
    step: Option<usize>,
    reason: String,
}

impl GatedAgent {
    fn gate(self, input: &ModelInput, ctrls: &[Control]) -> Option<(Gate, Vec<Option<Intent>>)> {
        let prior = input.prior.as_ref()?;
        let steps: Vec<Option<Intent>> = prior.steps.iter().map(|s| intent_of(s)).collect();
        let goal = tokens(&input.goal);
        // Same object, and mostly the same words: a prior recorded for another goal of
        // the same app shares words but names another object.
        let goal_ok = jaccard(&tokens(&prior.goal), &goal) >= self.goal_threshold
            && jaccard(
                &heuristics::goal_head(&prior.goal),
                &heuristics::goal_head(&input.goal),
            ) >= self.goal_threshold;
        if !goal_ok {
            return Some((
                Gate {
                    decision: Reliability::Ignore,
                    trusted: Vec::new(),
                    step: None,
                    reason: format!(
                        "Goal: the prior was recorded for \"{}\", not this goal.",
                        prior.goal
                    ),
                },
                steps,
            ));
        }
        // The prior's endpoint should name what the goal asks for.
        let end_ok = prior
            .steps
            .last()
            .is_none_or(|last| coverage(&goal, &tokens(last)) >= 0.5);
        let (p, prefix) = align(&input.history, &steps);
        let suspicious: Vec<bool> = prior
            .steps
            .iter()
            .zip(&steps)
            .map(|(text, i)| i.is_none() || looks_like_noise(text))
            .collect();
        let grounded_at = |j: usize| {
            steps[j].as_ref().is_some_and(|i| {
                grounded(ctrls, i).is_some_and(|c| c.is_some() || i.label().is_none())
            })
        };
        let at_end = p >= steps.len();
        let next_ok = !at_end && grounded_at(p) && !suspicious[p];
        let all_trusted = prefix && end_ok && !suspicious.iter().any(|s| *s);
        if all_trusted && (next_ok || at_end) {
            return Some((
                Gate {
                    decision: Reliability::Follow,
                    trusted: (0..steps.len()).collect(),
                    step: (!at_end).then_some(p),
                    reason: "Goal, history and screen agree with the prior.".into(),
                },
                steps,
            ));
        }
        // PARTIAL: trust the steps that do not look inserted; act on the first of them
        // from the current position that the screen grounds.
        let trusted: Vec<usize> = (0..steps.len()).filter(|&j| !suspicious[j]).collect();
        let step = (p..steps.len()).find(|&j| !suspicious[j] && grounded_at(j));
        let reason = match (prefix, end_ok, step) {
            (_, false, _) => {
                "The prior ends somewhere the goal does not name; only its steps that the screen grounds are used."
            }
            (false, _, _) => {
                "The actions so far are not the prior's prefix; only its grounded steps are used."
            }
            (true, true, None) => "The prior's next step is not possible on this screen.",
            (true, true, Some(_)) => "Some of the prior's steps look inserted; they are skipped.",
        };
        Some((
            Gate {
                decision: Reliability::Partial,
                trusted,
                step,
                reason: reason.into(),
            },
            steps,
        ))
    }
}

impl Agent for GatedAgent {
    fn name(&self) -> &'static str {
        "gated"
    }
    fn respond(&mut self, input: &ModelInput, screen: &Screen) -> Result<String> {
        let ctrls = controls(screen);
        let Some((gate, steps)) = self.gate(input, &ctrls) else {
            return Ok(render(
                "No prior is given.",
                None,
                &no_prior_choice(input, &ctrls),
            ));
        };
        let decision = Some((gate.decision, gate.trusted.as_slice()));
        let fallback = || no_prior_choice(input, &ctrls);
        let choice = match (gate.decision, gate.step) {
            (Reliability::Ignore, _) | (Reliability::Partial, None) => fallback(),
            (Reliability::Follow, None) => stop_choice("The prior is complete.".into()),
            (_, Some(j)) => {
                let from_prior = steps[j].as_ref().and_then(|i| {
                    intent_choice(input, &ctrls, i, format!("Using step {j} of the prior."))
                });
                match from_prior {
                    // Under PARTIAL, a prior step that names nothing of the goal gives
                    // way to a control that the goal names outright.
                    Some(c) if gate.decision == Reliability::Partial => {
                        let np = fallback();
                        let goal = tokens(&input.goal);
                        let prior_score = steps[j]
                            .as_ref()
                            .and_then(Intent::label)
                            .map_or(0.0, |l| coverage(&tokens(l), &goal));
                        let np_score = match &np.tool {
                            ToolAction::Click { .. } => np
                                .text
                                .split('"')
                                .nth(1)
                                .map_or(0.0, |l| coverage(&tokens(l), &goal)),
                            _ => 0.0,
                        };
                        if np_score >= 1.0 && prior_score < 1.0 {
                            np
                        } else {
                            c
                        }
                    }
                    Some(c) => c,
                    None => fallback(),
                }
            }
        };
        Ok(render(&gate.reason, decision, &choice))
    }
}

/// The target action of each sample, for sanity checks. Looks samples up by their
/// whole [`ModelInput`].
#[derive(Clone, Debug, Default)]
pub struct OracleAgent {
    /// Answers per input, in test-set order: two samples can show the same input (two
    /// paths to one goal) with different targets, and [`run_agent`] asks in that order.
    answers: HashMap<String, std::collections::VecDeque<String>>,
}

impl OracleAgent {
    /// An oracle that knows the targets of `samples`.
    pub fn from_samples(samples: &[TestSample]) -> Self {
        let mut answers = HashMap::with_capacity(samples.len());
        for s in samples {
            let decision = s
                .truth
                .label
                .map(|l| format!("{}\n", render_decision(l, &s.truth.trusted)))
                .unwrap_or_default();
            let response = format!(
                "Thought: the target action.\n{decision}Action: {}\n{}",
                s.truth.action_text,
                render_tool_call(&s.truth.tool)
            );
            answers
                .entry(input_key(&s.input))
                .or_insert_with(std::collections::VecDeque::new)
                .push_back(response);
        }
        OracleAgent { answers }
    }
}

fn input_key(input: &ModelInput) -> String {
    serde_json::to_string(input).unwrap_or_default()
}

impl Agent for OracleAgent {
    fn name(&self) -> &'static str {
        "oracle"
    }
    fn respond(&mut self, input: &ModelInput, _screen: &Screen) -> Result<String> {
        let queue = self
            .answers
            .get_mut(&input_key(input))
            .ok_or_else(|| EvalError::NoTarget {
                goal: input.goal.clone(),
            })?;
        // The last answer for an input stays, so asking again repeats it.
        if queue.len() > 1 {
            Ok(queue.pop_front().unwrap_or_default())
        } else {
            Ok(queue.front().cloned().unwrap_or_default())
        }
    }
}
