//! A run in progress: step accounting, observation, dedup into the graph, the curve,
//! the event log and the recovery moves every policy shares.

use std::collections::BTreeSet;
use std::path::PathBuf;

use std::sync::Arc;

use sage_graph::{
    Action, Region, Screen, ScreenDeduper, ScreenId, Screenshot, Transition, UiGraph,
};
use serde::{Deserialize, Serialize};

use crate::device::{Device, DeviceError};
use crate::error::{ExploreError, ExploreResult};

/// Settings of one run that every policy shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Step budget: every device action (tap, swipe, BACK, restart, replay) is a step,
    /// each attempt of one included; observations (dump retries, waits for an
    /// unreachable device) and requests the device never got are not.
    pub budget: u64,
    /// How many times a failed dump is retried before the screen counts as unknown.
    /// Retries are not device actions and cost no step.
    pub observe_retries: u32,
    /// How many times an action that failed transiently is attempted again (each
    /// attempt is a step).
    pub action_retries: u32,
    /// Folder where the screenshot of every new graph screen is written
    /// (`s<ID>.png`); `None` drops screenshots after dedup.
    #[serde(default)]
    pub screenshot_dir: Option<PathBuf>,
    /// DroidBot's `-random` for the greedy baselines: shuffle each state's events.
    #[serde(default)]
    pub droidbot_random: bool,
    /// How many device calls in a row (dumps, actions, restarts, waits for an
    /// unreachable device) may fail, with no successful dump between them, before the
    /// run gives up with a fatal error: a device that is gone, or whose dumps never
    /// succeed, ends the run instead of spinning through its budget.
    #[serde(default = "default_max_failures_in_row")]
    pub max_failures_in_row: u32,
}

/// [`RunConfig::max_failures_in_row`] by default: far more than any burst of faults a
/// live device shows (a disconnect of the simulator lasts up to five calls).
pub const MAX_FAILURES_IN_ROW: u32 = 64;

fn default_max_failures_in_row() -> u32 {
    MAX_FAILURES_IN_ROW
}

impl RunConfig {
    /// Defaults for a budget: 4 dump retries, 2 action retries, no screenshots kept.
    pub fn with_budget(budget: u64) -> Self {
        RunConfig {
            budget,
            observe_retries: 4,
            action_retries: 2,
            screenshot_dir: None,
            droidbot_random: false,
            max_failures_in_row: MAX_FAILURES_IN_ROW,
        }
    }
}

/// Where the device is, as far as the run knows.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "at", rename_all = "snake_case")]
pub enum Here {
    /// On a screen of the app under test.
    Screen {
        /// The graph screen.
        id: ScreenId,
    },
    /// Outside the app (launcher, another app, a system dialog).
    Outside {
        /// The foreground package, possibly empty.
        package: String,
    },
    /// Unknown: no usable dump.
    Unknown,
}

impl Here {
    /// The screen id when in the app.
    pub fn screen(&self) -> Option<ScreenId> {
        match self {
            Here::Screen { id } => Some(*id),
            _ => None,
        }
    }
}

/// Counters of a run.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunStats {
    /// Device actions performed.
    pub steps: u64,
    /// Successful dumps.
    pub observations: u64,
    /// App restarts.
    pub restarts: u64,
    /// BACKs that landed somewhere else than expected.
    pub unexpected_backs: u64,
    /// Transient device errors met (dump failures, timeouts, disconnects).
    pub transient_errors: u64,
    /// Incidents the run recovered from: transient errors followed by a good dump,
    /// stale dumps caught, crashes and foreign screens left, ANR dialogs dismissed.
    pub faults_recovered: u64,
    /// Times the app was left (crash to launcher, ad opening another app, ANR dialog).
    pub left_app: u64,
    /// Navigation moves replayed along graph edges.
    pub replays: u64,
    /// Every step by what it was for and what it gave ([`StepPurpose`]); the counts
    /// add up to `steps`.
    #[serde(default)]
    pub steps_by_purpose: StepsByPurpose,
}

/// What one step was for and what it gave: the step accounting of a run, the same for
/// every policy and device. Outcome first: a step that added a graph screen is
/// [`StepPurpose::NewScreen`] whatever it was meant to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepPurpose {
    /// The landing was a screen new to the graph.
    NewScreen,
    /// An exploring action that gave a transition the graph did not have, to a known
    /// screen.
    NewEdge,
    /// A BACK meant to return to the screen below (to the parent, or off an overlay),
    /// or any action that returned to the screen the run came from (an up arrow).
    Back,
    /// A move along known edges toward a screen with work left (a replayed path).
    Navigation,
    /// A restart or a start of the app by the policy (not forced by a fault).
    Restart,
    /// A step spent on a fault: a failed attempt performed again, a system dialog
    /// dismissed, a BACK out of another app, a restart after a crash or dumps that kept
    /// failing, a step whose landing could not be observed.
    Recovery,
    /// Wasted: the screen did not change (the same graph screen).
    WastedNoChange,
    /// Wasted: the target was an ad or promo (a distraction region).
    WastedDistraction,
    /// Wasted: the step left the app (another app, the launcher, a system dialog).
    WastedOutside,
    /// Wasted: an exploring action along a transition the graph already had.
    WastedRepeat,
}

impl StepPurpose {
    /// Every purpose, in report order.
    pub const ALL: [StepPurpose; 10] = [
        StepPurpose::NewScreen,
        StepPurpose::NewEdge,
        StepPurpose::Back,
        StepPurpose::Navigation,
        StepPurpose::Restart,
        StepPurpose::Recovery,
        StepPurpose::WastedNoChange,
        StepPurpose::WastedDistraction,
        StepPurpose::WastedOutside,
        StepPurpose::WastedRepeat,
    ];

