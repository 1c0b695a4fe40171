//! Online evaluation on the simulator: an agent acts step by step on version 2 of an
//! app, with priors taken from a graph explored on version 1.
//!
//! A task is a (goal, target functional screen) pair: the goal of a prior built from the
//! v1 graph, and the v2 screen whose title is the name of that prior's endpoint (tasks
//! whose endpoint names no single functional v2 screen are left out). Each task runs
//! under `none`, the six drift conditions (the prior perturbed by T0..T5 on the v1 graph)
//! and `retrieved` (the top prior the BM25 retriever returns for the goal). An episode
//! succeeds when the agent terminates on the target screen within the step limit.
//! Success per condition, the gain over `none` on the same tasks, and paired bootstrap
//! intervals of the gains (tasks resampled) make the report.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Arc;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use sage_explore::{
    Device, KEYCODE_BACK, KEYCODE_ENTER, KEYCODE_HOME, SimApp, SimDevice, SimTruth,
};
use sage_graph::{Screen, UiGraph};
use sage_perturb::{DriftOperator, Perturber};
use sage_prior::{Describer, Prior, Retriever};
use serde::{Deserialize, Serialize};

use crate::agents::Agent;
use crate::bootstrap::{BootstrapConfig, DeltaIntervals, delta_intervals, mix};
use crate::error::{EvalError, Result};
use crate::metrics::{NO_PRIOR, StepScore};
use crate::parse::parse_response;
use crate::sample::{ModelInput, PromptPrior, ScreenRef};
use crate::tool::{CoordSystem, ToolAction};

/// The condition whose prior comes from the retriever.
pub const RETRIEVED: &str = "retrieved";

/// Version of the online report JSON.
pub const ONLINE_FORMAT_VERSION: u32 = 1;

/// Settings of an online run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OnlineConfig {
    /// Most tasks (drawn deterministically from the eligible ones).
    pub tasks: usize,
    /// Most actions per episode.
    pub step_limit: usize,
    /// Run seed (task draw, perturbation, simulated device).
    pub seed: u64,
    /// Bootstrap of the gains.
    pub bootstrap: BootstrapConfig,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            tasks: 50,
            step_limit: 15,
            seed: 0,
            bootstrap: BootstrapConfig::default(),
        }
    }
}

/// One online task.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OnlineTask {
    /// The v1 prior's id.
    pub id: String,
    /// The goal.
    pub goal: String,
    /// The target screen id of the v2 app model.
    pub target: String,
}

/// One episode.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Episode {
    /// Task id.
    pub task: String,
    /// Condition.
    pub condition: String,
    /// Terminated on the target screen within the limit.
    pub success: bool,
    /// Whether the agent terminated (anywhere).
    pub terminated: bool,
    /// Actions taken.
    pub steps: usize,
    /// Responses that held no usable action.
    pub unparsed: usize,
    /// The v2 screen the episode ended on.
    pub end: String,
    /// The v2 screens the episode went through: the one it started on, then the one
    /// each step left it on (what the simulator's truth says; agents never see it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path: Vec<String>,
}

/// The online report of one agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineReport {
    /// [`ONLINE_FORMAT_VERSION`].
    pub format_version: u32,
    /// The agent.
    pub agent: String,
    /// The settings.
    pub config: OnlineConfig,
    /// The tasks run.
    pub tasks: Vec<OnlineTask>,
    /// Success rate per condition (`none`, the six, `retrieved`).
    pub success: BTreeMap<String, f64>,
    /// Success(c) - Success(none), per condition with a prior.
    pub gain: BTreeMap<String, f64>,
    /// Unweighted mean of the six drift conditions' gains (without `retrieved`).
    pub avg_gain: Option<f64>,
    /// Bootstrap intervals of the gains (tasks resampled).
    pub intervals: Option<DeltaIntervals>,
    /// Every episode.
    pub episodes: Vec<Episode>,
}

