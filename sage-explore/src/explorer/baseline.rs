//! The baselines, in the same framework as SAGE: DroidBot's `dfs-greedy` and
//! `bfs-greedy` (`UtgGreedySearchPolicy`) and a Monkey-like `random`.
//!
//! The greedy baselines follow DroidBot at commit
//! `52aeea4a937cdeffb9c0c87be0e5e91b9e33d3c6` of honeynet/droidbot (2023-11-16), files
//! `droidbot/input_policy.py`, `droidbot/device_state.py`, `droidbot/utg.py` and
//! `droidbot/input_event.py`, quirks included; docs/explorer.md has the table that maps
//! each behaviour to its DroidBot function. In short:
//! - a state is `DeviceState.state_str`: the md5 of the foreground activity
//!   (`package/activity`) plus the sorted set of view signatures (class, resource-id,
//!   text up to 50 characters, enabled / checked / selected; `None` for an empty one),
//!   the very string DroidBot computes for the same dump;
//! - an event's identity is `InputEvent.get_event_str`: its kind, the state string and
//!   the view's `view_str` (activity, the view's signature, its ancestors' and its
//!   direct children's signatures; no bounds), so identical views are one event;
//! - the possible events are `get_possible_input`'s of the current observation, in its
//!   order (a touch goes where its view is now); BACK goes last (DFS) or first (BFS),
//!   and a state is "explored" when its possible events are, BACK not counted
//!   (`UTG.is_state_explored`);
//! - a scroll is a drag from the view's centre to its centre: `ScrollEvent.send` tests
//!   the directions "UP"/"DOWN"/"LEFT"/"RIGHT" while `get_possible_input` makes them in
//!   lower case, so no branch moves the end point;
//! - a self-loop makes the event ineffective and removes it from the graph's edges
//!   (`UTG.add_transition`); an edge left without events stays in the graph;
//! - navigation takes the shortest path of the own graph (networkx's bidirectional
//!   search, ties broken as it breaks them) to a reachable foreground state not
//!   explored and not missed, the first in the order CPython iterates the set of
//!   reachable states under `PYTHONHASHSEED` = the run seed ([`super::pyset`]; not by
//!   distance); a navigation that does not arrive marks its target missed, and so does
//!   a target whose path runs through an edge without events (DroidBot's exception and
//!   retry); a missed state is dropped from the set on arrival;
//! - a set-text event touches its view, then sets the text (`SetTextEvent.send`): two
//!   device actions in one event;
//! - no target: a stop intent (force-stop); the next step sees the app gone and sends
//!   the start intent; after more than 5 restarts in a row that lead nowhere, random
//!   mode (a random possible event instead of the stop);
//! - the app's activity depth comes from the foreground task (`Observation::app_in_task`):
//!   another app in a task of its own (an ad's store page) is depth -1, and the start
//!   intent is sent; outside the app but with the app in the task stack: 5 steps of
//!   exploring, then BACK, then after 10 a stop intent.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt::Write as _;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_graph::{Action, Node, Screen, Target};
use serde::{Deserialize, Serialize};

use super::candidate::{actionable, editable, fnv1a};
use super::pyset::{PyStrHash, set_order};
use super::session::{Event, Here, Session};
use crate::device::Device;
use crate::error::ExploreResult;

/// DroidBot's search order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchOrder {
    /// `dfs-greedy`: BACK is the last event of every state.
    Dfs,
    /// `bfs-greedy`: BACK is the first event of every state.
    Bfs,
}

/// `DeviceState.__get_view_signature`: `[class]C[resource_id]R[text]T[enabled,checked,
/// selected]`, a text longer than 50 characters counting as `None`.
fn view_signature(n: &sage_graph::Node) -> String {
    // DroidBot's view dicts hold `None` for an attribute the dump leaves empty, and
    // `__safe_dict_get` turns it into the string "None".
    fn or_none(v: &str) -> &str {
        if v.is_empty() { "None" } else { v }
    }
    let f = &n.flags;
    let text = if n.text.chars().count() > 50 {
        "None"
    } else {
        or_none(&n.text)
    };
    let mut sig = String::with_capacity(64);
    let _ = write!(
        sig,
        "[class]{}[resource_id]{}[text]{}[{},{},{}]",
        or_none(&n.class),
        or_none(&n.resource_id),
        text,
        if f.enabled { "enabled" } else { "" },
        if f.checked { "checked" } else { "" },
        if f.selected { "selected" } else { "" },
    );
    sig
}

/// DroidBot's state string (`DeviceState.__get_state_str`): the md5 hex digest of the
/// foreground activity followed by the sorted set of view signatures
/// `[class]C[resource_id]R[text]T[enabled,checked,selected]` in braces, an empty
/// attribute and a text longer than 50 characters counting as `None`. With the
/// activity as DroidBot reads it ([`droidbot_foreground`]) it is DroidBot's own
/// `state_str` of the same dump.
pub fn droidbot_state_key(activity: Option<&str>, screen: &Screen) -> String {
    let sigs: BTreeSet<String> = screen.nodes.iter().map(view_signature).collect();
    let mut s = String::from(activity.unwrap_or("None"));
    s.push('{');
    for (k, sig) in sigs.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        s.push_str(sig);
    }
    s.push('}');
    droidbot_md5(&s)
}

/// The md5 hex digest of `s`, as DroidBot's `hashlib.md5(s.encode()).hexdigest()`
/// gives it: how DroidBot turns its raw state and view strings into `state_str` and
/// `view_str`.
pub fn droidbot_md5(s: &str) -> String {
    use md5::{Digest, Md5};
    let mut out = String::with_capacity(32);
    for b in Md5::digest(s.as_bytes()) {
        let _ = write!(out, "{b:02x}");
    }
    out
}

/// The foreground activity as DroidBot's `Device.get_top_activity_name` reads it from
/// `dumpsys activity activities`: the component of the top activity record,
/// `package/activity`.
pub fn droidbot_foreground(package: Option<&str>, activity: Option<&str>) -> Option<String> {
    let activity = activity?;
    Some(match package {
        Some(p) if !p.is_empty() && !activity.contains('/') => format!("{p}/{activity}"),
        _ => activity.to_string(),
    })
}