    /// The name used in `steps_by_purpose` and `events.jsonl`.
    pub fn name(self) -> &'static str {
        match self {
            StepPurpose::NewScreen => "new_screen",
            StepPurpose::NewEdge => "new_edge",
            StepPurpose::Back => "back",
            StepPurpose::Navigation => "navigation",
            StepPurpose::Restart => "restart",
            StepPurpose::Recovery => "recovery",
            StepPurpose::WastedNoChange => "wasted_no_change",
            StepPurpose::WastedDistraction => "wasted_distraction",
            StepPurpose::WastedOutside => "wasted_outside",
            StepPurpose::WastedRepeat => "wasted_repeat",
        }
    }

    /// Whether the step is one of the wasted kinds.
    pub fn is_wasted(self) -> bool {
        matches!(
            self,
            StepPurpose::WastedNoChange
                | StepPurpose::WastedDistraction
                | StepPurpose::WastedOutside
                | StepPurpose::WastedRepeat
        )
    }
}

/// Steps per [`StepPurpose`] (the `steps_by_purpose` object of summaries).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct StepsByPurpose {
    /// [`StepPurpose::NewScreen`].
    pub new_screen: u64,
    /// [`StepPurpose::NewEdge`].
    pub new_edge: u64,
    /// [`StepPurpose::Back`].
    pub back: u64,
    /// [`StepPurpose::Navigation`].
    pub navigation: u64,
    /// [`StepPurpose::Restart`].
    pub restart: u64,
    /// [`StepPurpose::Recovery`].
    pub recovery: u64,
    /// [`StepPurpose::WastedNoChange`].
    pub wasted_no_change: u64,
    /// [`StepPurpose::WastedDistraction`].
    pub wasted_distraction: u64,
    /// [`StepPurpose::WastedOutside`].
    pub wasted_outside: u64,
    /// [`StepPurpose::WastedRepeat`].
    pub wasted_repeat: u64,
}

impl StepsByPurpose {
    /// The count of `p`.
    pub fn get(&self, p: StepPurpose) -> u64 {
        match p {
            StepPurpose::NewScreen => self.new_screen,
            StepPurpose::NewEdge => self.new_edge,
            StepPurpose::Back => self.back,
            StepPurpose::Navigation => self.navigation,
            StepPurpose::Restart => self.restart,
            StepPurpose::Recovery => self.recovery,
            StepPurpose::WastedNoChange => self.wasted_no_change,
            StepPurpose::WastedDistraction => self.wasted_distraction,
            StepPurpose::WastedOutside => self.wasted_outside,
            StepPurpose::WastedRepeat => self.wasted_repeat,
        }
    }

    fn slot(&mut self, p: StepPurpose) -> &mut u64 {
        match p {
            StepPurpose::NewScreen => &mut self.new_screen,
            StepPurpose::NewEdge => &mut self.new_edge,
            StepPurpose::Back => &mut self.back,
            StepPurpose::Navigation => &mut self.navigation,
            StepPurpose::Restart => &mut self.restart,
            StepPurpose::Recovery => &mut self.recovery,
            StepPurpose::WastedNoChange => &mut self.wasted_no_change,
            StepPurpose::WastedDistraction => &mut self.wasted_distraction,
            StepPurpose::WastedOutside => &mut self.wasted_outside,
            StepPurpose::WastedRepeat => &mut self.wasted_repeat,
        }
    }

    /// Counts one step of purpose `p`.
    pub fn add(&mut self, p: StepPurpose) {
        *self.slot(p) += 1;
    }

    /// Adds every count of `other`.
    pub fn merge(&mut self, other: &StepsByPurpose) {
        for p in StepPurpose::ALL {
            *self.slot(p) += other.get(p);
        }
    }

    /// All steps counted.
    pub fn total(&self) -> u64 {
        StepPurpose::ALL.iter().map(|p| self.get(*p)).sum()
    }

    /// The wasted steps (the four `wasted_*` kinds).
    pub fn wasted(&self) -> u64 {
        StepPurpose::ALL
            .iter()
            .filter(|p| p.is_wasted())
            .map(|p| self.get(*p))
            .sum()
    }
}

/// One point of the per-step curve (`curve.csv`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Steps done.
    pub step: u64,
    /// Screens in the graph (after dedup).
    pub unique_screens: u64,
    /// Distinct activities observed in the app.
    pub activities: u64,
    /// Transitions in the graph.
    pub transitions: u64,
}