/// The tasks of a v2 app for priors built from the v1 graph; see the module doc.
pub fn online_tasks<D: Describer + ?Sized>(
    app_v2: &SimApp,
    graph_v1: &UiGraph,
    priors: &[Prior],
    describer: &D,
    n: usize,
    seed: u64,
) -> Vec<(OnlineTask, usize)> {
    let mut out = Vec::new();
    let mut seen_goals = std::collections::HashSet::new();
    for (i, p) in priors.iter().enumerate() {
        let Some(end) = p.path.last() else { continue };
        let name = describer.screen_name(graph_v1, *end);
        let matches: Vec<&str> = app_v2
            .screens
            .iter()
            .filter(|s| {
                s.role == sage_explore::ScreenRole::Functional
                    && s.title.trim().eq_ignore_ascii_case(name.trim())
            })
            .map(|s| s.id.as_str())
            .collect();
        if matches.len() != 1 || matches[0] == app_v2.launch || !seen_goals.insert(p.goal.clone()) {
            continue;
        }
        out.push((
            OnlineTask {
                id: p.id.clone(),
                goal: p.goal.clone(),
                target: matches[0].to_string(),
            },
            i,
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, "online-tasks"));
    out.shuffle(&mut rng);
    out.truncate(n);
    out.sort_by(|a, b| a.0.id.cmp(&b.0.id));
    out
}

fn prompt_prior(p: &Prior) -> PromptPrior {
    PromptPrior {
        goal: p.goal.clone(),
        steps: p
            .steps
            .iter()
            .map(|s| {
                [s.pre.trim(), s.act.trim(), s.post.trim()]
                    .iter()
                    .filter(|x| !x.is_empty())
                    .copied()
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .collect(),
    }
}

/// What an online run needs besides the agent: the app it acts on, and the knowledge
/// taken from the older version.
pub struct OnlineSetup<'a, D: Describer + ?Sized> {
    /// The app the agent acts on (version 2).
    pub app_v2: &'a Arc<SimApp>,
    /// The graph explored on version 1.
    pub graph_v1: &'a UiGraph,
    /// The priors built from it.
    pub priors: &'a [Prior],
    /// The drift operators over that graph and those priors.
    pub perturber: &'a Perturber<'a>,
    /// The describer the priors were built with (it names the endpoints).
    pub describer: &'a D,
}

impl<D: Describer + ?Sized> std::fmt::Debug for OnlineSetup<'_, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnlineSetup")
            .field("app_v2", &self.app_v2.package)
            .field("graph_v1_screens", &self.graph_v1.screen_count())
            .field("priors", &self.priors.len())
            .finish_non_exhaustive()
    }
}

/// Runs the agents that `make_agent` builds (a fresh one per episode; agents may keep
/// state within one) on every task under every condition.
///
/// # Complexity
/// O(tasks x 8 x step_limit) agent calls and simulator steps.
pub fn evaluate_online<D: Describer + ?Sized>(
    setup: &OnlineSetup<'_, D>,
    make_agent: &mut dyn FnMut() -> Box<dyn Agent>,
    cfg: &OnlineConfig,
    mut progress: impl FnMut(usize, usize),
) -> Result<OnlineReport> {
    let OnlineSetup {
        app_v2,
        graph_v1,
        priors,
        perturber,
        describer,
    } = *setup;
    let tasks = online_tasks(app_v2, graph_v1, priors, describer, cfg.tasks, cfg.seed);
    if tasks.is_empty() {
        return Err(EvalError::NoOnlineTask);
    }
    let retriever = Retriever::new(priors);
    // Episodes start at the entry screen, as the priors do: the launch overlays the v2
    // device shows are dismissed first, the way the v1 graph records it where it can.
    let dismiss = sage_explore::entry_of(graph_v1)
        .map(|e| sage_explore::dismissal_labels(&e))
        .unwrap_or_default();
    let total = tasks.len() * (DriftOperator::ALL.len() + 2);
    let mut episodes = Vec::with_capacity(total);
    let mut agent_name = String::new();
    for (task, index) in &tasks {
        let prior = &priors[*index];
        let mut conditions: Vec<(String, Option<PromptPrior>)> = vec![(NO_PRIOR.to_string(), None)];
        for op in DriftOperator::ALL {
            // An operator that does not apply to this prior leaves its condition out.
            if let Ok(p) = perturber.apply(prior, op, cfg.seed) {
                conditions.push((op.condition().to_string(), Some(prompt_prior(&p.prior))));
            }
        }
        if let Some(hit) = retriever.search(&task.goal, 1).first() {
            conditions.push((
                RETRIEVED.to_string(),
                Some(prompt_prior(&priors[hit.index])),
            ));
        }
        for (condition, p) in conditions {
            let mut agent = make_agent();
            agent_name = agent.name().to_string();
            // One device seed per task: every condition meets the same app behaviour.
            let seed = mix(cfg.seed, &task.id);
            let ep = run_episode(
                app_v2,
                task,
                &condition,
                p.as_ref(),
                agent.as_mut(),
                cfg.step_limit,
                seed,
                &dismiss,
            )?;
            episodes.push(ep);
            progress(episodes.len(), total);
        }
    }
    Ok(summarise(
        agent_name,
        *cfg,
        tasks.into_iter().map(|(t, _)| t).collect(),
        episodes,
    ))
}