/// DroidBot's `DeviceState.__get_view_str` of node `i`: the activity, the node's
/// signature, its ancestors' signatures from the root, and its direct children's
/// signatures sorted (`get_all_children` drops its `set.union` result, so only direct
/// children count); its md5 hex digest, as DroidBot's. No bounds: identical views in
/// one state are one view.
pub fn droidbot_view_str(activity: Option<&str>, screen: &Screen, i: usize) -> String {
    let Some(n) = screen.nodes.get(i) else {
        return String::new();
    };
    let mut parents = Vec::new();
    let mut p = n.parent;
    while let Some(j) = p {
        let Some(pn) = screen.nodes.get(j as usize) else {
            break;
        };
        parents.push(view_signature(pn));
        p = pn.parent;
    }
    parents.reverse();
    let mut children: Vec<String> = n
        .children
        .iter()
        .filter_map(|c| screen.nodes.get(*c as usize))
        .map(view_signature)
        .collect();
    children.sort();
    let s = format!(
        "Activity:{}\nSelf:{}\nParents:{}\nChildren:{}",
        activity.unwrap_or("None"),
        view_signature(n),
        parents.join("//"),
        children.join("||")
    );
    droidbot_md5(&s)
}

/// One possible input event of a state.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputEvent {
    /// The action.
    pub action: Action,
    /// DroidBot's event string (`InputEvent.get_event_str`): kind, state and view.
    pub key: String,
}

/// `UIEvent.view_str`: the state, the view's `view_str` and a short signature
/// (activity short name, class short name, the first 10 characters of the text).
fn event_view(activity: Option<&str>, state: &str, screen: &Screen, i: usize) -> String {
    let n = &screen.nodes[i];
    let act = activity.unwrap_or("None");
    let act_short = act.rsplit('.').next().unwrap_or(act);
    let class_short = n.class.rsplit('.').next().unwrap_or(&n.class);
    let text: String = n.text.replace('\n', "\\n").chars().take(10).collect();
    format!(
        "state={state}, view={}({act_short}/{class_short}-{text})",
        droidbot_view_str(activity, screen, i)
    )
}

/// DroidBot's BACK event of a state (`KeyEvent.get_event_str`).
fn back_event(state: &str) -> InputEvent {
    InputEvent {
        action: Action::Back,
        key: format!("KeyEvent(state={state}, name=BACK)"),
    }
}

/// The views `get_possible_input` looks at, in node order: enabled and visible
/// ([`actionable`]), the system bars' backgrounds left out.
pub(crate) fn droidbot_enabled(screen: &Screen) -> Vec<usize> {
    screen
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| {
            actionable(n)
                && n.resource_id != "android:id/navigationBarBackground"
                && n.resource_id != "android:id/statusBarBackground"
        })
        .map(|(i, _)| i)
        .collect()
}

/// Whether `get_possible_input` keeps a view from its leaf touches: it was touched as
/// clickable or checkable, or given text as editable.
pub(crate) fn droidbot_touch_excluded(n: &Node) -> bool {
    n.flags.clickable || n.flags.checkable || editable(n)
}

/// DroidBot's possible inputs of a screen (`DeviceState.get_possible_input`, without
/// BACK), in its order: touches on clickable views, four scrolls on scrollable views,
/// touches on checkable views, long touches on long-clickable views, text on editable
/// views, then touches on every leaf not excluded. (DroidBot means to leave out the
/// children of clickable views but does not: its `set.union` result is dropped; so do
/// we.) Keys are DroidBot's event strings for state `state` (see
/// [`droidbot_state_key`]); two events with one key are one event to the search.
pub fn droidbot_inputs(activity: Option<&str>, state: &str, screen: &Screen) -> Vec<InputEvent> {
    let enabled = droidbot_enabled(screen);
    let node = |i: usize| &screen.nodes[i];
    let touch = |i: usize| InputEvent {
        action: Action::Tap {
            target: Target::of(screen, node(i)),
        },
        key: format!("TouchEvent({})", event_view(activity, state, screen, i)),
    };
    let mut out = Vec::new();
    for &i in &enabled {
        if node(i).flags.clickable {
            out.push(touch(i));
        }
    }
    for &i in &enabled {
        if node(i).flags.scrollable {
            let n = node(i);
            let c = n.bounds.center();
            for dir in ["up", "down", "left", "right"] {
                out.push(InputEvent {
                    // `ScrollEvent.send` compares with upper-case names: the drag
                    // starts and ends at the centre.
                    action: Action::Swipe {
                        from: c,
                        to: c,
                        target: Some(Target::of(screen, n)),
                    },
                    key: format!(
                        "ScrollEvent({}, direction={dir})",
                        event_view(activity, state, screen, i)
                    ),
                });
            }
        }
    }
    for &i in &enabled {
        if node(i).flags.checkable {
            out.push(touch(i));
        }
    }
    for &i in &enabled {
        if node(i).flags.long_clickable {
            out.push(InputEvent {
                action: Action::LongPress {
                    target: Target::of(screen, node(i)),
                },
                key: format!("LongTouchEvent({})", event_view(activity, state, screen, i)),
            });
        }
    }
    for &i in &enabled {
        if editable(node(i)) {
            out.push(InputEvent {
                action: Action::TypeText {
                    target: Target::of(screen, node(i)),
                    text: "Hello World".into(),
                },
                key: format!("SetTextEvent({})", event_view(activity, state, screen, i)),
            });
        }
    }
    for &i in &enabled {
        if node(i).children.is_empty() && !droidbot_touch_excluded(node(i)) {
            out.push(touch(i));
        }
    }
    out
}

/// [`droidbot_inputs`] of a screen on its own (no activity, an empty state string).
pub fn droidbot_events(screen: &Screen) -> Vec<InputEvent> {
    droidbot_inputs(None, "", screen)
}

/// What a greedy step sends.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GreedyMove {
    /// A UI event or BACK.
    Input(Action),
    /// The start intent (`am start` of the launcher activity).
    Start,
    /// The stop intent (`am force-stop`).
    Stop,
}