/// One entry of the event log (`events.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Event {
    /// A dump was taken.
    Observe {
        /// Index of the dump in the run, from 0.
        obs: u64,
        /// The graph screen it was merged into or added as (`None` outside the app
        /// or when the XML was unusable).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        screen: Option<ScreenId>,
        /// Whether it added a new graph screen.
        #[serde(default)]
        new: bool,
        /// Foreground package.
        #[serde(default)]
        package: String,
        /// Foreground activity.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        activity: Option<String>,
    },
    /// An action was performed.
    Act {
        /// Where it was performed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        from: Option<ScreenId>,
        /// What was done.
        action: Action,
        /// Region of the target, when known.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        region: Option<Region>,
        /// Why: `explore`, `back`, `replay`, `recover`.
        purpose: String,
        /// What the step was for and gave, once its landing is known (step accounting).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        step_purpose: Option<StepPurpose>,
    },
    /// The app was restarted.
    Restart {
        /// Why.
        reason: String,
        /// What the step was for and gave (step accounting).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        step_purpose: Option<StepPurpose>,
    },
    /// A transient device error; the call is retried.
    Retry {
        /// What failed: `observe` or `perform`.
        call: String,
        /// The error.
        error: String,
    },
    /// A BACK (or replayed edge) landed elsewhere than expected.
    Unexpected {
        /// Where the run expected to be.
        expected: ScreenId,
        /// Where it was.
        landed: Here,
    },
    /// A recovery succeeded.
    Recovered {
        /// What was recovered from.
        what: String,
    },
    /// The policy has nothing left to try.
    Exhausted,
    /// The state DroidBot's greedy search (`dfs-greedy`, `bfs-greedy`) chose its step in,
    /// logged before the step: why a run re-explores a screen shows here (a new state
    /// string for a screen it already knew).
    Droidbot {
        /// DroidBot's state key of the observation ([`crate::droidbot_state_key`]).
        state: String,
        /// The first time the run met this state.
        new: bool,
        /// Possible events of the state not tried yet (BACK not counted).
        untried: usize,
    },
}

/// An [`Event`] with its step and format version, as written to `events.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    /// Always [`EVENTS_FORMAT_VERSION`].
    pub format_version: u32,
    /// Steps done when the event happened.
    pub step: u64,
    /// The event.
    #[serde(flatten)]
    pub event: Event,
}

/// `format_version` of `events.jsonl` records.
pub const EVENTS_FORMAT_VERSION: u32 = 1;

/// What an observation showed.
#[derive(Clone, Debug)]
pub struct Landing {
    /// Where the device is now.
    pub here: Here,
    /// Whether the screen is new to the graph.
    pub new: bool,
}

/// The device actions the last [`Session::recover`] took to get back into the app.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecoveryMoves {
    /// Buttons of system dialogs tapped (an "isn't responding" dialog's Wait, a
    /// permission dialog's Allow).
    pub dialog_taps: u32,
    /// BACKs pressed on a foreign screen (another app in the foreground).
    pub backs: u32,
    /// App restarts.
    pub restarts: u32,
}

impl RecoveryMoves {
    /// Whether the app was left as it was: no BACK and no restart, at most system
    /// dialogs dismissed over it.
    pub fn app_untouched(&self) -> bool {
        self.backs == 0 && self.restarts == 0
    }
}

/// The serialisable part of a run (everything except the device and the deduper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionState {
    /// Settings.
    pub config: RunConfig,
    /// Counters.
    pub stats: RunStats,
    /// Where the device is.
    pub here: Here,
    /// Distinct activities observed in the app.
    pub activities: BTreeSet<String>,
    /// The per-step curve.
    pub curve: Vec<CurvePoint>,
    /// The event log.
    pub events: Vec<EventRecord>,
}

/// A run in progress. Policies drive it through [`Session::act`],
/// [`Session::restart`] and [`Session::observe`]; it counts steps, dedups every
/// observation into the graph, records executed and verified transitions, the curve
/// and the event log, and recovers from transient faults.
pub struct Session {
    /// The graph built so far.
    pub graph: UiGraph,
    /// Counters, curve, log, location.
    pub state: SessionState,
    dedup: ScreenDeduper,
    /// The screen currently shown (last good dump), in or out of the app.
    current: Option<Screen>,
    /// Foreground activity of the last good dump.
    activity: Option<String>,
    /// Foreground package the device reported at the last good dump.
    focused_package: Option<String>,
    /// Whether the app had an activity in the foreground task at the last dump.
    app_in_task: Option<bool>,
    /// Raw XML of the last good dump, to catch stale dumps.
    last_xml: String,
    /// Nesting of re-observations after a suspicious dump.
    rechecks: u32,
    /// Whether a device action happened since the last dump.
    acted: bool,
    /// The last in-app action, when its landing was outside the app or unknown (a
    /// system dialog over the app, a crash, a dump that kept failing): where it was
    /// performed, what and its region. Its landing is known once the run is back in
    /// the app without having touched it ([`RecoveryMoves::app_untouched`]).
    left_by: Option<(ScreenId, Action, Option<Region>)>,
    /// Device calls failed in a row since the last successful dump
    /// ([`RunConfig::max_failures_in_row`]).
    failures_in_row: u32,
    /// What the last [`Session::recover`] did.
    last_recovery: RecoveryMoves,
    /// Whether [`Session::recover`] is running (its steps are fault recovery).
    in_recovery: bool,
    /// The in-app screen the run was on before the current one (for the step
    /// accounting: an action that lands there is a return, like BACK).
    came_from: Option<ScreenId>,
    package: String,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("app", &self.package)
            .field("screens", &self.graph.screen_count())
            .field("stats", &self.state.stats)
            .finish_non_exhaustive()
    }
}

/// How many times one observation, action or restart waits for a device that reports
/// itself unreachable ([`DeviceError::Offline`]) before that counts as an ordinary
/// failure. Waiting is an observation, not a device action: it costs no step.
pub const OFFLINE_WAITS: u32 = 16;

/// Labels of system dialog buttons that return to the app, best first: an "isn't
/// responding" dialog's Wait, a permission dialog's Allow.
const SYSTEM_DIALOG_BUTTONS: &[&str] = &[
    "wait",
    "等待",
    "warten",
    "attendre",
    "esperar",
    "allow",
    "while using the app",
    "only this time",
    "允许",
    "ok",
    "don't allow",
    "deny",
];

