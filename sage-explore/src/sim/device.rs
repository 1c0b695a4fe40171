//! `SimDevice`: a simulated phone running one [`SimApp`], with the Android back stack,
//! the realism features, fault injection and the truth.

use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_graph::Action;

use super::faults::{FaultConfig, FaultCounters, FaultKind};
use super::model::{
    BackRule, Effect, Realism, ScreenKind, ScreenRole, Section, SimApp, SimScreen, section_controls,
};
use super::render::{self, Hit, LAUNCHER_ACTIVITY, LAUNCHER_PACKAGE, Layout, mix};
use crate::device::{Device, DeviceError, Observation};

/// Android key code of HOME (`input keyevent 3`).
pub const KEYCODE_HOME: u32 = 3;
/// Android key code of BACK (`input keyevent 4`).
pub const KEYCODE_BACK: u32 = 4;
/// Android key code of ENTER (`input keyevent 66`).
pub const KEYCODE_ENTER: u32 = 66;
/// Android key code of DEL, backspace (`input keyevent 67`).
pub const KEYCODE_DEL: u32 = 67;

/// The functional screen an observation shows, as only the simulator knows it.
#[derive(
    Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct TruthScreen {
    /// The screen id of the app model, or a system surface: `launcher`,
    /// `system:permission`, `system:anr`, `external:<package>`.
    pub id: String,
    /// Whether this is a functional screen of the app (counted in coverage); false for
    /// distraction overlays and system surfaces.
    pub functional: bool,
}

impl TruthScreen {
    pub(crate) fn app(s: &SimScreen) -> Self {
        TruthScreen {
            id: s.id.clone(),
            functional: s.role == ScreenRole::Functional,
        }
    }

    pub(crate) fn system(id: &str) -> Self {
        TruthScreen {
            id: id.to_string(),
            functional: false,
        }
    }
}

/// The simulator's ground truth, for metrics only. Explorers see a [`Device`]; the code
/// that scores them also holds this view of the same simulator.
pub trait SimTruth {
    /// The functional screen the device shows now (what an observation taken now,
    /// without faults, would show).
    fn current_truth(&self) -> TruthScreen;
    /// The functional screen of the last observation `observe` returned (a stale dump
    /// shows an earlier screen); `None` before the first.
    fn observed_truth(&self) -> Option<&TruthScreen>;
    /// The functional screens reachable from launch without credentials (the
    /// denominator of coverage).
    fn reachable_truth(&self) -> BTreeSet<String>;
}

/// What is in the foreground.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Foreground {
    /// The app under test (its back stack).
    App,
    /// The home screen.
    Launcher,
    /// Another app (an ad left the app).
    External(String),
}

/// A system dialog over the app.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SysDialog {
    Permission,
    Anr,
}

/// Simulated seconds away from a feed after which re-entering it loads new items.
pub(crate) const FEED_REENTRY_SECONDS: u64 = 300;

/// Android's touch slop on the simulated 1080x1920 phone (`ViewConfiguration`'s 8 dp at
/// 3x density): a touch that moves less than this is a press, not a drag.
pub(crate) const TOUCH_SLOP: i32 = 24;

/// The content of one feed (a `List` section with `feed`), kept for the app's lifetime
/// on the device: item ids are publication order, the newest is `head - 1`, and a
/// position shows the same item (same texts) until new items are prepended.
#[derive(Clone, Debug, Default)]
pub(crate) struct Feed {
    /// Items ever published.
    pub head: u32,
    /// Items of the first load (ids `0..initial`, posted before the clock started).
    pub initial: u32,
    /// Later batches: (first id, publication time in simulated seconds).
    pub batches: Vec<(u32, i64)>,
    /// Content epoch of this feed: the number of refreshes.
    pub epoch: u32,
    /// When the feed was last on screen.
    seen_at: u64,
    /// The cold start it was last loaded in.
    cold: u32,
}

impl Feed {
    /// When item `id` was posted, in simulated seconds (negative: before the run).
    pub(crate) fn posted_at(&self, id: u32, salt: u64) -> i64 {
        if let Some((_, t)) = self.batches.iter().rev().find(|(first, _)| id >= *first) {
            *t
        } else {
            let rank = i64::from(self.initial.saturating_sub(id));
            -60 * (rank * 17 + (mix(salt ^ u64::from(id)) % 17) as i64)
        }
    }

    /// A content epoch change: one to three new items on top, posted in the last
    /// minutes; the items already there keep their texts.
    fn refresh(&mut self, salt: u64, now: u64) {
        let h = mix(salt ^ u64::from(self.head) << 32 ^ now);
        let k = 1 + (h % 3) as u32;
        let posted = now as i64 - ((h >> 8) % 150) as i64;
        self.batches.push((self.head, posted));
        self.head += k;
        self.epoch += 1;
    }
}

/// "Just now", "N min ago", "N h ago", "N d ago": a relative time at minute granularity.
pub(crate) fn relative_time(age_seconds: i64) -> String {
    let m = age_seconds.max(0) / 60;
    if m == 0 {
        "Just now".into()
    } else if m < 60 {
        format!("{m} min ago")
    } else if m < 24 * 60 {
        format!("{} h ago", m / 60)
    } else {
        format!("{} d ago", m / (24 * 60))
    }
}

/// One entry of the back stack.
#[derive(Clone, Debug, Default)]
pub(crate) struct Frame {
    pub screen: u32,
    /// When the screen's views were last bound (entered, scrolled, refreshed): relative
    /// times and "last updated" stamps are computed then, as an app's adapter does,
    /// and stay until the next bind.
    pub bound_at: u64,
    /// Content argument (which list item opened a detail page, which query).
    pub arg: u32,
    /// First visible list position.
    pub scroll: u32,
    /// Typed texts: (section, field, text); field `u16::MAX` is a search box.
    pub texts: Vec<(u16, u16, String)>,
    /// Focused field.
    pub focus: Option<(u16, u16)>,
    /// A failed sign-in message is shown.
    pub error: bool,
    /// The next dump fails (slow screen).
    pub slow_pending: bool,
}

impl Frame {
    pub(crate) fn text_of(&self, section: u16, field: u16) -> Option<&str> {
        self.texts
            .iter()
            .find(|(s, f, _)| *s == section && *f == field)
            .map(|(_, _, t)| t.as_str())
    }