/// One state of DroidBot's own transition graph (`UTG.G`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GreedyState {
    /// Possible events (BACK not among them), in `get_possible_input`'s order.
    pub events: Vec<InputEvent>,
    /// Whether the state is in the app (DroidBot's "activity depth 0").
    pub foreground: bool,
    /// Edges to other states in insertion order, each with its events (event string
    /// and move) in insertion order; an edge whose events were all removed stays.
    pub edges: Vec<(String, Vec<(String, GreedyMove)>)>,
}

/// The last flags of DroidBot's event trace (`__event_trace`), of which the policy
/// only reads the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TraceFlag {
    /// `+start_app`.
    StartApp,
    /// `+stop_app`.
    StopApp,
    /// `+explore`.
    Explore,
    /// `+navigate`.
    Navigate,
}

/// The serialisable state of a greedy baseline.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GreedyMemory {
    /// The transition graph, by state key.
    pub utg: BTreeMap<String, GreedyState>,
    /// Event strings tried (`effective_event_strs` and `ineffective_event_strs`).
    pub tried: BTreeSet<String>,
    /// Event strings that led nowhere (self-loops).
    pub ineffective: BTreeSet<String>,
    /// States known explored (`explored_state_strs`).
    pub explored_states: BTreeSet<String>,
    /// The state and the event sent last, with its move (to record its transition).
    pub last: Option<(String, String, GreedyMove)>,
    /// Current navigation target and the length of its path when chosen.
    pub nav_target: Option<(String, usize)>,
    /// Navigation targets that could not be reached.
    pub missed: BTreeSet<String>,
    /// Consecutive steps outside the app.
    pub steps_outside: u32,
    /// Restarts in a row that led nowhere.
    pub restarts: u32,
    /// DroidBot's random mode (after more than 5 such restarts).
    pub random_explore: bool,
    /// The last two flags of the event trace.
    pub trace: Vec<TraceFlag>,
    /// Each state's predecessors in the order their edges into it were added
    /// (networkx's `G.pred`, which `nx.shortest_path` walks backwards).
    #[serde(default)]
    pub preds: BTreeMap<String, Vec<String>>,
}

impl GreedyMemory {
    /// Rebuilds [`GreedyMemory::preds`] from the edges when a checkpoint written before
    /// it existed left it empty: every edge's source under its target, the sources in
    /// state order (the order their edges were added is not recorded there), so
    /// navigation finds paths again after such a resume.
    pub fn restore_preds(&mut self) {
        if !self.preds.is_empty() {
            return;
        }
        for (from, st) in &self.utg {
            for (to, _) in &st.edges {
                self.preds.entry(to.clone()).or_default().push(from.clone());
            }
        }
    }

    fn trace_ends(&self, flags: &[TraceFlag]) -> bool {
        self.trace.ends_with(flags)
    }

    fn push_trace(&mut self, f: TraceFlag) {
        self.trace.push(f);
        if self.trace.len() > 2 {
            self.trace.remove(0);
        }
    }
}

/// DroidBot's UtgGreedySearchPolicy (`dfs-greedy`, `bfs-greedy`).
#[derive(Clone, Debug)]
pub struct GreedyExplorer {
    /// DFS or BFS.
    pub order: SearchOrder,
    /// DroidBot's `-random` (`random_input`): shuffle the possible events on every
    /// step, the reachable states and each edge's events, from a stream seeded by the
    /// run seed and the step. Off by default, as in DroidBot.
    pub shuffle: Option<u64>,
    /// Checkpointable state.
    pub memory: GreedyMemory,
    /// The `PYTHONHASHSEED` of the order in which DroidBot's Python iterates a set of
    /// state strings (`nx.descendants` in `UTG.get_reachable_states`): CPython orders
    /// a set of strings by their hashes, which a per-process secret salts. The run
    /// seed, modulo 2^32 (`PYTHONHASHSEED` takes 0 to 4294967295); the order is
    /// CPython's own ([`super::pyset`]), so a run with seed S picks DroidBot's
    /// navigation targets under `PYTHONHASHSEED=S`.
    pub set_key: u32,
}

/// `MAX_NUM_RESTARTS`.
const MAX_NUM_RESTARTS: u32 = 5;
/// `MAX_NUM_STEPS_OUTSIDE`.
const MAX_STEPS_OUTSIDE: u32 = 5;
/// `MAX_NUM_STEPS_OUTSIDE_KILL`.
const MAX_STEPS_OUTSIDE_KILL: u32 = 10;
const START_KEY: &str = "IntentEvent(intent=start)";
const STOP_KEY: &str = "IntentEvent(intent=stop)";

/// Where the app is, as DroidBot's `get_app_activity_depth` sees it.
enum Depth {
    /// Foreground (depth 0).
    Foreground,
    /// In the task stack under another app (depth > 0).
    Background,
    /// Not in the stack (depth -1).
    Gone,
}

impl GreedyExplorer {
    /// A fresh baseline.
    pub fn new(order: SearchOrder) -> Self {
        GreedyExplorer {
            order,
            shuffle: None,
            memory: GreedyMemory::default(),
            set_key: 0,
        }
    }

    /// The same baseline iterating sets as DroidBot's Python does under
    /// `PYTHONHASHSEED` = `seed` modulo 2^32 (the run seed; see
    /// [`GreedyExplorer::set_key`]).
    #[must_use]
    pub fn keyed(mut self, seed: u64) -> Self {
        self.set_key = (seed & u64::from(u32::MAX)) as u32;
        self
    }

    /// DroidBot's `-random` mode with run seed `seed`.
    pub fn shuffled(order: SearchOrder, seed: u64) -> Self {
        GreedyExplorer {
            shuffle: Some(seed),
            ..Self::new(order)
        }
    }

    fn rng(&self, s: &Session, salt: u64) -> Option<ChaCha8Rng> {
        self.shuffle.map(|seed| {
            ChaCha8Rng::seed_from_u64(
                seed ^ s.steps().wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ salt.rotate_left(17),
            )
        })
    }