impl Session {
    /// A fresh run on `app_package`.
    pub fn new(app_package: &str, config: RunConfig, dedup: ScreenDeduper) -> Self {
        Session {
            graph: UiGraph::new(app_package),
            state: SessionState {
                config,
                stats: RunStats::default(),
                here: Here::Unknown,
                activities: BTreeSet::new(),
                curve: Vec::new(),
                events: Vec::new(),
            },
            dedup,
            current: None,
            activity: None,
            focused_package: None,
            app_in_task: None,
            last_xml: String::new(),
            rechecks: 0,
            acted: false,
            left_by: None,
            last_recovery: RecoveryMoves::default(),
            in_recovery: false,
            came_from: None,
            package: app_package.to_string(),
            failures_in_row: 0,
        }
    }

    /// A run resumed from a checkpointed graph and state; `dedup` must know exactly
    /// the screens of `graph` (build it with [`ScreenDeduper::from_graph`]). The device
    /// position is unknown until the next observation.
    pub fn resume(
        graph: UiGraph,
        mut state: SessionState,
        dedup: ScreenDeduper,
    ) -> ExploreResult<Self> {
        if dedup.screen_count() != graph.screen_count() {
            return Err(ExploreError::Setting(format!(
                "the deduper knows {} screens but the graph has {}",
                dedup.screen_count(),
                graph.screen_count()
            )));
        }
        state.here = Here::Unknown;
        let package = graph.app.clone();
        Ok(Session {
            graph,
            state,
            dedup,
            current: None,
            activity: None,
            focused_package: None,
            app_in_task: None,
            last_xml: String::new(),
            rechecks: 0,
            acted: false,
            left_by: None,
            last_recovery: RecoveryMoves::default(),
            in_recovery: false,
            came_from: None,
            package,
            failures_in_row: 0,
        })
    }

    /// The app package under test.
    pub fn app_package(&self) -> &str {
        &self.package
    }

    /// Steps done.
    pub fn steps(&self) -> u64 {
        self.state.stats.steps
    }

    /// Steps left in the budget.
    pub fn remaining(&self) -> u64 {
        self.state
            .config
            .budget
            .saturating_sub(self.state.stats.steps)
    }

    /// Where the device is.
    pub fn here(&self) -> &Here {
        &self.state.here
    }

    /// The last good dump (in or out of the app).
    pub fn current_screen(&self) -> Option<&Screen> {
        self.current.as_ref()
    }

    /// Foreground activity of the last good dump, when the device reported one.
    pub fn current_activity(&self) -> Option<&str> {
        self.activity.as_deref()
    }

    /// Foreground package the device reported at the last good dump, when it did.
    pub fn current_package(&self) -> Option<&str> {
        self.focused_package.as_deref()
    }

    /// Whether the app under test had an activity in the foreground task at the last
    /// good dump, when the device reported it ([`crate::Observation::app_in_task`]).
    pub fn app_in_task(&self) -> Option<bool> {
        self.app_in_task
    }

    /// Records that `action` on `from` was performed and landed on `to` (a transition
    /// executed and its landing observed); nothing when it stayed on `from`.
    fn record_executed(
        &mut self,
        from: ScreenId,
        to: ScreenId,
        action: Action,
        region: Option<Region>,
    ) {
        if from != to {
            self.graph.add_transition(
                from,
                to,
                Transition {
                    action,
                    region,
                    seen: 1,
                    executed: true,
                    verified: true,
                },
            );
        }
    }

    /// The device actions the last [`Session::recover`] took.
    pub fn last_recovery(&self) -> RecoveryMoves {
        self.last_recovery
    }

    /// Appends an event to the log.
    pub fn log(&mut self, event: Event) {
        self.state.events.push(EventRecord {
            format_version: EVENTS_FORMAT_VERSION,
            step: self.state.stats.steps,
            event,
        });
    }

    /// Counts the step of the event at `event` (an `Act` or `Restart` record) as `p`
    /// and tags the record with it.
    fn account(&mut self, event: usize, p: StepPurpose) {
        self.state.stats.steps_by_purpose.add(p);
        if let Some(rec) = self.state.events.get_mut(event) {
            match &mut rec.event {
                Event::Act { step_purpose, .. } | Event::Restart { step_purpose, .. } => {
                    *step_purpose = Some(p);
                }
                _ => {}
            }
        }
    }

    /// What a performed action was for and gave ([`StepPurpose`]): outcome first (a new
    /// screen), then the purpose the policy gave, then what changed.
    fn classify_act(
        &self,
        from: Option<ScreenId>,
        landing: &Landing,
        purpose: &str,
        distraction: bool,
        new_edge: bool,
    ) -> StepPurpose {
        if landing.new {
            return StepPurpose::NewScreen;
        }
        if self.in_recovery || purpose == "recover" {
            return StepPurpose::Recovery;
        }
        if distraction {
            return StepPurpose::WastedDistraction;
        }
        let to = match &landing.here {
            Here::Screen { id } => *id,
            Here::Outside { .. } => return StepPurpose::WastedOutside,
            Here::Unknown => return StepPurpose::Recovery,
        };
        if purpose == "start app" {
            return StepPurpose::Restart;
        }
        if from == Some(to) {
            return StepPurpose::WastedNoChange;
        }
        match purpose {
            "back" => StepPurpose::Back,
            "replay" => StepPurpose::Navigation,
            // An up arrow, a dialog's Cancel: a return to the screen the run came from.
            _ if from.is_some() && self.came_from == Some(to) => StepPurpose::Back,
            _ if new_edge || from.is_none() => StepPurpose::NewEdge,
            _ => StepPurpose::WastedRepeat,
        }
    }