/// Success, gains and their intervals over `episodes`.
fn summarise(
    agent: String,
    config: OnlineConfig,
    tasks: Vec<OnlineTask>,
    episodes: Vec<Episode>,
) -> OnlineReport {
    let scores: Vec<StepScore> = episodes
        .iter()
        .map(|e| StepScore {
            id: format!("{}/{}", e.task, e.condition),
            task: e.task.clone(),
            step: 0,
            condition: e.condition.clone(),
            correct: e.success,
            parsed: true,
            label: None,
            predicted: None,
        })
        .collect();
    let m = crate::metrics::step_metrics(&scores);
    let avg_gain = crate::metrics::mean(
        m.delta
            .iter()
            .filter(|(c, _)| c.as_str() != RETRIEVED)
            .map(|(_, v)| *v),
    );
    let intervals = (config.bootstrap.b > 0).then(|| delta_intervals(&scores, &config.bootstrap));
    OnlineReport {
        format_version: ONLINE_FORMAT_VERSION,
        agent,
        config,
        tasks,
        success: m.accuracy,
        gain: m.delta,
        avg_gain,
        intervals,
        episodes,
    }
}

impl OnlineReport {
    /// One report over the episodes of several runs of one agent (on several apps):
    /// task ids are prefixed with their run's name (`"gen:3/..."`) so that tasks of
    /// different apps stay apart, then success, gains and intervals are computed over
    /// all of them as if they were one run (the bootstrap resamples the pooled tasks).
    /// `config` is the pooled report's own (its `tasks` is the pooled task count).
    ///
    /// # Errors
    /// [`EvalError::Pool`] when `runs` is empty or the runs are of different agents.
    pub fn pool(runs: &[(String, OnlineReport)], bootstrap: BootstrapConfig) -> Result<Self> {
        let Some((_, first)) = runs.first() else {
            return Err(EvalError::Pool {
                message: "no run given".into(),
            });
        };
        if let Some((name, r)) = runs.iter().find(|(_, r)| r.agent != first.agent) {
            return Err(EvalError::Pool {
                message: format!(
                    "run `{name}` is of agent `{}`, not `{}`: pool one agent at a time",
                    r.agent, first.agent
                ),
            });
        }
        let mut tasks = Vec::new();
        let mut episodes = Vec::new();
        for (name, r) in runs {
            tasks.extend(r.tasks.iter().map(|t| OnlineTask {
                id: format!("{name}/{}", t.id),
                ..t.clone()
            }));
            episodes.extend(r.episodes.iter().map(|e| Episode {
                task: format!("{name}/{}", e.task),
                ..e.clone()
            }));
        }
        let config = OnlineConfig {
            tasks: tasks.len(),
            bootstrap,
            ..first.config
        };
        Ok(summarise(first.agent.clone(), config, tasks, episodes))
    }
}

fn device_err(e: &sage_explore::DeviceError) -> EvalError {
    EvalError::Device {
        message: e.to_string(),
    }
}

/// Most launch overlays dismissed before an episode's first step.
const MAX_LAUNCH_OVERLAYS: usize = 6;