    /// The current observation's state key, and whether the run meets it for the first
    /// time (it is added to the UTG then).
    fn state_of(&mut self, s: &Session, activity: Option<&str>) -> Option<(String, bool)> {
        let screen = s.current_screen()?;
        let key = droidbot_state_key(activity, screen);
        let foreground = s.here().screen().is_some();
        let new = !self.memory.utg.contains_key(&key);
        if new {
            let events = droidbot_inputs(activity, &key, screen);
            self.memory.utg.insert(
                key.clone(),
                GreedyState {
                    events,
                    foreground,
                    edges: Vec::new(),
                },
            );
        }
        Some((key, new))
    }

    /// `UTG.add_transition`.
    fn add_transition(&mut self, old: &str, event: &str, mv: GreedyMove, new: &str) {
        let m = &mut self.memory;
        m.tried.insert(event.to_string());
        let Some(st) = m.utg.get_mut(old) else {
            return;
        };
        if old == new {
            m.ineffective.insert(event.to_string());
            for (_, evs) in &mut st.edges {
                evs.retain(|(k, _)| k != event);
            }
            return;
        }
        m.ineffective.remove(event);
        let pos = if let Some(p) = st.edges.iter().position(|(to, _)| to == new) {
            p
        } else {
            st.edges.push((new.to_string(), Vec::new()));
            m.preds
                .entry(new.to_string())
                .or_default()
                .push(old.to_string());
            st.edges.len() - 1
        };
        let evs = &mut st.edges[pos].1;
        match evs.iter_mut().find(|(k, _)| k == event) {
            Some(e) => e.1 = mv,
            None => evs.push((event.to_string(), mv)),
        }
    }

    /// Possible events of state `key` not tried yet (BACK not counted; 0 for a state
    /// not in the UTG).
    fn untried(&self, key: &str) -> usize {
        self.memory.utg.get(key).map_or(0, |st| {
            st.events
                .iter()
                .filter(|e| !self.memory.tried.contains(&e.key))
                .count()
        })
    }

    /// `UTG.is_state_explored`: every possible event tried (BACK not counted).
    fn explored(&mut self, key: &str) -> bool {
        if self.memory.explored_states.contains(key) {
            return true;
        }
        if self.untried(key) > 0 {
            return false;
        }
        self.memory.explored_states.insert(key.to_string());
        true
    }