    /// What a restart step was for and gave: a new screen (the first launch), fault
    /// recovery (inside [`Session::recover`], or after dumps that kept failing), else a
    /// restart.
    fn classify_restart(&self, l: &Landing, reason: &str) -> StepPurpose {
        if l.new {
            StepPurpose::NewScreen
        } else if self.in_recovery || reason == "no usable dump" {
            StepPurpose::Recovery
        } else {
            StepPurpose::Restart
        }
    }

    fn push_curve(&mut self) {
        let p = CurvePoint {
            step: self.state.stats.steps,
            unique_screens: self.graph.screen_count() as u64,
            activities: self.state.activities.len() as u64,
            transitions: self.graph.transition_count() as u64,
        };
        match self.state.curve.last_mut() {
            Some(last) if last.step == p.step => *last = p,
            _ => self.state.curve.push(p),
        }
    }

    /// Observes the device (retrying transient failures, at no step cost), dedups the
    /// dump into the graph and updates [`Session::here`]. A failed or timed-out dump is
    /// retried [`RunConfig::observe_retries`] times; an unreachable device is waited for
    /// up to [`OFFLINE_WAITS`] times besides.
    pub fn observe(&mut self, dev: &mut dyn Device) -> ExploreResult<Landing> {
        let mut failures = 0u32;
        let mut waits = 0u32;
        let obs = loop {
            match dev.observe() {
                Ok(o) => {
                    self.failures_in_row = 0;
                    break Some(o);
                }
                Err(e) if e.is_transient() => {
                    self.count_failure(&e)?;
                    self.state.stats.transient_errors += 1;
                    self.log(Event::Retry {
                        call: "observe".into(),
                        error: e.to_string(),
                    });
                    if e.is_offline() && waits < OFFLINE_WAITS {
                        waits += 1;
                        continue;
                    }
                    failures += 1;
                    if failures > self.state.config.observe_retries {
                        break None;
                    }
                }
                Err(e) => {
                    return Err(ExploreError::Device {
                        step: self.state.stats.steps,
                        source: e,
                    });
                }
            }
        };
        let Some(obs) = obs else {
            self.state.here = Here::Unknown;
            self.current = None;
            return Ok(Landing {
                here: Here::Unknown,
                new: false,
            });
        };
        if failures + waits > 0 {
            self.state.stats.faults_recovered += 1;
            self.log(Event::Recovered {
                what: "dump failure".into(),
            });
        }
        let obs_index = self.state.stats.observations;
        self.state.stats.observations += 1;
        // A device action since the last dump, yet the same bytes: possibly a stale
        // dump. Look again (no step).
        let acted = std::mem::take(&mut self.acted);
        if acted && !self.last_xml.is_empty() && obs.xml == self.last_xml && self.rechecks < 2 {
            self.log(Event::Observe {
                obs: obs_index,
                screen: None,
                new: false,
                package: obs.package.clone().unwrap_or_default(),
                activity: obs.activity.clone(),
            });
            self.rechecks += 1;
            self.acted = true;
            let l = self.observe(dev);
            self.rechecks -= 1;
            if self.rechecks == 0 && self.last_xml != obs.xml {
                self.state.stats.faults_recovered += 1;
                self.log(Event::Recovered {
                    what: "stale dump".into(),
                });
            }
            return l;
        }
        let parsed = Screen::parse(&obs.xml, "<device dump>").ok();
        self.last_xml = obs.xml;
        self.activity.clone_from(&obs.activity);
        self.focused_package.clone_from(&obs.package);
        self.app_in_task = obs.app_in_task;
        // The dump's own package first: a system dialog over the app (an ANR) is
        // drawn by `android` while the focused package may still be the app's.
        let package = parsed
            .as_ref()
            .map(|s| s.package().to_string())
            .filter(|p| !p.is_empty())
            .or_else(|| obs.package.clone())
            .unwrap_or_default();
        // The dump and the focused window disagree: a stale dump, or a dump taken while
        // the app was crashing. Look again (no step); if they keep disagreeing, trust
        // the dump but not the activity.
        let mut activity = obs.activity;
        let focus_mismatch = obs
            .package
            .as_deref()
            .is_some_and(|p| !p.is_empty() && p != package);
        if focus_mismatch && parsed.is_some() {
            if self.rechecks < 2 {
                self.log(Event::Observe {
                    obs: obs_index,
                    screen: None,
                    new: false,
                    package,
                    activity,
                });
                self.rechecks += 1;
                let l = self.observe(dev);
                self.rechecks -= 1;
                return l;
            }
            activity = None;
            self.activity = None;
        }
        let Some(screen) = parsed else {
            self.log(Event::Observe {
                obs: obs_index,
                screen: None,
                new: false,
                package,
                activity: activity.clone(),
            });
            self.state.here = Here::Unknown;
            self.current = None;
            return Ok(Landing {
                here: Here::Unknown,
                new: false,
            });
        };
        if package != self.package || screen.nodes.is_empty() {
            self.log(Event::Observe {
                obs: obs_index,
                screen: None,
                new: false,
                package: package.clone(),
                activity: activity.clone(),
            });
            self.state.here = Here::Outside { package };
            self.current = Some(screen);
            return Ok(Landing {
                here: self.state.here.clone(),
                new: false,
            });
        }
        if let Some(a) = &activity {
            self.state.activities.insert(a.clone());
        }
        let (id, new) =
            self.dedup_into_graph(screen.clone(), obs.screenshot, activity.as_deref())?;
        self.log(Event::Observe {
            obs: obs_index,
            screen: Some(id),
            new,
            package,
            activity: activity.clone(),
        });
        self.state.here = Here::Screen { id };
        self.current = Some(screen);
        Ok(Landing {
            here: self.state.here.clone(),
            new,
        })
    }