/// Dismisses the launch overlays in front of the app (by the entry rule's classification
/// of the live screen, `sage_explore::launch_overlay_kind`): a touch on the control
/// `sage_explore::dismissal_control` picks (a label of `preferred` first), else BACK.
/// Stops at the first screen that is no overlay, or after [`MAX_LAUNCH_OVERLAYS`].
fn dismiss_launch_overlays(dev: &mut SimDevice, package: &str, preferred: &[String]) -> Result<()> {
    for _ in 0..MAX_LAUNCH_OVERLAYS {
        let obs = match dev.observe() {
            Ok(o) => o,
            Err(e) if e.is_transient() => continue,
            Err(e) => return Err(device_err(&e)),
        };
        let Ok(screen) = Screen::parse(&obs.xml, "<simulator>") else {
            continue;
        };
        if sage_explore::launch_overlay_kind(&screen, package).is_none() {
            return Ok(());
        }
        let result = match sage_explore::dismissal_control(&screen, preferred)
            .and_then(|i| screen.nodes.get(i))
        {
            Some(n) => {
                let c = n.bounds.center();
                dev.tap_at(c.x, c.y)
            }
            None => dev.key_event(KEYCODE_BACK),
        };
        match result {
            Ok(()) => {}
            Err(e) if e.is_transient() => {}
            Err(e) => return Err(device_err(&e)),
        }
    }
    Ok(())
}

/// One episode of `agent` on a fresh v2 device, from the entry screen.
#[allow(clippy::too_many_arguments)]
fn run_episode(
    app: &Arc<SimApp>,
    task: &OnlineTask,
    condition: &str,
    prior: Option<&PromptPrior>,
    agent: &mut dyn Agent,
    step_limit: usize,
    seed: u64,
    dismiss: &[String],
) -> Result<Episode> {
    // Screenshots cost a rendering per step: only for agents that read them (taking
    // them draws nothing from the device's random stream, so the app behaves the same).
    let mut dev =
        SimDevice::shared(Arc::clone(app), seed).with_screenshots(agent.wants_screenshots());
    dev.restart_app().map_err(|e| device_err(&e))?;
    dismiss_launch_overlays(&mut dev, &app.package, dismiss)?;
    let (w, h) = dev.screen_size();
    let screen_ref = ScreenRef {
        xml: String::new(),
        image: None,
        width: w,
        height: h,
        device_width: w,
        device_height: h,
    };
    let mut history: Vec<String> = Vec::new();
    let mut ep = Episode {
        task: task.id.clone(),
        condition: condition.to_string(),
        success: false,
        terminated: false,
        steps: 0,
        unparsed: 0,
        end: String::new(),
        path: vec![dev.current_truth().id],
    };
    for _ in 0..step_limit {
        let obs = match dev.observe() {
            Ok(o) => o,
            Err(e) if e.is_transient() => continue,
            Err(e) => return Err(device_err(&e)),
        };
        let Ok(screen) = Screen::parse(&obs.xml, "<simulator>") else {
            continue;
        };
        let input = ModelInput {
            goal: task.goal.clone(),
            history: history.clone(),
            prior: prior.cloned(),
            screen: screen_ref.clone(),
            coords: CoordSystem::Abs,
        };
        let response = agent.respond_seen(&input, &screen, obs.screenshot.as_deref())?;
        ep.steps += 1;
        let Some(tool) = parse_response(&response).tool else {
            ep.unparsed += 1;
            continue;
        };
        if let ToolAction::Terminate { .. } = tool {
            ep.terminated = true;
            break;
        }
        let text = describe(&tool, &screen);
        let result = match &tool {
            ToolAction::Click { coordinate } => dev.tap_at(coordinate[0], coordinate[1]),
            ToolAction::LongPress { coordinate, .. } => {
                dev.long_press_at(coordinate[0], coordinate[1])
            }
            ToolAction::Swipe {
                coordinate: a,
                coordinate2: b,
            } => dev.swipe(a[0], a[1], b[0], b[1]),
            ToolAction::Type { text } => dev.input_text(text),
            ToolAction::SystemButton { button } => match button.to_ascii_lowercase().as_str() {
                "back" => dev.key_event(KEYCODE_BACK),
                "home" => dev.key_event(KEYCODE_HOME),
                "enter" => dev.key_event(KEYCODE_ENTER),
                _ => Ok(()),
            },
            ToolAction::Open { .. } => dev.restart_app(),
            ToolAction::Wait { .. } | ToolAction::Terminate { .. } => Ok(()),
        };
        match result {
            Ok(()) => {}
            Err(e) if e.is_transient() => {}
            Err(e) => return Err(device_err(&e)),
        }
        history.push(text);
        ep.path.push(dev.current_truth().id);
    }
    let end = dev.current_truth();
    ep.success = ep.terminated && end.id == task.target;
    ep.end = end.id;
    Ok(ep)
}