    /// The shortest path of states from `from` to `to` in the own graph that
    /// `nx.shortest_path` returns (over every edge, emptied ones included): networkx's
    /// bidirectional breadth-first search (`_bidirectional_pred_succ`), which grows
    /// the smaller of the two fringes a level at a time, successors in the order
    /// their edges were added and predecessors likewise, and stops at the first state
    /// both sides have met. Of several shortest paths it is that one, not the first a
    /// forward search finds.
    ///
    /// # Complexity
    /// O(V + E).
    fn state_path(&self, from: &str, to: &str) -> Option<Vec<String>> {
        let succ_of = |v: &str| {
            self.memory
                .utg
                .get(v)
                .into_iter()
                .flat_map(|st| st.edges.iter().map(|(t, _)| t))
        };
        let pred_of = |v: &str| self.memory.preds.get(v).into_iter().flatten();
        if from == to {
            return Some(vec![from.to_string()]);
        }
        // pred: towards `from`; succ: towards `to`.
        let mut pred: BTreeMap<String, Option<String>> = BTreeMap::from([(from.to_string(), None)]);
        let mut succ: BTreeMap<String, Option<String>> = BTreeMap::from([(to.to_string(), None)]);
        let mut forward = vec![from.to_string()];
        let mut reverse = vec![to.to_string()];
        let mut meet = None;
        'search: while !forward.is_empty() && !reverse.is_empty() {
            if forward.len() <= reverse.len() {
                for v in std::mem::take(&mut forward) {
                    for w in succ_of(&v) {
                        if !pred.contains_key(w) {
                            forward.push(w.clone());
                            pred.insert(w.clone(), Some(v.clone()));
                        }
                        if succ.contains_key(w) {
                            meet = Some(w.clone());
                            break 'search;
                        }
                    }
                }
            } else {
                for v in std::mem::take(&mut reverse) {
                    for w in pred_of(&v) {
                        if !succ.contains_key(w) {
                            succ.insert(w.clone(), Some(v.clone()));
                            reverse.push(w.clone());
                        }
                        if pred.contains_key(w) {
                            meet = Some(w.clone());
                            break 'search;
                        }
                    }
                }
            }
        }
        let meet = meet?;
        let mut path = Vec::new();
        let mut w = Some(meet.clone());
        while let Some(x) = w {
            w = pred.get(&x).cloned().flatten();
            path.push(x);
        }
        path.reverse();
        let mut w = succ.get(&meet).cloned().flatten();
        while let Some(x) = w {
            w = succ.get(&x).cloned().flatten();
            path.push(x);
        }
        Some(path)
    }

    /// `UTG.get_navigation_steps`: (state, event string, move) along the shortest
    /// path, each hop's first event (a random one in `-random` mode); `None` when there
    /// is no path or a hop has no event left (DroidBot's IndexError, caught there).
    fn navigation_steps(
        &self,
        from: &str,
        to: &str,
        rng: &mut Option<ChaCha8Rng>,
    ) -> Option<Vec<(String, String, GreedyMove)>> {
        let states = self.state_path(from, to)?;
        let mut out = Vec::new();
        for w in states.windows(2) {
            let st = self.memory.utg.get(&w[0])?;
            let (_, evs) = st.edges.iter().find(|(t, _)| *t == w[1])?;
            if evs.is_empty() {
                return None;
            }
            let k = rng.as_mut().map_or(0, |r| r.random_range(0..evs.len()));
            let (key, mv) = evs[k].clone();
            out.push((w[0].clone(), key, mv));
        }
        Some(out)
    }

    /// `UTG.get_reachable_states`: the states reachable in the own graph, in the order
    /// DroidBot's Python iterates the set `nx.descendants` returns: the set built from
    /// `nx.bfs_edges` (breadth first, successors in the order their edges were added),
    /// iterated in CPython's slot order under `PYTHONHASHSEED` =
    /// [`GreedyExplorer::set_key`] ([`super::pyset`]); not by distance.
    fn reachable(&self, from: &str) -> Vec<String> {
        let mut seen = BTreeSet::from([from.to_string()]);
        let mut queue = VecDeque::from([from.to_string()]);
        let mut out = Vec::new();
        while let Some(u) = queue.pop_front() {
            if let Some(st) = self.memory.utg.get(&u) {
                for (v, _) in &st.edges {
                    if seen.insert(v.clone()) {
                        out.push(v.clone());
                        queue.push_back(v.clone());
                    }
                }
            }
        }
        let order = set_order(PyStrHash::from_seed(self.set_key), &out);
        order.into_iter().map(|k| out[k].clone()).collect()
    }

    /// `UtgGreedySearchPolicy.__get_nav_target`.
    fn nav_target(&mut self, cur: &str, rng: &mut Option<ChaCha8Rng>) -> Option<String> {
        if let Some((t, n)) = self.memory.nav_target.clone() {
            if self.memory.trace_ends(&[TraceFlag::Navigate]) {
                match self.navigation_steps(cur, &t, rng) {
                    Some(p) if !p.is_empty() && p.len() <= n => {
                        self.memory.nav_target = Some((t.clone(), p.len()));
                        return Some(t);
                    }
                    _ => {
                        self.memory.missed.insert(t);
                    }
                }
            }
        }
        let mut states = self.reachable(cur);
        if let Some(r) = rng.as_mut() {
            states.shuffle(r);
        }
        for st in states {
            let fg = self.memory.utg.get(&st).is_some_and(|x| x.foreground);
            if !fg || self.memory.missed.contains(&st) || self.explored(&st) {
                continue;
            }
            match self.navigation_steps(cur, &st, rng) {
                Some(p) if !p.is_empty() => {
                    self.memory.nav_target = Some((st.clone(), p.len()));
                    return Some(st);
                }
                Some(_) => {}
                None => {
                    // A path through an edge whose events are all gone: DroidBot's
                    // `len(None)` raises with this state as `__nav_target`, no event is
                    // sent, and `InputPolicy.start` asks again from the same state; the
                    // first branch above then marks the state missed (the trace still
                    // ends with a navigation) and the search goes on. With a trace that
                    // does not end with a navigation DroidBot would ask again forever;
                    // the state is passed over then.
                    if self.memory.trace_ends(&[TraceFlag::Navigate]) {
                        self.memory.missed.insert(st);
                    }
                }
            }
        }
        self.memory.nav_target = None;
        None
    }

    /// Performs the next event (`UtgGreedySearchPolicy.generate_event_based_on_utg`).
    /// Returns `false` when the budget is spent.
    pub fn step(&mut self, s: &mut Session, dev: &mut dyn Device) -> ExploreResult<bool> {
        if s.remaining() == 0 {
            return Ok(false);
        }
        if s.current_screen().is_none() {
            self.memory.last = None;
            if s.steps() == 0 {
                // `InputPolicy.start`: a run's first event is `KillAppEvent` (the stop
                // intent, then HOME); the next step finds the app gone and starts it.
                return Ok(s.kill_app(dev, "KillAppEvent")?.is_some());
            }
            return Ok(s.restart(dev, "no usable dump")?.is_some());
        }
        // DroidBot's `foreground_activity`: `package/activity`.
        let activity = droidbot_foreground(s.current_package(), s.current_activity());
        let Some((cur, new)) = self.state_of(s, activity.as_deref()) else {
            return Ok(s.restart(dev, "no usable dump")?.is_some());
        };
        // DroidBot's add_transition of the previous event.
        if let Some((prev, e, mv)) = self.memory.last.take() {
            self.add_transition(&prev, &e, mv, &cur);
        }
        self.memory.missed.remove(&cur);
        s.log(Event::Droidbot {
            state: cur.clone(),
            new,
            untried: self.untried(&cur),
        });
        // `DeviceState.get_app_activity_depth`: the app's place in the foreground task
        // (`-1` when the task holds none of its activities: the launcher, or another app
        // in a task of its own such as an ad's store page). A device that does not say
        // which task is in front counts every other app as one above the app.
        let depth = match s.here() {
            Here::Outside { package }
                if package.contains("launcher")
                    || package.is_empty()
                    || s.app_in_task() == Some(false) =>
            {
                Depth::Gone
            }
            Here::Outside { .. } => Depth::Background,
            _ => Depth::Foreground,
        };
        match depth {
            Depth::Gone => {
                use TraceFlag::{StartApp, StopApp};
                if self.memory.trace_ends(&[StartApp, StopApp])
                    || self.memory.trace_ends(&[StartApp])
                {
                    self.memory.restarts += 1;
                } else {
                    self.memory.restarts = 0;
                }
                if !self.memory.trace_ends(&[StartApp]) {
                    if self.memory.restarts > MAX_NUM_RESTARTS {
                        self.memory.random_explore = true;
                    } else {
                        self.memory.push_trace(StartApp);
                        return self.send(s, dev, &cur, START_KEY.into(), GreedyMove::Start);
                    }
                }
            }
            Depth::Background => {
                self.memory.steps_outside += 1;
                if self.memory.steps_outside > MAX_STEPS_OUTSIDE {
                    self.memory.push_trace(TraceFlag::Navigate);
                    if self.memory.steps_outside > MAX_STEPS_OUTSIDE_KILL {
                        return self.send(s, dev, &cur, STOP_KEY.into(), GreedyMove::Stop);
                    }
                    let back = back_event(&cur);
                    return self.send(s, dev, &cur, back.key, GreedyMove::Input(back.action));
                }
            }
            Depth::Foreground => self.memory.steps_outside = 0,
        }
        let mut rng = self.rng(s, fnv1a(&cur));
        // `current_state.get_possible_input()`: the events of this observation, so a
        // touch goes where its view is now. One state string can cover layouts that
        // differ (two switches, one on: which one is on is not in the set of
        // signatures); the graph keeps the events of the state's first observation
        // for `is_state_explored` and for the events of its edges, as DroidBot's does.
        let mut events = s
            .current_screen()
            .map(|screen| droidbot_inputs(activity.as_deref(), &cur, screen))
            .unwrap_or_default();
        if let Some(r) = rng.as_mut() {
            events.shuffle(r);
        }
        match self.order {
            SearchOrder::Dfs => events.push(back_event(&cur)),
            SearchOrder::Bfs => events.insert(0, back_event(&cur)),
        }
        if let Some(e) = events.iter().find(|e| !self.memory.tried.contains(&e.key)) {
            self.memory.push_trace(TraceFlag::Explore);
            let e = e.clone();
            return self.send(s, dev, &cur, e.key, GreedyMove::Input(e.action));
        }
        if let Some(target) = self.nav_target(&cur, &mut rng) {
            if let Some(p) = self.navigation_steps(&cur, &target, &mut rng) {
                if let Some((st, key, mv)) = p.into_iter().next() {
                    self.memory.push_trace(TraceFlag::Navigate);
                    s.state.stats.replays += 1;
                    return self.send(s, dev, &st, key, mv);
                }
            }
        }
        if self.memory.random_explore {
            let mut r = rng.unwrap_or_else(|| {
                ChaCha8Rng::seed_from_u64(s.steps().wrapping_mul(0x9e37_79b9_7f4a_7c15))
            });
            let k = r.random_range(0..events.len());
            let e = events[k].clone();
            return self.send(s, dev, &cur, e.key, GreedyMove::Input(e.action));
        }
        self.memory.push_trace(TraceFlag::StopApp);
        self.send(s, dev, &cur, STOP_KEY.into(), GreedyMove::Stop)
    }

    fn send(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        state: &str,
        key: String,
        mv: GreedyMove,
    ) -> ExploreResult<bool> {
        self.memory.last = Some((state.to_string(), key, mv.clone()));
        let landed = match mv {
            GreedyMove::Input(action) => {
                let purpose = if self.memory.trace_ends(&[TraceFlag::Navigate]) {
                    "replay"
                } else {
                    "explore"
                };
                if matches!(action, Action::TypeText { .. }) {
                    s.act(&mut TouchFirst(dev), &action, None, purpose)?
                } else {
                    s.act(dev, &action, None, purpose)?
                }
            }
            GreedyMove::Start => {
                let package = s.app_package().to_string();
                let start = Action::Launch {
                    package,
                    activity: None,
                };
                s.act(dev, &start, None, "start app")?
            }
            GreedyMove::Stop => s.stop_app(dev, "no exploration target")?,
        };
        Ok(landed.is_some())
    }
}