    /// Dedups one in-app observation into the graph. A new screen's screenshot is
    /// written to the screenshot folder first and the deduper keeps only its file, so
    /// no screenshot stays in memory.
    fn dedup_into_graph(
        &mut self,
        screen: Screen,
        shot: Option<Vec<u8>>,
        activity: Option<&str>,
    ) -> ExploreResult<(ScreenId, bool)> {
        let graph_err = |e: sage_graph::GraphError| ExploreError::Graph(e.to_string());
        let bytes = shot.map(|b| Screenshot::Bytes(Arc::from(b)));
        let paths = screen.control_paths();
        let package = screen.package().to_string();
        let dialog = screen.dialog_text_key();
        let title = screen.title_key();
        let obs = sage_graph::Observed {
            paths: &paths,
            screenshot: bytes.as_ref(),
            package: &package,
            activity,
            dialog,
            title,
        };
        if let Some(c) = self.dedup.find(&obs).map_err(graph_err)? {
            if let Some(n) = self.graph.screen_mut(c.id) {
                n.members += 1;
            }
            return Ok((c.id, false));
        }
        let (shot, file) = match (&self.state.config.screenshot_dir, bytes) {
            (Some(dir), Some(Screenshot::Bytes(b))) => {
                let name = format!("s{}.png", self.graph.screen_count());
                let path = dir.join(&name);
                std::fs::create_dir_all(dir).map_err(|e| ExploreError::io(dir, e))?;
                // Written whole or not at all: a kill leaves no cut screenshot.
                super::checkpoint::write_atomic(&path, &b[..])?;
                (
                    Some(Screenshot::File(path)),
                    Some(format!("screens/{name}")),
                )
            }
            (_, other) => (other, None),
        };
        // A new screen: `find` said so, so it is added without asking again.
        let obs = sage_graph::Observed {
            paths: &paths,
            screenshot: shot.as_ref(),
            package: &package,
            activity,
            dialog,
            title,
        };
        let id = self
            .dedup
            .add_into(&mut self.graph, screen, &obs, file)
            .map_err(graph_err)?;
        Ok((id, true))
    }

    /// Performs `action` (one step per attempt), observes where it landed and records
    /// the transition from the screen it was performed on. Returns `None` when the
    /// budget is spent.
    ///
    /// A transient failure of the action is followed by an observation: if the screen
    /// changed the action counts as done (a timeout after the tap), otherwise it is
    /// attempted again. An action the device never got (it was unreachable,
    /// [`DeviceError::Offline`]) costs no step: the device is waited for (observed) and
    /// the action performed again, up to [`OFFLINE_WAITS`] times. [`Session::observe`]
    /// re-takes a dump that is byte-identical to the one before the action, or whose
    /// package disagrees with the focused window (a stale dump), at no step cost.
    pub fn act(
        &mut self,
        dev: &mut dyn Device,
        action: &Action,
        region: Option<Region>,
        purpose: &str,
    ) -> ExploreResult<Option<Landing>> {
        if self.remaining() == 0 {
            return Ok(None);
        }
        let from = self.state.here.screen();
        let before_xml = self.last_xml.clone();
        let distraction = match (region, from, action.target(), self.current.as_ref()) {
            (Some(r), _, _, _) => r == Region::Distraction,
            (None, Some(_), Some(t), Some(screen)) => {
                super::region::target_region(screen, t, dev.screen_size())
                    == Some(Region::Distraction)
            }
            _ => false,
        };
        let mut attempts = 0u32;
        let mut waits = 0u32;
        // The last attempt's event, until its step is counted.
        let mut pending: Option<usize> = None;
        let landing = loop {
            let result = dev.perform(action);
            if let Err(e) = &result {
                if e.is_offline() && waits < OFFLINE_WAITS {
                    // The device never got the action: no step. Wait for it to come
                    // back (an observation) and try again from where it is.
                    self.count_failure(e)?;
                    waits += 1;
                    self.state.stats.transient_errors += 1;
                    self.log(Event::Retry {
                        call: "perform".into(),
                        error: e.to_string(),
                    });
                    let l = self.observe(dev)?;
                    if !matches!(l.here, Here::Unknown) && l.here.screen() != from {
                        // Elsewhere although nothing was done: where it is, no transition.
                        if matches!(l.here, Here::Outside { .. }) {
                            self.state.stats.left_app += 1;
                        }
                        self.left_by = None;
                        if let Some(e) = pending.take() {
                            self.account(e, StepPurpose::Recovery);
                        }
                        self.push_curve();
                        return Ok(Some(l));
                    }
                    continue;
                }
            }
            self.state.stats.steps += 1;
            attempts += 1;
            if let Some(e) = pending.take() {
                // The attempt before failed and is performed again: fault recovery.
                self.account(e, StepPurpose::Recovery);
            }
            pending = Some(self.state.events.len());
            self.log(Event::Act {
                from,
                action: action.clone(),
                region,
                purpose: purpose.to_string(),
                step_purpose: None,
            });
            match result {
                Ok(()) => {
                    self.acted = true;
                    break self.observe(dev)?;
                }
                Err(e) if e.is_transient() => {
                    self.count_failure(&e)?;
                    self.acted = true;
                    self.state.stats.transient_errors += 1;
                    self.log(Event::Retry {
                        call: "perform".into(),
                        error: e.to_string(),
                    });
                    let l = self.observe(dev)?;
                    let changed = l.here.screen() != from || self.last_xml != before_xml;
                    if changed
                        || attempts > self.state.config.action_retries
                        || self.remaining() == 0
                    {
                        if l.here.screen().is_some() {
                            self.state.stats.faults_recovered += 1;
                            self.log(Event::Recovered {
                                what: "action error".into(),
                            });
                        }
                        break l;
                    }
                }
                Err(e) => return Err(self.fatal(e)),
            }
        };
        let new_edge = match (from, landing.here.screen()) {
            (Some(f), Some(t)) => {
                let sig = action.signature();
                f != t
                    && !self
                        .graph
                        .outgoing(f)
                        .iter()
                        .any(|(v, tr)| *v == t && tr.action.signature() == sig)
            }
            _ => false,
        };
        let p = self.classify_act(from, &landing, purpose, distraction, new_edge);
        if let Some(e) = pending.take() {
            self.account(e, p);
        }
        if let (Some(f), Some(t)) = (from, landing.here.screen()) {
            self.record_executed(f, t, action.clone(), region);
            if f != t {
                self.came_from = Some(f);
            }
        }
        if matches!(landing.here, Here::Outside { .. }) {
            self.state.stats.left_app += 1;
        }
        self.left_by = match from {
            Some(f) if landing.here.screen().is_none() => Some((f, action.clone(), region)),
            _ => None,
        };
        self.push_curve();
        Ok(Some(landing))
    }