/// The action in the words of the dataset's history (`action_text` of the exports):
/// `tap "Label"`, `type "x" into "Field"`, `swipe up on "List"`, ... A control is named
/// as the exports name an action's target: the label (text, content description, else
/// resource id) of the smallest enabled control under the point that can take the
/// action, so a history written online reads like one written from the graph.
fn describe(tool: &ToolAction, screen: &Screen) -> String {
    let q = |s: String| s.trim().replace('"', "'");
    let node_at = |x: i32, y: i32, fits: &dyn Fn(&sage_graph::Node) -> bool| {
        screen
            .nodes
            .iter()
            .filter(|n| {
                n.flags.enabled
                    && n.flags.visible_to_user != Some(false)
                    && n.bounds.area() > 0
                    && n.bounds.contains(x, y)
                    && fits(n)
            })
            .min_by_key(|n| n.bounds.area())
            .map(|n| q(n.label()))
            .filter(|l| !l.is_empty())
    };
    let tappable = |n: &sage_graph::Node| {
        n.flags.clickable || n.flags.checkable || n.class.ends_with("EditText")
    };
    match tool {
        ToolAction::Click { coordinate } => node_at(coordinate[0], coordinate[1], &tappable)
            .map_or_else(|| "tap the screen".to_string(), |l| format!("tap \"{l}\"")),
        ToolAction::LongPress { coordinate, .. } => node_at(coordinate[0], coordinate[1], &|n| {
            n.flags.long_clickable || tappable(n)
        })
        .map_or_else(
            || "long press the screen".to_string(),
            |l| format!("long press \"{l}\""),
        ),
        ToolAction::Swipe {
            coordinate: a,
            coordinate2: b,
        } => {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let dir = if dx.abs() >= dy.abs() {
                if dx < 0 { "left" } else { "right" }
            } else if dy < 0 {
                "up"
            } else {
                "down"
            };
            match node_at(a[0], a[1], &|n| n.flags.scrollable) {
                Some(l) => format!("swipe {dir} on \"{l}\""),
                None => format!("swipe {dir}"),
            }
        }
        ToolAction::Type { text } => {
            let field = screen
                .nodes
                .iter()
                .find(|n| n.flags.focused && n.class.ends_with("EditText"))
                .map(|n| q(n.label()))
                .filter(|l| !l.is_empty());
            match field {
                Some(l) => format!("type \"{}\" into \"{l}\"", q(text.clone())),
                None => format!("type \"{}\"", q(text.clone())),
            }
        }
        ToolAction::SystemButton { button } => format!("press {button}"),
        ToolAction::Open { text } => format!("open {text}"),
        ToolAction::Wait { .. } => "wait".into(),
        ToolAction::Terminate { .. } => "stop".into(),
    }
}

/// The paper's online table columns after `None`.
const ONLINE_COLUMNS: [(&str, &str); 8] = [
    ("correct", "Correct"),
    ("local", "Local"),
    ("noise", "Noise"),
    ("omit", "Omit"),
    ("rewrite", "Rewrite"),
    ("other", "Other"),
    (RETRIEVED, "Retrieved"),
    ("", "Avg."),
];