    fn text_mut(&mut self, section: u16, field: u16) -> &mut String {
        let found = self
            .texts
            .iter()
            .position(|(s, f, _)| *s == section && *f == field);
        let pos = found.unwrap_or_else(|| {
            self.texts.push((section, field, String::new()));
            self.texts.len() - 1
        });
        &mut self.texts[pos].2
    }
}

/// A device operation, as `adb shell input` / `am` express them.
#[derive(Clone, Copy)]
enum Op<'a> {
    Tap(i32, i32),
    /// A press held at one point. No simulated control is long-clickable, so, as on a
    /// phone (`View.onTouchEvent` posts no long-press check for a view that is not
    /// long-clickable), it is a click on what lies there when the finger lifts.
    LongPress(i32, i32),
    Swipe(i32, i32, i32, i32),
    /// Tap to focus, then type (appending, as `input text` does).
    TypeAt(i32, i32, &'a str),
    /// Tap to focus, then set the field's text (replacing it, as an IME's set-text
    /// does: DroidBot's `SetTextEvent`).
    SetTextAt(i32, i32, &'a str),
    Input(&'a str),
    /// Set the focused field's text (replacing it): DroidBot's IME in set-text mode.
    SetText(&'a str),
    Key(u32),
    Start(&'a str, Option<&'a str>, bool),
    ForceStop(&'a str),
}

/// A simulated phone running one app; implements [`Device`] for explorers and
/// [`SimTruth`] for metrics.
///
/// Rendering is lazy: the layout is built when an observation or a touch needs it, XML
/// only on [`Device::observe`], PNG only when screenshots are enabled. Nothing of past
/// screens is kept except the last dump (for stale-dump faults).
///
/// ```
/// use sage_explore::{Device, SimDevice, SimTruth, generate};
///
/// let app = generate(7, 120).unwrap();
/// let mut dev = SimDevice::new(app, 1);
/// dev.restart_app().unwrap();
/// let obs = dev.observe().unwrap();
/// let screen = sage_graph::Screen::parse(&obs.xml, "<sim>").unwrap();
/// assert!(!screen.nodes.is_empty());
/// assert!(dev.reachable_truth().len() > 50);
/// ```
#[derive(Debug)]
pub struct SimDevice {
    pub(crate) app: Arc<SimApp>,
    pub(crate) index: HashMap<String, u32>,
    pub(crate) realism: Realism,
    faults: FaultConfig,
    counters: FaultCounters,
    pub(crate) seed: u64,
    rng: ChaCha8Rng,
    pub(crate) fg: Foreground,
    pub(crate) sys: Option<SysDialog>,
    pub(crate) stack: Vec<Frame>,
    alive: bool,
    permission_answered: bool,
    promo_shown: HashSet<u32>,
    /// Switches and checkboxes that are on: (screen, section, control).
    pub(crate) toggles: HashSet<(u32, u16, u16)>,
    /// Taps on counter steppers ([`Effect::Step`]) by (screen, content argument, section,
    /// control).
    pub(crate) stepped: HashMap<(u32, u32, u16, u16), i64>,
    exit_armed: bool,
    /// Simulated time in seconds since the device started.
    pub(crate) clock: u64,
    /// Seconds one action takes ([`SimApp::seconds_per_action`]).
    step_seconds: u64,
    /// Feed contents by (screen, section).
    pub(crate) feeds: BTreeMap<(u32, u16), Feed>,
    /// The app's content epoch: changes on every cold start and feed refresh (counters
    /// follow it).
    pub(crate) content_epoch: u32,
    /// Cold starts of the app so far.
    cold_starts: u32,
    /// The user reached the launch screen once (the app stores it in its data, which
    /// restarts keep): an intro without `every_start` is not shown again.
    intro_done: bool,
    disconnected: u32,
    last_dump: Option<(String, TruthScreen)>,
    observed: Option<TruthScreen>,
    layout: Layout,
    layout_key: Option<(u64, u64)>,
    version: u64,
    screenshots: bool,
    steps: u64,
}

impl SimDevice {
    /// A device running `app`, switched off-app (on the launcher), with the app's
    /// realism features ([`SimApp::realism`], all on unless it says), no faults, no
    /// screenshots. `seed` drives every random choice the
    /// device makes (crashes, faults, dynamic content).
    pub fn new(app: SimApp, seed: u64) -> Self {
        Self::shared(Arc::new(app), seed)
    }

    /// Like [`SimDevice::new`] for an app model shared between devices.
    pub fn shared(app: Arc<SimApp>, seed: u64) -> Self {
        let index = app
            .screens
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id.clone(), i as u32))
            .collect();
        let realism = app.realism;
        let step_seconds = u64::from(app.seconds_per_action.max(1));
        SimDevice {
            app,
            index,
            realism,
            faults: FaultConfig::none(),
            counters: FaultCounters::default(),
            seed,
            rng: ChaCha8Rng::seed_from_u64(mix(seed ^ 0x51D_E71C)),
            fg: Foreground::Launcher,
            sys: None,
            stack: Vec::new(),
            alive: false,
            permission_answered: false,
            promo_shown: HashSet::new(),
            toggles: HashSet::new(),
            stepped: HashMap::new(),
            exit_armed: false,
            clock: 0,
            step_seconds,
            feeds: BTreeMap::new(),
            content_epoch: 0,
            cold_starts: 0,
            intro_done: false,
            disconnected: 0,
            last_dump: None,
            observed: None,
            layout: Layout::empty(),
            layout_key: None,
            version: 0,
            screenshots: false,
            steps: 0,
        }
    }

    /// Sets the realism features (instead of the app's).
    pub fn with_realism(mut self, realism: Realism) -> Self {
        self.realism = realism;
        self.touch();
        self
    }

    /// Sets the fault rates.
    pub fn with_faults(mut self, faults: FaultConfig) -> Self {
        self.faults = faults;
        self
    }

    /// Whether observations carry a PNG screenshot (off by default: drawing costs
    /// milliseconds).
    pub fn with_screenshots(mut self, on: bool) -> Self {
        self.screenshots = on;
        self
    }

    /// The app model.
    pub fn app(&self) -> &SimApp {
        &self.app
    }

    /// The realism features in force.
    pub fn realism(&self) -> Realism {
        self.realism
    }

    /// The fault rates in force.
    pub fn faults(&self) -> FaultConfig {
        self.faults
    }

    /// How many faults of each kind were injected so far.
    pub fn fault_counters(&self) -> FaultCounters {
        self.counters
    }

    /// Device operations performed so far (taps, swipes, keys, starts).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated seconds since the device started (each action advances the clock by
    /// [`SimApp::seconds_per_action`]).
    pub fn clock_seconds(&self) -> u64 {
        self.clock
    }

    /// Foreground `(package, activity)`, as `dumpsys window` reports the focused window.
    pub fn current_focus(&self) -> (String, String) {
        match &self.fg {
            Foreground::Launcher => (LAUNCHER_PACKAGE.into(), LAUNCHER_ACTIVITY.into()),
            Foreground::External(p) => (p.clone(), format!("{p}.MainActivity")),
            Foreground::App if self.sys == Some(SysDialog::Permission) => (
                render::PERMISSION_PACKAGE.into(),
                render::PERMISSION_ACTIVITY.into(),
            ),
            Foreground::App => {
                let act = self
                    .stack
                    .last()
                    .and_then(|f| self.app.screens.get(f.screen as usize))
                    .map_or_else(String::new, |s| s.activity.clone());
                (self.app.package.clone(), act)
            }
        }
    }

    /// The tasks of `dumpsys activity activities`, the top task first, each as its
    /// activities `(package, activity)` from the top down. The app's back stack is one
    /// task (consecutive screens of one activity are one activity record); the
    /// permission prompt is an activity of the app's task (the app started it for a
    /// result); another app (an ad's target) and the launcher run in tasks of their own
    /// above it.
    pub fn task_stack(&self) -> Vec<Vec<(String, String)>> {
        let mut app_task: Vec<(String, String)> = Vec::new();
        if self.alive {
            for f in self.stack.iter().rev() {
                let act = self
                    .app
                    .screens
                    .get(f.screen as usize)
                    .map_or_else(String::new, |s| s.activity.clone());
                if app_task.last().is_none_or(|(_, a)| *a != act) {
                    app_task.push((self.app.package.clone(), act));
                }
            }
        }
        let mut tasks = Vec::new();
        match &self.fg {
            Foreground::Launcher => {
                tasks.push(vec![(LAUNCHER_PACKAGE.into(), LAUNCHER_ACTIVITY.into())]);
            }
            Foreground::External(p) => tasks.push(vec![(p.clone(), format!("{p}.MainActivity"))]),
            Foreground::App if self.sys == Some(SysDialog::Permission) => app_task.insert(
                0,
                (
                    render::PERMISSION_PACKAGE.into(),
                    render::PERMISSION_ACTIVITY.into(),
                ),
            ),
            Foreground::App => {}
        }
        if !app_task.is_empty() {
            tasks.push(app_task);
        }
        if tasks.is_empty() {
            tasks.push(vec![self.current_focus()]);
        }
        tasks
    }

    /// A PNG screenshot of the current screen (`screencap -p`), drawn now and not kept.
    pub fn screenshot(&mut self) -> Option<Vec<u8>> {
        let layout = self.current_layout();
        render::screenshot_png(layout)
    }

    /// The current screen as uiautomator XML, without faults or slow-screen failures
    /// (for tools that inspect the simulator; explorers call [`Device::observe`]).
    pub fn dump_xml(&mut self) -> String {
        render::to_xml(&self.current_layout().screen)
    }

    /// `input tap X Y`.
    pub fn tap_at(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
        self.act(Op::Tap(x, y))
    }

    /// `input swipe X Y X Y 800` (a long press at one point): a click on what lies
    /// there, since no simulated control is long-clickable.
    pub fn long_press_at(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
        self.act(Op::LongPress(x, y))
    }

    /// `input swipe X1 Y1 X2 Y2`.
    pub fn swipe(&mut self, x1: i32, y1: i32, x2: i32, y2: i32) -> Result<(), DeviceError> {
        self.act(Op::Swipe(x1, y1, x2, y2))
    }

    /// `input keyevent CODE`: [`KEYCODE_BACK`], [`KEYCODE_HOME`], [`KEYCODE_ENTER`]
    /// (submits a focused search box), [`KEYCODE_DEL`]; other codes do nothing.
    pub fn key_event(&mut self, code: u32) -> Result<(), DeviceError> {
        self.act(Op::Key(code))
    }

    /// `input tap X Y; input text TEXT` as one action: focuses the field at (x, y)
    /// and appends `text` to it, as `input text` does on a phone.
    pub fn type_at_appending(&mut self, x: i32, y: i32, text: &str) -> Result<(), DeviceError> {
        self.act(Op::TypeAt(x, y, text))
    }

    /// `input text TEXT`: types into the focused field (nothing if none is focused).
    pub fn input_text(&mut self, text: &str) -> Result<(), DeviceError> {
        self.act(Op::Input(text))
    }

    /// Sets the focused field's text, replacing what it held: the set-text mode of
    /// DroidBot's IME (`am broadcast -a DROIDBOT_INPUT_TEXT ... --ei mode 0`, sent after
    /// the touch that focuses the field).
    pub fn set_focused_text(&mut self, text: &str) -> Result<(), DeviceError> {
        self.act(Op::SetText(text))
    }

    /// `am start [-S] -n PACKAGE/ACTIVITY` (`stop`: force-stop first). Starting the
    /// app under test with no activity or its launcher activity resumes it (or starts
    /// it fresh); its other activities are not exported and fail; another package comes
    /// to the foreground as a foreign app.
    pub fn am_start(
        &mut self,
        package: &str,
        activity: Option<&str>,
        stop: bool,
    ) -> Result<(), DeviceError> {
        self.act(Op::Start(package, activity, stop))
    }

    /// `am force-stop PACKAGE`.
    pub fn force_stop(&mut self, package: &str) -> Result<(), DeviceError> {
        self.act(Op::ForceStop(package))
    }

    // ----- internals -----

    fn touch(&mut self) {
        self.version = self.version.wrapping_add(1);
    }

    fn current_layout(&mut self) -> &Layout {
        // Clocks show minutes: a new minute is a new rendering even without a state change.
        let key = (self.version, self.clock / 60);
        if self.layout_key != Some(key) {
            self.layout = self.render();
            self.layout_key = Some(key);
        }
        &self.layout
    }

    fn roll(&mut self, kind: FaultKind) -> bool {
        let rate = self.faults.rate(kind);
        rate > 0.0 && self.rng.random_bool(rate)
    }

    fn disconnect_check(&mut self) -> Result<(), DeviceError> {
        if self.disconnected > 0 {
            self.disconnected -= 1;
            return Err(DeviceError::Offline(
                "adb: device offline (disconnected)".into(),
            ));
        }
        if self.roll(FaultKind::Disconnect) {
            self.counters.bump(FaultKind::Disconnect);
            self.disconnected = self.rng.random_range(1..=4);
            return Err(DeviceError::Offline(
                "adb: device 'emulator-5554' not found (disconnected)".into(),
            ));
        }
        Ok(())
    }

    fn act(&mut self, op: Op<'_>) -> Result<(), DeviceError> {
        self.steps += 1;
        self.clock += self.step_seconds;
        let r = self.act_inner(op);
        self.mark_seen();
        r
    }

    /// The feeds of the screen on top were on screen until now.
    fn mark_seen(&mut self) {
        if self.fg != Foreground::App || self.sys.is_some() || self.feeds.is_empty() {
            return;
        }
        let Some(top) = self.stack.last().map(|f| f.screen) else {
            return;
        };
        let now = self.clock;
        for (_, f) in self.feeds.range_mut((top, 0)..=(top, u16::MAX)) {
            f.seen_at = now;
        }
    }

    fn act_inner(&mut self, op: Op<'_>) -> Result<(), DeviceError> {
        self.disconnect_check()?;
        let in_app = self.fg == Foreground::App && self.sys.is_none() && !self.stack.is_empty();
        let is_nav = matches!(op, Op::Start(..) | Op::ForceStop(_) | Op::Key(KEYCODE_HOME));
        if self.roll(FaultKind::Timeout) {
            self.counters.bump(FaultKind::Timeout);
            // Whether a timed-out command took effect is unknown to the caller.
            if self.rng.random_bool(0.5) {
                self.apply(op)?;
            }
            return Err(DeviceError::Transient(
                "command timed out after 10 s".into(),
            ));
        }
        if in_app && !is_nav && self.roll(FaultKind::Crash) {
            self.counters.bump(FaultKind::Crash);
            self.crash();
            return Ok(());
        }
        self.apply(op)?;
        let in_app_after =
            self.fg == Foreground::App && self.sys.is_none() && !self.stack.is_empty();
        if in_app && in_app_after && !is_nav && self.roll(FaultKind::Anr) {
            self.counters.bump(FaultKind::Anr);
            self.sys = Some(SysDialog::Anr);
            self.touch();
        }
        Ok(())
    }

    fn apply(&mut self, op: Op<'_>) -> Result<(), DeviceError> {
        if !matches!(op, Op::Key(KEYCODE_BACK)) {
            self.exit_armed = false;
        }
        match op {
            // A press held at one point is a click when the finger lifts: no simulated
            // control is long-clickable (`View.onTouchEvent`).
            Op::Tap(x, y) | Op::LongPress(x, y) => {
                let hit = self.current_layout().hit_at(x, y).clone();
                self.on_hit(hit);
            }
            // A swipe that never leaves the touch slop is a press where it started,
            // and a press on a view that is not long-clickable is a click when the
            // finger lifts (`View.onTouchEvent`): DroidBot's scrolls
            // (`ScrollEvent.send` drags from the view's centre to its centre for
            // 500 ms) tap whatever lies under the scrollable's centre on a phone.
            Op::Swipe(x1, y1, x2, y2)
                if (x2 - x1).abs() <= TOUCH_SLOP && (y2 - y1).abs() <= TOUCH_SLOP =>
            {
                let hit = self.current_layout().hit_at(x1, y1).clone();
                self.on_hit(hit);
            }
            Op::Swipe(x1, y1, x2, y2) => self.on_swipe(x1, y1, x2, y2),
            Op::TypeAt(x, y, text) => {
                let hit = self.current_layout().hit_at(x, y).clone();
                if let Hit::Field { .. } = hit {
                    self.on_hit(hit);
                    self.type_text(text);
                }
            }
            Op::SetTextAt(x, y, text) => {
                let hit = self.current_layout().hit_at(x, y).clone();
                if let Hit::Field { .. } = hit {
                    self.on_hit(hit);
                    self.set_text(text);
                }
            }
            Op::Input(text) => self.type_text(text),
            Op::SetText(text) => self.set_text(text),
            Op::Key(KEYCODE_BACK) => self.back(true),
            Op::Key(KEYCODE_HOME) => {
                self.fg = Foreground::Launcher;
                self.touch();
            }
            Op::Key(KEYCODE_ENTER) => {
                let focus = self.stack.last().and_then(|f| f.focus);
                if self.fg == Foreground::App && self.sys.is_none() {
                    if let Some((s, u16::MAX)) = focus {
                        self.on_hit(Hit::SearchGo { section: s });
                    }
                }
            }
            Op::Key(KEYCODE_DEL) => {
                if let Some(f) = self.stack.last_mut() {
                    if let Some((s, fi)) = f.focus {
                        f.text_mut(s, fi).pop();
                        self.touch();
                    }
                }
            }
            // Other key codes do nothing.
            Op::Key(_) => {}
            Op::Start(package, activity, stop) => {
                if package != self.app.package {
                    if package.is_empty() {
                        return Err(DeviceError::Fatal("am start: no package given".into()));
                    }
                    self.fg = Foreground::External(package.to_string());
                    self.touch();
                    return Ok(());
                }
                if let Some(a) = activity {
                    let launcher = self.launcher_activity();
                    let short_ok = a
                        .strip_prefix('.')
                        .is_some_and(|s| launcher.ends_with(&format!(".{s}")));
                    if a != launcher && !short_ok {
                        return Err(DeviceError::Fatal(format!(
                            "am start {package}/{a}: Permission Denial: activity not exported (only {launcher} can be started)"
                        )));
                    }
                }
                if stop {
                    self.kill();
                }
                self.launch();
            }
            Op::ForceStop(package) => {
                if package == self.app.package {
                    self.kill();
                    if self.fg == Foreground::App {
                        self.fg = Foreground::Launcher;
                    }
                }
            }
        }
        Ok(())
    }

    /// The activity the launcher starts: that of the app's first screen (the welcome or
    /// onboarding screen of an app that has them, else the home screen).
    pub fn launcher_activity(&self) -> String {
        self.app
            .screen(self.app.first_screen())
            .map_or_else(String::new, |s| s.activity.clone())
    }

    /// The screen a new task of the app opens on: the intro while it is due, else the
    /// launch screen.
    pub(crate) fn start_screen(&self) -> &str {
        match &self.app.intro {
            Some(i) if i.every_start || !self.intro_done => &i.screen,
            _ => &self.app.launch,
        }
    }

    /// Whether screen `screen` belongs to the intro flow (it shares the intro's
    /// activity, which is not the launch screen's).
    fn in_intro(&self, screen: u32) -> bool {
        let Some(intro) = &self.app.intro else {
            return false;
        };
        let act = |id: &str| self.app.screen(id).map(|s| s.activity.as_str());
        let this = self
            .app
            .screens
            .get(screen as usize)
            .map(|s| s.activity.as_str());
        this.is_some() && this == act(&intro.screen) && this != act(&self.app.launch)
    }

    fn kill(&mut self) {
        self.alive = false;
        self.stack.clear();
        self.sys = None;
        self.touch();
    }

    fn crash(&mut self) {
        self.kill();
        self.fg = Foreground::Launcher;
    }

    /// `am start` of the launcher activity: resume a live task, else start fresh.
    fn launch(&mut self) {
        self.fg = Foreground::App;
        self.touch();
        if self.alive && !self.stack.is_empty() {
            return;
        }
        if !self.alive {
            self.promo_shown.clear();
            self.sys = None;
            // A cold start loads fresh content: a new content epoch.
            self.cold_starts += 1;
            self.content_epoch = self.content_epoch.wrapping_add(1);
        }
        self.alive = true;
        self.stack.clear();
        if let Some(&l) = self.index.get(self.start_screen()) {
            self.enter(l, 0);
        }
        if self.realism.permission_dialog && !self.permission_answered {
            self.sys = Some(SysDialog::Permission);
        }
    }

    fn enter(&mut self, screen: u32, arg: u32) {
        if !self.intro_done && self.index.get(self.app.launch.as_str()) == Some(&screen) {
            self.intro_done = true;
        }
        let slow = self.realism.slow_screens
            && self
                .app
                .screens
                .get(screen as usize)
                .is_some_and(|s| s.slow);
        self.stack.push(Frame {
            screen,
            bound_at: self.clock,
            arg,
            slow_pending: slow,
            ..Frame::default()
        });
        self.enter_feeds(screen);
        self.touch();
        if self.realism.distraction {
            let promo = self
                .app
                .screens
                .get(screen as usize)
                .and_then(|s| s.promo.as_deref())
                .and_then(|p| self.index.get(p).copied());
            if let Some(p) = promo {
                if self.promo_shown.insert(screen) {
                    self.enter(p, 0);
                }
            }
        }
    }

    /// Entering a screen loads its feeds: the first time, after a cold start since the
    /// last load, or after [`FEED_REENTRY_SECONDS`] away, new items come on top.
    fn enter_feeds(&mut self, screen: u32) {
        if !self.realism.dynamic_content {
            return;
        }
        let app = Arc::clone(&self.app);
        let Some(s) = app.screens.get(screen as usize) else {
            return;
        };
        let (now, cold) = (self.clock, self.cold_starts);
        for (si, sec) in s.sections.iter().enumerate() {
            let Section::List {
                items, feed: true, ..
            } = sec
            else {
                continue;
            };
            let key = (screen, si as u16);
            let salt = self.feed_salt(key);
            match self.feeds.get_mut(&key) {
                None => {
                    self.feeds.insert(
                        key,
                        Feed {
                            head: *items,
                            initial: *items,
                            seen_at: now,
                            cold,
                            ..Feed::default()
                        },
                    );
                }
                Some(f) => {
                    if f.cold != cold || now.saturating_sub(f.seen_at) >= FEED_REENTRY_SECONDS {
                        f.refresh(salt, now);
                        self.content_epoch = self.content_epoch.wrapping_add(1);
                    }
                    f.seen_at = now;
                    f.cold = cold;
                }
            }
        }
    }

    /// The seed of one feed's texts.
    pub(crate) fn feed_salt(&self, key: (u32, u16)) -> u64 {
        mix(self.seed ^ 0xFEED ^ u64::from(key.0) << 24 ^ u64::from(key.1) << 8)
    }

    fn top_screen(&self) -> Option<&SimScreen> {
        self.stack
            .last()
            .and_then(|f| self.app.screens.get(f.screen as usize))
    }

    fn go(&mut self, effect: &Effect) {
        let target = effect.target().and_then(|t| self.index.get(t).copied());
        let from_drawer = self
            .top_screen()
            .is_some_and(|s| s.kind == ScreenKind::Drawer);
        match effect {
            Effect::Open { .. } => {
                if let Some(t) = target {
                    if from_drawer {
                        self.stack.pop();
                    }
                    self.enter(t, 0);
                }
            }
            Effect::Switch { .. } => {
                if let Some(t) = target {
                    if from_drawer {
                        self.stack.pop();
                        self.touch();
                    }
                    // A tap on the selected tab (or drawer item) scrolls it to the top
                    // and changes nothing else.
                    if let Some(f) = self.stack.last_mut().filter(|f| f.screen == t) {
                        if f.scroll != 0 {
                            f.scroll = 0;
                            self.touch();
                        }
                        return;
                    }
                    self.stack.pop();
                    self.enter(t, 0);
                }
            }
            Effect::Back => self.back(false),
            // Toggle, Step, Login and Leave are handled by `on_hit`, which knows the control.
            Effect::None
            | Effect::Toggle
            | Effect::Step { .. }
            | Effect::Login { .. }
            | Effect::Leave { .. } => {}
        }
    }

    fn on_hit(&mut self, hit: Hit) {
        match hit {
            Hit::None | Hit::Scroll { .. } => {}
            Hit::LauncherIcon => self.launch(),
            Hit::Permission { .. } => {
                self.permission_answered = true;
                self.sys = None;
                self.touch();
            }
            Hit::AnrWait => {
                self.sys = None;
                self.touch();
            }
            Hit::AnrClose => self.crash(),
            Hit::Back => self.back(false),
            Hit::Ad { package } => {
                self.fg = Foreground::External(package);
                self.touch();
            }
            Hit::Field { section, field } => {
                if let Some(f) = self.stack.last_mut() {
                    f.focus = Some((section, field));
                    self.touch();
                }
            }
            Hit::SearchGo { section } => {
                let Some(frame) = self.stack.last() else {
                    return;
                };
                let Some(screen) = self.app.screens.get(frame.screen as usize) else {
                    return;
                };
                if let Some(Section::Search { results, .. }) = screen.sections.get(section as usize)
                {
                    let query = frame.text_of(section, u16::MAX).unwrap_or("");
                    let arg = render::hash_str(query) as u32;
                    if let Some(&t) = self.index.get(results.as_str()) {
                        if self.maybe_crash() {
                            return;
                        }
                        self.enter(t, arg);
                    }
                }
            }
            Hit::Item { section, item } => {
                let Some(frame) = self.stack.last() else {
                    return;
                };
                let from = frame.screen;
                let Some(screen) = self.app.screens.get(from as usize) else {
                    return;
                };
                if let Some(Section::List { item: tmpl, .. }) =
                    screen.sections.get(section as usize)
                {
                    let target = tmpl
                        .opens
                        .as_deref()
                        .and_then(|o| self.index.get(o).copied());
                    if let Some(t) = target {
                        if self.maybe_crash() {
                            return;
                        }
                        let arg = (mix(u64::from(from) << 16 | u64::from(section)) as u32) ^ item;
                        self.enter(t, arg);
                    }
                }
            }
            Hit::Control { section, control } => {
                let Some(frame) = self.stack.last() else {
                    return;
                };
                let screen_idx = frame.screen;
                let arg = frame.arg;
                let app = Arc::clone(&self.app);
                let Some(screen) = app.screens.get(screen_idx as usize) else {
                    return;
                };
                let Some(sec) = screen.sections.get(section as usize) else {
                    return;
                };
                let Some(c) = section_controls(sec).get(control as usize).copied() else {
                    return;
                };
                if self.maybe_crash() {
                    return;
                }
                match &c.on_tap {
                    Effect::Step { .. } => {
                        let key = (screen_idx, arg, section, control);
                        *self.stepped.entry(key).or_default() += 1;
                        self.touch();
                    }
                    Effect::Toggle => {
                        let key = (screen_idx, section, control);
                        if !self.toggles.remove(&key) {
                            self.toggles.insert(key);
                        }
                        self.touch();
                    }
                    Effect::Login { screen: target } => {
                        if self.realism.login_walls {
                            if let Some(f) = self.stack.last_mut() {
                                f.error = true;
                            }
                            self.touch();
                        } else if let Some(&t) = self.index.get(target.as_str()) {
                            self.enter(t, 0);
                        }
                    }
                    Effect::Leave { package } => {
                        self.fg = Foreground::External(package.clone());
                        self.touch();
                    }
                    other => self.go(other),
                }
            }
        }
    }

    /// Realism "crashes": a tap on a crashy screen may crash the app.
    fn maybe_crash(&mut self) -> bool {
        let crashy = self.realism.crashes && self.top_screen().is_some_and(|s| s.crashy);
        if crashy && self.rng.random_bool(self.app.crash_rate) {
            self.crash();
            return true;
        }
        false
    }

    fn on_swipe(&mut self, x1: i32, y1: i32, x2: i32, y2: i32) {
        let Some(Hit::Scroll {
            section,
            positions,
            visible,
        }) = self.current_layout().scroll_at(x1, y1).cloned()
        else {
            return;
        };
        let dy = y2 - y1;
        if dy.abs() < 50 || dy.abs() < (x2 - x1).abs() {
            return;
        }
        let max = positions.saturating_sub(visible);
        let page = visible.saturating_sub(1).max(1);
        let mut pulled = None;
        if let Some(f) = self.stack.last_mut() {
            let before = f.scroll;
            f.scroll = if dy < 0 {
                (f.scroll + page).min(max)
            } else {
                f.scroll.saturating_sub(page)
            };
            if f.scroll != before {
                f.bound_at = self.clock;
                self.touch();
            } else if dy > 0 && before == 0 {
                pulled = Some((f.screen, section));
            }
        }
        // Pull-to-refresh: a downward swipe on a feed already at the top.
        if let Some(key) = pulled.filter(|_| self.realism.dynamic_content) {
            let salt = self.feed_salt(key);
            let now = self.clock;
            if let Some(f) = self.feeds.get_mut(&key) {
                f.refresh(salt, now);
                self.content_epoch = self.content_epoch.wrapping_add(1);
                if let Some(top) = self.stack.last_mut() {
                    top.bound_at = now;
                }
                self.touch();
            }
        }
    }

    fn type_text(&mut self, text: &str) {
        if self.fg != Foreground::App || self.sys.is_some() {
            return;
        }
        if let Some(f) = self.stack.last_mut() {
            if let Some((s, fi)) = f.focus {
                let t = f.text_mut(s, fi);
                // Fields hold at most 256 characters, like a maxLength-bounded EditText.
                for c in text.chars() {
                    if t.chars().count() >= 256 {
                        break;
                    }
                    t.push(c);
                }
                self.touch();
            }
        }
    }

    /// Sets the focused field's text to `text` (at most 256 characters).
    fn set_text(&mut self, text: &str) {
        if self.fg != Foreground::App || self.sys.is_some() {
            return;
        }
        if let Some(f) = self.stack.last_mut() {
            if let Some((s, fi)) = f.focus {
                let t = f.text_mut(s, fi);
                t.clear();
                t.extend(text.chars().take(256));
                self.touch();
            }
        }
    }

    /// BACK. `key`: the system key (faults may apply), not an in-app Back control.
    fn back(&mut self, key: bool) {
        self.touch();
        match &self.fg {
            Foreground::Launcher => return,
            Foreground::External(_) => {
                self.fg = if self.alive && !self.stack.is_empty() {
                    Foreground::App
                } else {
                    Foreground::Launcher
                };
                return;
            }
            Foreground::App => {}
        }
        if self.sys.take().is_some() {
            return;
        }
        if self.stack.is_empty() {
            self.fg = Foreground::Launcher;
            return;
        }
        let launch = self.index.get(self.app.launch.as_str()).copied();
        if key && self.roll(FaultKind::BackElsewhere) {
            self.counters.bump(FaultKind::BackElsewhere);
            if self.stack.len() >= 3 {
                // Lands further down the stack than the screen below.
                let depth = self.rng.random_range(0..self.stack.len() - 2);
                self.stack.truncate(depth + 1);
            }
            // Otherwise the BACK is lost: the app stays where it was.
            return;
        }
        let rule = self.top_screen().map_or(BackRule::Pop, |s| s.back);
        // The quirks belong to the system BACK key; an in-app Cancel/OK/up always pops.
        if key && self.realism.back_quirks {
            match rule {
                BackRule::Swallow => return,
                BackRule::HomeTab => {
                    if let Some(l) = launch {
                        self.back_to_home(l);
                        return;
                    }
                }
                BackRule::Pop => {}
            }
        }
        if self.stack.len() >= 2 {
            // The screen below shows as it was left (its scroll, texts and feed items).
            self.stack.pop();
            return;
        }
        // At the root of the task.
        let root = self.stack.last().map(|f| f.screen);
        let at_home = root == launch;
        // BACK in the intro flow leaves the app, as Android's default does.
        let in_intro = root.is_some_and(|r| self.in_intro(r));
        if self.realism.back_quirks && !in_intro {
            if !at_home {
                if let Some(l) = launch {
                    self.back_to_home(l);
                    return;
                }
            }
            if !self.exit_armed {
                // "Press back again to exit" (a toast: not in the dump).
                self.exit_armed = true;
                return;
            }
        }
        self.exit_armed = false;
        self.stack.clear();
        self.fg = Foreground::Launcher;
    }

    /// BACK that lands on the home screen (`launch`): when home is still at the bottom of
    /// the back stack, the screens above it are dropped and it shows as it was left (its
    /// scroll, texts and feed items, like any screen BACK returns to); otherwise the task
    /// is cleared and home is entered anew.
    fn back_to_home(&mut self, launch: u32) {
        if self.stack.first().is_some_and(|f| f.screen == launch) {
            self.stack.truncate(1);
            self.touch();
        } else {
            self.stack.clear();
            self.enter(launch, 0);
        }
    }

    fn state_truth(&self) -> TruthScreen {
        match &self.fg {
            Foreground::Launcher => TruthScreen::system("launcher"),
            Foreground::External(p) => TruthScreen::system(&format!("external:{p}")),
            Foreground::App => match self.sys {
                Some(SysDialog::Permission) => TruthScreen::system("system:permission"),
                Some(SysDialog::Anr) => TruthScreen::system("system:anr"),
                None => self
                    .top_screen()
                    .map_or_else(|| TruthScreen::system("launcher"), TruthScreen::app),
            },
        }
    }

    fn observe_inner(&mut self) -> Result<Observation, DeviceError> {
        self.disconnect_check()?;
        if self.roll(FaultKind::Timeout) {
            self.counters.bump(FaultKind::Timeout);
            return Err(DeviceError::Transient(
                "uiautomator dump timed out after 10 s".into(),
            ));
        }
        if self.roll(FaultKind::DumpFail) {
            self.counters.bump(FaultKind::DumpFail);
            return Err(DeviceError::Transient(
                "ERROR: could not get idle state".into(),
            ));
        }
        if self.fg == Foreground::App && self.sys.is_none() {
            if let Some(f) = self.stack.last_mut() {
                if f.slow_pending {
                    f.slow_pending = false;
                    return Err(DeviceError::Transient(
                        "ERROR: could not get idle state (screen still loading)".into(),
                    ));
                }
            }
        }
        let want_shot = self.screenshots;
        let stale = self.roll(FaultKind::StaleDump);
        let (package, activity) = self.current_focus();
        let layout = self.current_layout();
        let truth = layout.truth.clone();
        let xml = render::to_xml(&layout.screen);
        let screenshot = if want_shot {
            render::screenshot_png(layout)
        } else {
            None
        };
        let (xml, truth) = match (stale, self.last_dump.take()) {
            (true, Some((old_xml, old_truth))) if old_xml != xml => {
                self.counters.bump(FaultKind::StaleDump);
                self.last_dump = Some((xml, truth));
                (old_xml, old_truth)
            }
            // Keeping a copy costs a string copy per observe: only when stale dumps
            // can be injected.
            (_, _) if self.faults.rate(FaultKind::StaleDump) > 0.0 => {
                self.last_dump = Some((xml.clone(), truth.clone()));
                (xml, truth)
            }
            (_, _) => (xml, truth),
        };
        let screenshot = if screenshot.is_some() && self.roll(FaultKind::NoScreenshot) {
            self.counters.bump(FaultKind::NoScreenshot);
            None
        } else {
            screenshot
        };
        self.observed = Some(truth);
        let app_in_task = self
            .task_stack()
            .first()
            .is_some_and(|t| t.iter().any(|(p, _)| *p == self.app.package));
        Ok(Observation {
            xml,
            screenshot,
            package: Some(package),
            activity: Some(activity),
            app_in_task: Some(app_in_task),
        })
    }
}

impl Device for SimDevice {
    fn app_package(&self) -> &str {
        &self.app.package
    }

    fn screen_size(&self) -> (u32, u32) {
        (render::WIDTH as u32, render::HEIGHT as u32)
    }

    fn observe(&mut self) -> Result<Observation, DeviceError> {
        self.observe_inner()
    }

    fn perform(&mut self, action: &Action) -> Result<(), DeviceError> {
        match action {
            Action::Tap { target } => {
                let p = target.bounds.center();
                self.act(Op::Tap(p.x, p.y))
            }
            Action::LongPress { target } => {
                let p = target.bounds.center();
                self.act(Op::LongPress(p.x, p.y))
            }
            Action::Swipe { from, to, .. } => self.act(Op::Swipe(from.x, from.y, to.x, to.y)),
            // A type action sets the field's text, as DroidBot's `SetTextEvent` does
            // through its IME (docs/explorer.md); `input text` (`input_text`,
            // `type_at_appending`) appends.
            Action::TypeText { target, text } => {
                let p = target.bounds.center();
                self.act(Op::SetTextAt(p.x, p.y, text))
            }
            Action::Back => self.act(Op::Key(KEYCODE_BACK)),
            Action::Home => self.act(Op::Key(KEYCODE_HOME)),
            Action::Launch { package, activity } => {
                self.act(Op::Start(package, activity.as_deref(), false))
            }
        }
    }

    fn restart_app(&mut self) -> Result<(), DeviceError> {
        let package = self.app.package.clone();
        self.act(Op::Start(&package, None, true))
    }

    fn stop_app(&mut self) -> Result<(), DeviceError> {
        let package = self.app.package.clone();
        self.act(Op::ForceStop(&package))
    }
}

/// Where a move of the [`OracleView`] leads, as the simulator's model says.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum OracleTarget {
    /// Opens or switches to this functional or distraction screen.
    Screen(String),
    /// Goes back (an in-app Back control, a drawer's scrim).
    Back,
    /// Dismisses a system dialog (permission, ANR) and shows the app below.
    Dismiss,
    /// Starts the app from the launcher.
    Launch,
}

/// What the `oracle` policy reads from the simulator: the truth of the current
/// screen, the back stack and every move the current rendering offers. For measurement
/// only: no prior or dataset is built from it.
#[derive(Clone, Debug)]
pub struct OracleView {
    /// The screen shown now.
    pub here: TruthScreen,
    /// Screen ids of the back stack, bottom first (empty when the app is not in front).
    pub stack: Vec<String>,
    /// Taps on the current rendering and where each leads.
    pub moves: Vec<(Action, OracleTarget)>,
    /// The screen a restart opens now (the intro while it is due, else the launch
    /// screen).
    pub start: String,
}

/// The app's screen graph as the `oracle` policy reads it: for each screen, the screens
/// one tap away; the screens reachable without credentials; the launch screen.
pub type OracleGraph = (HashMap<String, Vec<String>>, BTreeSet<String>, String);

/// A device whose model the `oracle` policy may read (the simulator, and the wrappers
/// that measure it).
pub trait OracleDevice: Device {
    /// The device as a plain [`Device`].
    fn as_device(&mut self) -> &mut dyn Device;
    /// The current screen, the back stack and the moves it offers.
    fn oracle_view(&mut self) -> OracleView;
    /// The app's screen graph: for each screen, the screens one tap away (with login
    /// walls as the realism says), the screens reachable without credentials and the
    /// launch screen.
    fn oracle_graph(&self) -> OracleGraph;
}

impl OracleDevice for SimDevice {
    fn as_device(&mut self) -> &mut dyn Device {
        self
    }

    fn oracle_view(&mut self) -> OracleView {
        let here = self.state_truth();
        let stack: Vec<String> = if self.fg == Foreground::App {
            self.stack
                .iter()
                .filter_map(|f| self.app.screens.get(f.screen as usize))
                .map(|s| s.id.clone())
                .collect()
        } else {
            Vec::new()
        };
        let app = Arc::clone(&self.app);
        let top = self.stack.last().map(|f| f.screen);
        let login_walls = self.realism.login_walls;
        let layout = self.current_layout().clone();
        let mut moves = Vec::new();
        let screen_of = |i: u32| app.screens.get(i as usize);
        for (i, hit) in layout.hits.iter().enumerate() {
            let target =
                match hit {
                    Hit::Back => Some(OracleTarget::Back),
                    Hit::Permission { allow: true } | Hit::AnrWait => Some(OracleTarget::Dismiss),
                    Hit::LauncherIcon => Some(OracleTarget::Launch),
                    Hit::Item { section, .. } => top.and_then(screen_of).and_then(|s| {
                        match s.sections.get(*section as usize) {
                            Some(Section::List { item, .. }) => {
                                item.opens.clone().map(OracleTarget::Screen)
                            }
                            _ => None,
                        }
                    }),
                    Hit::SearchGo { section } => top.and_then(screen_of).and_then(|s| {
                        match s.sections.get(*section as usize) {
                            Some(Section::Search { results, .. }) => {
                                Some(OracleTarget::Screen(results.clone()))
                            }
                            _ => None,
                        }
                    }),
                    Hit::Control { section, control } => top
                        .and_then(screen_of)
                        .and_then(|s| s.sections.get(*section as usize))
                        .and_then(|sec| section_controls(sec).get(*control as usize).copied())
                        .and_then(|c| match &c.on_tap {
                            Effect::Open { screen } | Effect::Switch { screen } => {
                                Some(OracleTarget::Screen(screen.clone()))
                            }
                            Effect::Login { screen } if !login_walls => {
                                Some(OracleTarget::Screen(screen.clone()))
                            }
                            Effect::Back => Some(OracleTarget::Back),
                            _ => None,
                        }),
                    _ => None,
                };
            if let (Some(t), Some(n)) = (target, layout.screen.nodes.get(i)) {
                let action = Action::Tap {
                    target: sage_graph::Target::of(&layout.screen, n),
                };
                moves.push((action, t));
            }
        }
        OracleView {
            here,
            stack,
            moves,
            start: self.start_screen().to_string(),
        }
    }

    fn oracle_graph(&self) -> OracleGraph {
        (
            self.app.successors(&self.realism),
            self.app.reachable(&self.realism),
            self.start_screen().to_string(),
        )
    }
}

impl SimTruth for SimDevice {
    fn current_truth(&self) -> TruthScreen {
        self.state_truth()
    }

    fn observed_truth(&self) -> Option<&TruthScreen> {
        self.observed.as_ref()
    }

    fn reachable_truth(&self) -> BTreeSet<String> {
        self.app.reachable(&self.realism)
    }
}