    /// Counts one failed device call; past [`RunConfig::max_failures_in_row`] in a row
    /// with no successful dump, the run gives up: the device is gone or never dumps.
    fn count_failure(&mut self, e: &DeviceError) -> ExploreResult<()> {
        self.failures_in_row += 1;
        let limit = self.state.config.max_failures_in_row;
        if self.failures_in_row > limit {
            return Err(ExploreError::Device {
                step: self.state.stats.steps,
                source: DeviceError::Fatal(format!(
                    "{} device calls in a row failed with no successful dump (limit {limit}); \
                     the device is gone or cannot dump its screen; last error: {e}",
                    self.failures_in_row
                )),
            });
        }
        Ok(())
    }

    fn fatal(&self, e: DeviceError) -> ExploreError {
        ExploreError::Device {
            step: self.state.stats.steps,
            source: e,
        }
    }

    /// Force-stops and starts the app (one step per attempt) and observes. After a
    /// transient failure the device is observed first (a timed-out start may have
    /// happened): the app in the foreground on another screen than before counts as
    /// started; otherwise the start is attempted again, each attempt a step. A start the
    /// device never got (it was unreachable) costs no step: the device is waited for and
    /// the start tried again, up to [`OFFLINE_WAITS`] times. A device that stays
    /// unreachable leaves the position unknown (the caller tries again while budget
    /// lasts). Returns `None` when the budget is spent.
    pub fn restart(
        &mut self,
        dev: &mut dyn Device,
        reason: &str,
    ) -> ExploreResult<Option<Landing>> {
        let mut tries = 0;
        let mut waits = 0u32;
        let before = self.state.here.screen();
        let before_xml = self.last_xml.clone();
        // The last attempt's event, until its step is counted.
        let mut pending: Option<usize> = None;
        loop {
            if self.remaining() == 0 {
                if let Some(e) = pending.take() {
                    self.account(e, StepPurpose::Recovery);
                }
                return Ok(None);
            }
            let result = dev.restart_app();
            if let Err(e) = &result {
                if e.is_offline() && waits < OFFLINE_WAITS {
                    // Never reached the device: no step; wait for it and start again.
                    self.count_failure(e)?;
                    waits += 1;
                    self.state.stats.transient_errors += 1;
                    self.log(Event::Retry {
                        call: "restart".into(),
                        error: e.to_string(),
                    });
                    self.observe(dev)?;
                    continue;
                }
            }
            self.state.stats.steps += 1;
            self.state.stats.restarts += 1;
            self.left_by = None;
            self.came_from = None;
            if let Some(e) = pending.take() {
                self.account(e, StepPurpose::Recovery);
            }
            let event = self.state.events.len();
            pending = Some(event);
            self.log(Event::Restart {
                reason: reason.to_string(),
                step_purpose: None,
            });
            self.acted = true;
            match result {
                Ok(()) => {
                    let l = self.observe(dev)?;
                    self.account(event, self.classify_restart(&l, reason));
                    if tries > 0 && l.here.screen().is_some() {
                        self.state.stats.faults_recovered += 1;
                        self.log(Event::Recovered {
                            what: "restart error".into(),
                        });
                    }
                    self.push_curve();
                    return Ok(Some(l));
                }
                Err(e) if e.is_transient() => {
                    self.count_failure(&e)?;
                    tries += 1;
                    self.state.stats.transient_errors += 1;
                    self.log(Event::Retry {
                        call: "restart".into(),
                        error: e.to_string(),
                    });
                    let l = self.observe(dev)?;
                    if l.here.screen().is_some()
                        && (before.is_none() || self.last_xml != before_xml)
                    {
                        self.state.stats.faults_recovered += 1;
                        self.log(Event::Recovered {
                            what: "restart error".into(),
                        });
                        self.account(event, self.classify_restart(&l, reason));
                        self.push_curve();
                        return Ok(Some(l));
                    }
                    self.push_curve();
                    if tries > self.state.config.action_retries + 2 {
                        self.account(event, StepPurpose::Recovery);
                        return Ok(Some(l));
                    }
                }
                Err(e) => return Err(self.fatal(e)),
            }
        }
    }