impl OnlineReport {
    /// The JSON value (episodes included).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// Markdown: success per condition, and the gain over no prior with intervals.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Online evaluation: {}\n\n{} tasks, step limit {}, seed {}.\n\n## Success rate (%)\n\n",
            self.agent,
            self.tasks.len(),
            self.config.step_limit,
            self.config.seed
        );
        let titles: Vec<&str> = ONLINE_COLUMNS.iter().map(|(_, t)| *t).collect();
        let _ = writeln!(s, "| Agent | None | {} |", titles.join(" | "));
        let _ = writeln!(s, "|---|---:|{}", "---:|".repeat(titles.len()));
        let pct =
            |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{:.1}", v * 100.0));
        let avg_success = crate::metrics::mean(
            ONLINE_COLUMNS[..6]
                .iter()
                .filter_map(|(c, _)| self.success.get(*c).copied()),
        );
        let cells: Vec<String> = ONLINE_COLUMNS
            .iter()
            .map(|(c, _)| {
                if c.is_empty() {
                    pct(avg_success)
                } else {
                    pct(self.success.get(*c).copied())
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            self.agent,
            pct(self.success.get(NO_PRIOR).copied()),
            cells.join(" | ")
        );
        s.push_str("\n## Gain over no prior (points)\n\n");
        let _ = writeln!(s, "| Agent | {} |", titles.join(" | "));
        let _ = writeln!(s, "|---|{}", "---:|".repeat(titles.len()));
        let cells: Vec<String> = ONLINE_COLUMNS
            .iter()
            .map(|(c, _)| {
                let (v, iv) = if c.is_empty() {
                    (self.avg_gain, None)
                } else {
                    (
                        self.gain.get(*c).copied(),
                        self.intervals
                            .as_ref()
                            .and_then(|i| i.per_condition.get(*c)),
                    )
                };
                match (v, iv) {
                    (None, _) => "-".to_string(),
                    (Some(v), None) => format!("{:+.1}", v * 100.0),
                    (Some(v), Some(i)) => format!(
                        "{:+.1} [{:.1}, {:.1}]",
                        v * 100.0,
                        i.lo * 100.0,
                        i.hi * 100.0
                    ),
                }
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", self.agent, cells.join(" | "));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(task: &str, condition: &str, success: bool) -> Episode {
        Episode {
            task: task.into(),
            condition: condition.into(),
            success,
            terminated: success,
            steps: 3,
            unparsed: 0,
            end: String::new(),
            path: Vec::new(),
        }
    }

    fn run(agent: &str, episodes: Vec<Episode>) -> OnlineReport {
        let mut ids: Vec<String> = episodes.iter().map(|e| e.task.clone()).collect();
        ids.dedup();
        let tasks = ids
            .into_iter()
            .map(|id| OnlineTask {
                id,
                goal: "g".into(),
                target: "t".into(),
            })
            .collect();
        summarise(agent.into(), OnlineConfig::default(), tasks, episodes)
    }

    #[test]
    fn pooling_keeps_apps_apart_and_weighs_every_task_once() {
        // App a: 2 tasks; none 1/2, other 0/2. App b: 1 task with the same id as a's
        // first; none 0/1, other 1/1. Pooled: none 1/3, other 1/3, gain 0; without the
        // prefixes the two `t1` tasks would fold into one.
        let a = run(
            "blind-follow",
            vec![
                ep("t1", "none", true),
                ep("t1", "other", false),
                ep("t2", "none", false),
                ep("t2", "other", false),
            ],
        );
        let b = run(
            "blind-follow",
            vec![ep("t1", "none", false), ep("t1", "other", true)],
        );
        assert!((a.gain["other"] + 0.5).abs() < 1e-12);
        assert!((b.gain["other"] - 1.0).abs() < 1e-12);
        let boot = BootstrapConfig {
            b: 0,
            ..BootstrapConfig::default()
        };
        let p = OnlineReport::pool(&[("a".into(), a.clone()), ("b".into(), b)], boot).unwrap();
        assert_eq!(p.tasks.len(), 3);
        assert_eq!(p.config.tasks, 3);
        assert_eq!(p.episodes.len(), 6);
        assert!((p.success["none"] - 1.0 / 3.0).abs() < 1e-12);
        assert!((p.success["other"] - 1.0 / 3.0).abs() < 1e-12);
        assert!(p.gain["other"].abs() < 1e-12);
        assert!(p.intervals.is_none());
        assert!(p.tasks.iter().any(|t| t.id == "b/t1"));
        // Another agent's run is refused, naming it.
        let g = run("gated", vec![ep("t1", "none", true)]);
        let err = OnlineReport::pool(&[("a".into(), a), ("c".into(), g)], boot).unwrap_err();
        assert!(err.to_string().contains("run `c`"), "{err}");
        assert!(OnlineReport::pool(&[], boot).is_err());
    }
}