/// DroidBot's `SetTextEvent.send`: a touch on the view, then the text through the
/// IME: two device actions in one event (one step). The device, with a type action
/// sent as a tap on its target followed by the type action.
struct TouchFirst<'a>(&'a mut dyn Device);

impl Device for TouchFirst<'_> {
    fn app_package(&self) -> &str {
        self.0.app_package()
    }

    fn screen_size(&self) -> (u32, u32) {
        self.0.screen_size()
    }

    fn observe(&mut self) -> Result<crate::device::Observation, crate::device::DeviceError> {
        self.0.observe()
    }

    fn perform(&mut self, action: &Action) -> Result<(), crate::device::DeviceError> {
        if let Action::TypeText { target, .. } = action {
            self.0.perform(&Action::Tap {
                target: target.clone(),
            })?;
        }
        self.0.perform(action)
    }

    fn restart_app(&mut self) -> Result<(), crate::device::DeviceError> {
        self.0.restart_app()
    }

    fn stop_app(&mut self) -> Result<(), crate::device::DeviceError> {
        self.0.stop_app()
    }
}

/// The Monkey-like baseline: a uniformly random possible event, BACK one time in ten,
/// a restart when outside the app. Its random stream is derived from (run seed, step).
#[derive(Clone, Copy, Debug)]
pub struct RandomExplorer {
    /// The run seed.
    pub seed: u64,
    /// Consecutive steps outside the app.
    pub outside: u32,
}