    /// Force-stops the app ([`Device::stop_app`], DroidBot's stop intent) as one step
    /// and observes where the device is (the launcher); the policy starts the app on a
    /// later step. Counted as a restart. A transient or offline error is logged and
    /// the landing observed (DroidBot sends the next event whatever happened). Returns
    /// `None` when the budget is spent.
    pub fn stop_app(
        &mut self,
        dev: &mut dyn Device,
        reason: &str,
    ) -> ExploreResult<Option<Landing>> {
        self.stop_app_then(dev, reason, false)
    }

    /// DroidBot's `KillAppEvent`, the first event of every DroidBot run
    /// (`InputPolicy.start`): the stop intent, then HOME, in one step.
    pub fn kill_app(
        &mut self,
        dev: &mut dyn Device,
        reason: &str,
    ) -> ExploreResult<Option<Landing>> {
        self.stop_app_then(dev, reason, true)
    }

    fn stop_app_then(
        &mut self,
        dev: &mut dyn Device,
        reason: &str,
        home: bool,
    ) -> ExploreResult<Option<Landing>> {
        if self.remaining() == 0 {
            return Ok(None);
        }
        let result = dev.stop_app().and_then(|()| {
            if home {
                dev.perform(&Action::Home)
            } else {
                Ok(())
            }
        });
        self.state.stats.steps += 1;
        self.state.stats.restarts += 1;
        self.left_by = None;
        self.came_from = None;
        let event = self.state.events.len();
        self.log(Event::Restart {
            reason: format!("stop: {reason}"),
            step_purpose: None,
        });
        let p = if self.in_recovery {
            StepPurpose::Recovery
        } else {
            StepPurpose::Restart
        };
        self.account(event, p);
        self.acted = true;
        match result {
            Ok(()) => {}
            Err(e) if e.is_transient() || e.is_offline() => {
                self.state.stats.transient_errors += 1;
                self.log(Event::Retry {
                    call: "stop".into(),
                    error: e.to_string(),
                });
            }
            Err(e) => return Err(self.fatal(e)),
        }
        let l = self.observe(dev)?;
        self.push_curve();
        Ok(Some(l))
    }

    /// Brings the device back into the app from outside or an unknown state: dismisses
    /// an "isn't responding" dialog with Wait, presses BACK once on a foreign screen
    /// (an ad that opened another app), restarts otherwise. Returns `None` when the
    /// budget is spent; [`Session::last_recovery`] tells what it did.
    ///
    /// When the run gets back without a BACK or a restart (a system dialog dismissed, a
    /// failed dump taken again), the app was left as the last in-app action made it: the
    /// screen now shown is that action's landing, and its transition is recorded as
    /// for any action (executed, and its landing observed).
    pub fn recover(&mut self, dev: &mut dyn Device) -> ExploreResult<Option<Landing>> {
        let outer = std::mem::replace(&mut self.in_recovery, true);
        let r = self.recover_inner(dev);
        self.in_recovery = outer;
        r
    }

    fn recover_inner(&mut self, dev: &mut dyn Device) -> ExploreResult<Option<Landing>> {
        let mut backs = 0;
        self.last_recovery = RecoveryMoves::default();
        if self.state.here.screen().is_some() {
            return Ok(Some(Landing {
                here: self.state.here.clone(),
                new: false,
            }));
        }
        let mut left_by = self.left_by.take();
        let restarts = self.state.stats.restarts;
        loop {
            self.last_recovery.restarts =
                u32::try_from(self.state.stats.restarts - restarts).unwrap_or(u32::MAX);
            match self.state.here.clone() {
                Here::Screen { id } => {
                    self.state.stats.faults_recovered += 1;
                    self.log(Event::Recovered {
                        what: "left the app".into(),
                    });
                    if let Some((from, action, region)) = left_by.take() {
                        if self.last_recovery.app_untouched() && from != id {
                            self.record_executed(from, id, action, region);
                            self.push_curve();
                        }
                    }
                    return Ok(Some(Landing {
                        here: self.state.here.clone(),
                        new: false,
                    }));
                }
                Here::Unknown => {
                    // A dump that failed every retry: look once more before restarting.
                    // Outside the app (an "isn't responding" dialog, a foreign screen)
                    // is handled by the next turn of the loop: a restart would throw
                    // away the app's position for nothing.
                    let l = self.observe(dev)?;
                    if matches!(l.here, Here::Unknown)
                        && self.restart(dev, "no usable dump")?.is_none()
                    {
                        return Ok(None);
                    }
                }
                Here::Outside { package } => {
                    let wait = self.current.as_ref().and_then(|s| {
                        SYSTEM_DIALOG_BUTTONS.iter().find_map(|want| {
                            s.nodes.iter().find(|n| {
                                n.flags.clickable && n.label().trim().to_lowercase() == *want
                            })
                        })
                    });
                    if let Some(node) = wait {
                        let screen = self
                            .current
                            .as_ref()
                            .map_or_else(Screen::default, Clone::clone);
                        let action = Action::Tap {
                            target: sage_graph::Target::of(&screen, node),
                        };
                        self.last_recovery.dialog_taps += 1;
                        if self.act(dev, &action, None, "recover")?.is_none() {
                            return Ok(None);
                        }
                    } else if backs == 0 && !package.contains("launcher") && !package.is_empty() {
                        backs += 1;
                        self.last_recovery.backs += 1;
                        if self.act(dev, &Action::Back, None, "recover")?.is_none() {
                            return Ok(None);
                        }
                    } else if self.restart(dev, "outside the app")?.is_none() {
                        return Ok(None);
                    } else {
                        backs = 0;
                    }
                }
            }
        }
    }
}