impl RandomExplorer {
    /// Performs one random event. Returns `false` when the budget is spent.
    pub fn step(&mut self, s: &mut Session, dev: &mut dyn Device) -> ExploreResult<bool> {
        if s.remaining() == 0 {
            return Ok(false);
        }
        let Some(screen) = s.current_screen().cloned() else {
            let why = if s.steps() == 0 {
                "start"
            } else {
                "no usable dump"
            };
            return Ok(s.restart(dev, why)?.is_some());
        };
        // Like Monkey restricted to a package: events go to whatever is shown (a
        // permission dialog, an ad), and the app is brought back after a few steps
        // outside it or at once from the launcher.
        if let Here::Outside { package } = s.here() {
            self.outside += 1;
            if package.contains("launcher") || package.is_empty() || self.outside > 3 {
                self.outside = 0;
                return Ok(s.restart(dev, "outside the app")?.is_some());
            }
        } else {
            self.outside = 0;
        }
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.seed ^ s.steps().wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let events = droidbot_events(&screen);
        let action = if events.is_empty() || rng.random_range(0..10) == 0 {
            Action::Back
        } else {
            events[rng.random_range(0..events.len())].action.clone()
        };
        Ok(s.act(dev, &action, None, "explore")?.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,1920]"><node class="android.widget.LinearLayout" clickable="true" package="com.x" bounds="[0,0][1080,200]"><node class="android.widget.TextView" text="Hi 12:01" package="com.x" bounds="[0,0][500,200]"/></node><node class="android.widget.TextView" text="leaf" package="com.x" bounds="[0,300][500,400]"/><node class="android.widget.ListView" scrollable="true" package="com.x" bounds="[0,500][1080,1500]"/></node></hierarchy>"#;

    #[test]
    fn state_key_changes_with_text() {
        let a = Screen::parse(XML, "<t>").unwrap();
        let b = Screen::parse(&XML.replace("12:01", "12:02"), "<t>").unwrap();
        assert_ne!(
            droidbot_state_key(Some("A"), &a),
            droidbot_state_key(Some("A"), &b)
        );
        assert_eq!(
            droidbot_state_key(Some("A"), &a),
            droidbot_state_key(Some("A"), &a.clone())
        );
        assert_ne!(
            droidbot_state_key(Some("A"), &a),
            droidbot_state_key(Some("B"), &a)
        );
    }

    #[test]
    fn droidbot_possible_inputs() {
        let a = Screen::parse(XML, "<t>").unwrap();
        let ev = droidbot_events(&a);
        let keys: Vec<_> = ev
            .iter()
            .map(|e| e.key.split('(').next().unwrap().to_string())
            .collect();
        // Touches on the clickable row and on every leaf (the "Hi" text under the
        // row too, as DroidBot does), four scrolls on the list; clickables first.
        assert_eq!(
            keys.iter().filter(|k| *k == "TouchEvent").count(),
            4,
            "{keys:?}"
        );
        assert_eq!(keys.iter().filter(|k| *k == "ScrollEvent").count(), 4);
        assert_eq!(keys[0], "TouchEvent");
        assert_eq!(keys[1], "ScrollEvent");
        // The short signature keeps the first 10 characters of the text.
        assert!(ev.iter().any(|e| e.key.contains("-Hi 12:01)")), "{ev:?}");
        // DroidBot's scrolls do not move (lower-case directions, upper-case tests).
        let Action::Swipe { from, to, .. } = &ev[1].action else {
            panic!("{:?}", ev[1]);
        };
        assert_eq!(from, to);
    }

    /// `UTG.get_reachable_states` iterates a set: every reachable state once, in
    /// CPython's order under the key (`PYTHONHASHSEED`, the run seed), which is not
    /// the distance, and the same for the same key.
    #[test]
    fn reachable_states_come_in_a_keyed_set_order() {
        let mut g = GreedyExplorer::new(SearchOrder::Dfs);
        let edge = |to: &str| (to.to_string(), Vec::new());
        // a -> b -> c -> ... -> j: a chain, so breadth-first order is b, c, d, ...
        let names: Vec<String> = "abcdefghij".chars().map(String::from).collect();
        for w in names.windows(2) {
            g.memory.utg.insert(
                w[0].clone(),
                GreedyState {
                    edges: vec![edge(&w[1])],
                    ..GreedyState::default()
                },
            );
        }
        let orders: Vec<Vec<String>> = (0..8)
            .map(|k| {
                g.set_key = k;
                g.reachable("a")
            })
            .collect();
        for o in &orders {
            let set: BTreeSet<&String> = o.iter().collect();
            assert_eq!(set.len(), 9, "{o:?}");
            assert!(!set.contains(&"a".to_string()));
        }
        let distinct: BTreeSet<&Vec<String>> = orders.iter().collect();
        assert!(distinct.len() > 4, "the key changes the order: {orders:?}");
        assert!(
            orders.iter().any(|o| o[0] != "b"),
            "not breadth-first: {orders:?}"
        );
        g.set_key = 3;
        assert_eq!(g.reachable("a"), orders[3], "same key, same order");
    }

    /// The state string and view strings are DroidBot's own: the values below are
    /// what DroidBot's `DeviceState` (honeynet/droidbot at 52aeea4) gives for this dump
    /// converted by `scripts/droidbot_on_sim.py` with foreground activity
    /// `com.x/com.x.MainActivity` (an empty attribute is `None`, a text over 50
    /// characters is `None`, a disabled switch has no `enabled`).
    #[test]
    fn state_and_view_strings_are_droidbots_own() {
        const DUMP: &str = r#"<?xml version="1.0" encoding="UTF-8"?><hierarchy rotation="0"><node index="0" text="" resource-id="" class="android.widget.FrameLayout" package="com.x" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,1920]"><node index="0" text="Go" resource-id="com.x:id/go" class="android.widget.Button" package="com.x" content-desc="" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][540,200]" /><node index="1" text="" resource-id="" class="android.widget.EditText" package="com.x" content-desc="Name" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,200][1080,400]" /><node index="2" text="A text that is longer than fifty characters, so it counts as None" resource-id="com.x:id/body" class="android.widget.TextView" package="com.x" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,400][1080,600]" /><node index="3" text="Wi-Fi" resource-id="com.x:id/wifi" class="android.widget.CheckBox" package="com.x" content-desc="" checkable="true" checked="true" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="true" bounds="[0,600][1080,800]" /><node index="4" text="Off" resource-id="" class="android.widget.Switch" package="com.x" content-desc="" checkable="true" checked="false" clickable="true" enabled="false" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,800][1080,1000]" /></node></hierarchy>"#;
        let screen = Screen::parse(DUMP, "<t>").unwrap();
        let fg = droidbot_foreground(Some("com.x"), Some("com.x.MainActivity"));
        assert_eq!(fg.as_deref(), Some("com.x/com.x.MainActivity"));
        assert_eq!(
            droidbot_state_key(fg.as_deref(), &screen),
            "49a2ce6c8c655374c88386a0c396ffe8"
        );
        let views: Vec<String> = (0..screen.nodes.len())
            .map(|i| droidbot_view_str(fg.as_deref(), &screen, i))
            .collect();
        assert_eq!(
            views,
            [
                "7f68fc624893ce91e683497358286556",
                "9bcc1ac9bda3d2e4865ceb5af034ceaa",
                "ffc0a0d297f169612ad9474987de3242",
                "61f8c28ab2d04db28f1a11c21f86263e",
                "8ea8dd8ee2cbf5efe78837f044683c79",
                "7f667e615e576d3f54355ae7e4387794",
            ]
        );
        // An activity already in DroidBot's form is kept as it is.
        assert_eq!(
            droidbot_foreground(Some("com.x"), Some("com.x/.Main")).as_deref(),
            Some("com.x/.Main")
        );
        assert_eq!(droidbot_foreground(Some("com.x"), None), None);
    }

    fn graph_of(edges: &[(&str, &str)]) -> GreedyExplorer {
        let mut g = GreedyExplorer::new(SearchOrder::Dfs);
        for (k, (u, v)) in edges.iter().enumerate() {
            for s in [u, v] {
                g.memory.utg.entry(s.to_string()).or_insert(GreedyState {
                    foreground: true,
                    ..GreedyState::default()
                });
            }
            g.add_transition(u, &format!("e{k}"), GreedyMove::Input(Action::Back), v);
        }
        g
    }

    /// `nx.shortest_path` is a bidirectional search: of two shortest paths it returns
    /// the one its reverse fringe meets first (predecessors in the order their edges
    /// were added), not the one a forward search finds first. The expected paths are
    /// networkx 3.6's for the same edges added in the same order.
    #[test]
    fn navigation_paths_are_networkx_bidirectional_ones() {
        let g = graph_of(&[
            ("a", "b"),
            ("a", "c"),
            ("c", "d"),
            ("b", "d"),
            ("d", "e"),
            ("b", "e"),
        ]);
        let path = |f: &str, t: &str| g.state_path(f, t).unwrap();
        assert_eq!(
            path("a", "d"),
            ["a", "c", "d"],
            "a forward search gives a, b, d"
        );
        assert_eq!(path("a", "e"), ["a", "b", "e"]);
        assert_eq!(path("c", "e"), ["c", "d", "e"]);
        assert_eq!(path("a", "a"), ["a"]);
        assert_eq!(g.state_path("e", "a"), None);
    }

    /// A navigation target whose only path runs through an edge without events makes
    /// DroidBot's `__get_nav_target` raise; asked again, it marks the target missed
    /// when the trace ends with a navigation, and goes on to the next target.
    #[test]
    fn a_target_behind_an_emptied_edge_is_missed_after_a_navigation() {
        for navigating in [true, false] {
            let mut g = graph_of(&[("cur", "x"), ("x", "y")]);
            // Empty the edge cur -> x, as a self-loop of its event would.
            g.memory.utg.get_mut("cur").unwrap().edges[0].1.clear();
            let untried = |k: &str| InputEvent {
                action: Action::Back,
                key: k.to_string(),
            };
            g.memory.utg.get_mut("x").unwrap().events = vec![untried("tx")];
            g.memory.utg.get_mut("y").unwrap().events = vec![untried("ty")];
            g.memory.push_trace(if navigating {
                TraceFlag::Navigate
            } else {
                TraceFlag::Explore
            });
            let mut rng = None;
            assert_eq!(g.nav_target("cur", &mut rng), None);
            assert_eq!(
                g.memory.missed.contains("x"),
                navigating,
                "after a navigation: {navigating}"
            );
        }
    }

    /// DroidBot's `SetTextEvent.send` touches the view and then sets the text: two
    /// device actions for one event.
    #[test]
    fn a_set_text_event_touches_its_view_first() {
        struct Recorder(Vec<Action>);
        impl Device for Recorder {
            fn app_package(&self) -> &'static str {
                "com.x"
            }
            fn screen_size(&self) -> (u32, u32) {
                (1080, 1920)
            }
            fn observe(
                &mut self,
            ) -> Result<crate::device::Observation, crate::device::DeviceError> {
                Err(crate::device::DeviceError::Fatal(
                    "not observed here".into(),
                ))
            }
            fn perform(&mut self, action: &Action) -> Result<(), crate::device::DeviceError> {
                self.0.push(action.clone());
                Ok(())
            }
            fn restart_app(&mut self) -> Result<(), crate::device::DeviceError> {
                Ok(())
            }
        }
        let screen = Screen::parse(XML, "<t>").unwrap();
        let target = Target::of(&screen, &screen.nodes[2]);
        let typed = Action::TypeText {
            target: target.clone(),
            text: "Hello World".into(),
        };
        let mut rec = Recorder(Vec::new());
        TouchFirst(&mut rec).perform(&typed).unwrap();
        assert_eq!(rec.0, [Action::Tap { target }, typed]);
        TouchFirst(&mut rec).perform(&Action::Back).unwrap();
        assert_eq!(rec.0.len(), 3, "other actions pass through alone");
        assert_eq!(rec.0[2], Action::Back);
    }

    /// A memory from a checkpoint without predecessors gets them back from its edges,
    /// and the bidirectional search finds its paths again.
    #[test]
    fn predecessors_are_rebuilt_for_an_older_checkpoint() {
        // The forward fringe outgrows the reverse one, so the search walks backwards.
        let mut g = graph_of(&[("a", "b"), ("a", "c"), ("b", "d"), ("c", "e"), ("d", "f")]);
        let want = g.memory.preds.clone();
        g.memory.preds.clear();
        assert_eq!(g.state_path("a", "f"), None, "no predecessors, no path");
        g.memory.restore_preds();
        assert_eq!(g.memory.preds, want);
        assert_eq!(g.state_path("a", "f").unwrap(), ["a", "b", "d", "f"]);
    }

    #[test]
    fn identical_views_are_one_event_and_bounds_do_not_count() {
        // Two identical rows at different places: one view_str, one event string.
        let xml = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,1920]"><node class="android.widget.Button" text="Go" clickable="true" package="com.x" bounds="[0,0][500,200]"/><node class="android.widget.Button" text="Go" clickable="true" package="com.x" bounds="[0,300][500,500]"/><node class="android.widget.Button" text="Stop" clickable="true" package="com.x" bounds="[0,600][500,800]"/></node></hierarchy>"#;
        let a = Screen::parse(xml, "<t>").unwrap();
        let state = droidbot_state_key(Some("A"), &a);
        let ev = droidbot_inputs(Some("A"), &state, &a);
        let keys: BTreeSet<&str> = ev.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(ev.len(), 3, "three touches listed");
        assert_eq!(keys.len(), 2, "the two Go buttons are one event: {keys:?}");
        assert_ne!(
            droidbot_view_str(Some("A"), &a, 1),
            droidbot_view_str(Some("B"), &a, 1),
            "the activity is part of view_str"
        );
        assert!(keys.iter().all(|k| k.contains(&state)));
    }
}
