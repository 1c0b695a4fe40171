//! The baselines, in the same framework as SAGE: DroidBot's `dfs-greedy` and
//! `bfs-greedy` (UtgGreedySearchPolicy) and a Monkey-like `random`.
//!
//! Faithful to DroidBot where it matters for coverage:
//! - the state key is a hash of the foreground activity plus every view's class,
//!   resource-id, text and flags, so a feed whose text changes is a new state on every
//!   visit;
//! - the possible events of a state are DroidBot's: a touch on every clickable or
//!   checkable view, four scrolls on every scrollable view, a long touch on every
//!   long-clickable view, text on every edit field, and a touch on every leaf that no
//!   clickable ancestor covers; BACK goes last (DFS) or first (BFS);
//! - untried events first; otherwise navigate along the shortest path of its own
//!   transition graph to a reachable foreground state with untried events; otherwise
//!   restart the app;
//! - it never checks where BACK landed; outside the app it keeps exploring for up to 5
//!   steps, then presses BACK, and restarts after 10.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fmt::Write as _;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_graph::{Action, Screen, Target};
use serde::{Deserialize, Serialize};

use super::candidate::{actionable, editable, fnv1a};
use super::session::{Here, Session};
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

/// DroidBot's state key (`DeviceState.__get_state_str`): the foreground activity plus
/// the sorted set of view signatures `[class]C[resource_id]R[text]T[enabled,checked,
/// selected]`, texts longer than 50 characters counting as `None`; hashed.
pub fn droidbot_state_key(activity: Option<&str>, screen: &Screen) -> String {
    let mut sigs: BTreeSet<String> = BTreeSet::new();
    for n in &screen.nodes {
        let f = &n.flags;
        let text = if n.text.chars().count() > 50 {
            "None"
        } else {
            n.text.as_str()
        };
        let mut sig = String::with_capacity(64);
        let _ = write!(
            sig,
            "[class]{}[resource_id]{}[text]{}[{},{},{}]",
            n.class,
            n.resource_id,
            text,
            if f.enabled { "enabled" } else { "" },
            if f.checked { "checked" } else { "" },
            if f.selected { "selected" } else { "" },
        );
        sigs.insert(sig);
    }
    let mut s = String::from(activity.unwrap_or("None"));
    s.push('{');
    for (k, sig) in sigs.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        s.push_str(sig);
    }
    s.push('}');
    format!("{:016x}", fnv1a(&s))
}

/// One possible input event of a state.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputEvent {
    /// The action.
    pub action: Action,
    /// DroidBot-style event string (kind and view).
    pub key: String,
}

/// DroidBot's possible inputs of a screen (`DeviceState.get_possible_input`, without
/// BACK), in its order: touches on clickable views, four scrolls on scrollable views,
/// touches on checkable views, long touches on long-clickable views, text on editable
/// views, then touches on every other leaf. (DroidBot means to leave out the children
/// of clickable views but does not: its `set.union` result is dropped; so do we.)
pub fn droidbot_events(screen: &Screen) -> Vec<InputEvent> {
    let enabled: Vec<&sage_graph::Node> = screen
        .nodes
        .iter()
        .filter(|n| {
            actionable(n)
                && n.resource_id != "android:id/navigationBarBackground"
                && n.resource_id != "android:id/statusBarBackground"
        })
        .collect();
    let view_key = |n: &sage_graph::Node| {
        format!(
            "{}#{}#{}#{}",
            n.class,
            n.resource_id,
            n.text,
            n.bounds.to_uiautomator()
        )
    };
    let touch = |n: &sage_graph::Node| InputEvent {
        action: Action::Tap {
            target: Target::of(screen, n),
        },
        key: format!("touch:{}", view_key(n)),
    };
    let mut out = Vec::new();
    let mut excluded: BTreeSet<String> = BTreeSet::new();
    for n in &enabled {
        if n.flags.clickable {
            out.push(touch(n));
            excluded.insert(view_key(n));
        }
    }
    for n in &enabled {
        if n.flags.scrollable {
            let b = n.bounds;
            let (cx, cy) = (b.left + b.width() / 2, b.top + b.height() / 2);
            let (y1, y2) = (b.top + b.height() * 3 / 4, b.top + b.height() / 4);
            let (x1, x2) = (b.left + b.width() * 3 / 4, b.left + b.width() / 4);
            for (dir, from, to) in [
                ("up", (cx, y1), (cx, y2)),
                ("down", (cx, y2), (cx, y1)),
                ("left", (x1, cy), (x2, cy)),
                ("right", (x2, cy), (x1, cy)),
            ] {
                out.push(InputEvent {
                    action: Action::Swipe {
                        from: sage_graph::Point {
                            x: from.0,
                            y: from.1,
                        },
                        to: sage_graph::Point { x: to.0, y: to.1 },
                        target: Some(Target::of(screen, n)),
                    },
                    key: format!("scroll_{dir}:{}", view_key(n)),
                });
            }
        }
    }
    for n in &enabled {
        if n.flags.checkable {
            out.push(touch(n));
            excluded.insert(view_key(n));
        }
    }
    for n in &enabled {
        if n.flags.long_clickable {
            out.push(InputEvent {
                action: Action::LongPress {
                    target: Target::of(screen, n),
                },
                key: format!("long_touch:{}", view_key(n)),
            });
        }
    }
    for n in &enabled {
        if editable(n) {
            out.push(InputEvent {
                action: Action::TypeText {
                    target: Target::of(screen, n),
                    text: "HelloWorld".into(),
                },
                key: format!("set_text:{}", view_key(n)),
            });
            excluded.insert(view_key(n));
        }
    }
    for n in &enabled {
        if n.children.is_empty() && !excluded.contains(&view_key(n)) {
            out.push(touch(n));
        }
    }
    out
}

/// One state of DroidBot's own transition graph.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GreedyState {
    /// Possible events, BACK included at its DFS/BFS place.
    pub events: Vec<InputEvent>,
    /// Indices of explored events.
    pub explored: BTreeSet<usize>,
    /// Whether the state is in the app (DroidBot's "activity depth 0").
    pub foreground: bool,
    /// Observed transitions: event index to next state key.
    pub next: BTreeMap<usize, String>,
}

/// The serialisable state of a greedy baseline.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GreedyMemory {
    /// The transition graph, by state key.
    pub utg: BTreeMap<String, GreedyState>,
    /// The state and event performed last (to record its transition).
    pub last: Option<(String, usize)>,
    /// Current navigation target and the length of its path when chosen.
    pub nav_target: Option<(String, usize)>,
    /// Whether the last event was a navigation step.
    pub navigating: bool,
    /// Navigation targets that could not be reached.
    pub missed: BTreeSet<String>,
    /// Consecutive steps outside the app.
    pub steps_outside: u32,
}

/// DroidBot's UtgGreedySearchPolicy (`dfs-greedy`, `bfs-greedy`).
#[derive(Clone, Debug)]
pub struct GreedyExplorer {
    /// DFS or BFS.
    pub order: SearchOrder,
    /// DroidBot's `-random`: shuffle each state's events (seeded by run seed and state
    /// key) before placing BACK. Off by default, as in DroidBot.
    pub shuffle: Option<u64>,
    /// Checkpointable state.
    pub memory: GreedyMemory,
}

const MAX_STEPS_OUTSIDE: u32 = 5;
const MAX_STEPS_OUTSIDE_KILL: u32 = 10;

impl GreedyExplorer {
    /// A fresh baseline.
    pub fn new(order: SearchOrder) -> Self {
        GreedyExplorer {
            order,
            shuffle: None,
            memory: GreedyMemory::default(),
        }
    }

    /// DroidBot's `-random` mode with run seed `seed`.
    pub fn shuffled(order: SearchOrder, seed: u64) -> Self {
        GreedyExplorer {
            shuffle: Some(seed),
            ..Self::new(order)
        }
    }

    fn state_of(&mut self, s: &Session, activity: Option<&str>) -> Option<String> {
        let screen = s.current_screen()?;
        let key = droidbot_state_key(activity, screen);
        let order = self.order;
        let shuffle = self.shuffle;
        let foreground = s.here().screen().is_some();
        self.memory.utg.entry(key.clone()).or_insert_with(|| {
            let mut events = droidbot_events(screen);
            if let Some(seed) = shuffle {
                use rand::seq::SliceRandom;
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ fnv1a(&key));
                events.shuffle(&mut rng);
            }
            let back = InputEvent {
                action: Action::Back,
                key: "key:BACK".into(),
            };
            match order {
                SearchOrder::Dfs => events.push(back),
                SearchOrder::Bfs => events.insert(0, back),
            }
            GreedyState {
                events,
                foreground,
                ..GreedyState::default()
            }
        });
        Some(key)
    }

    fn explored(&self, key: &str) -> bool {
        self.memory
            .utg
            .get(key)
            .is_none_or(|st| st.explored.len() >= st.events.len())
    }

    /// Shortest path of (state, event index) from `from` to `to` in the own UTG.
    ///
    /// # Complexity
    /// O(V + E) breadth-first search.
    fn path(&self, from: &str, to: &str) -> Option<Vec<(String, usize)>> {
        let mut prev: BTreeMap<String, (String, usize)> = BTreeMap::new();
        let mut seen = BTreeSet::from([from.to_string()]);
        let mut queue = VecDeque::from([from.to_string()]);
        while let Some(u) = queue.pop_front() {
            if u == to {
                let mut out = Vec::new();
                let mut cur = u;
                while cur != from {
                    let (p, e) = prev.get(&cur)?.clone();
                    out.push((p.clone(), e));
                    cur = p;
                }
                out.reverse();
                return Some(out);
            }
            if let Some(st) = self.memory.utg.get(&u) {
                for (e, v) in &st.next {
                    if seen.insert(v.clone()) {
                        prev.insert(v.clone(), (u.clone(), *e));
                        queue.push_back(v.clone());
                    }
                }
            }
        }
        None
    }

    /// Reachable states in breadth-first order.
    fn reachable(&self, from: &str) -> Vec<String> {
        let mut seen = BTreeSet::from([from.to_string()]);
        let mut queue = VecDeque::from([from.to_string()]);
        let mut out = Vec::new();
        while let Some(u) = queue.pop_front() {
            if let Some(st) = self.memory.utg.get(&u) {
                for v in st.next.values() {
                    if seen.insert(v.clone()) {
                        out.push(v.clone());
                        queue.push_back(v.clone());
                    }
                }
            }
        }
        out
    }

    fn nav_target(&mut self, cur: &str) -> Option<String> {
        if let Some((t, n)) = self.memory.nav_target.clone() {
            if self.memory.navigating {
                match self.path(cur, &t) {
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
        for st in self.reachable(cur) {
            let fg = self.memory.utg.get(&st).is_some_and(|x| x.foreground);
            if !fg || self.memory.missed.contains(&st) || self.explored(&st) {
                continue;
            }
            if let Some(p) = self.path(cur, &st) {
                if !p.is_empty() {
                    self.memory.nav_target = Some((st.clone(), p.len()));
                    return Some(st);
                }
            }
        }
        self.memory.nav_target = None;
        None
    }

    /// Performs the next event. Returns `false` when the budget is spent.
    pub fn step(&mut self, s: &mut Session, dev: &mut dyn Device) -> ExploreResult<bool> {
        if s.remaining() == 0 {
            return Ok(false);
        }
        if s.current_screen().is_none() {
            self.memory.last = None;
            let why = if s.steps() == 0 {
                "start"
            } else {
                "no usable dump"
            };
            return Ok(s.restart(dev, why)?.is_some());
        }
        let activity = s.current_activity().map(str::to_string);
        let Some(cur) = self.state_of(s, activity.as_deref()) else {
            return Ok(s.restart(dev, "no usable dump")?.is_some());
        };
        // Record the transition of the previous event (DroidBot's add_transition).
        if let Some((prev, e)) = self.memory.last.take() {
            if prev != cur {
                if let Some(st) = self.memory.utg.get_mut(&prev) {
                    st.next.insert(e, cur.clone());
                }
            }
        }
        if let Here::Outside { package } = s.here().clone() {
            self.memory.steps_outside += 1;
            let not_in_stack = package.contains("launcher") || package.is_empty();
            if not_in_stack || self.memory.steps_outside > MAX_STEPS_OUTSIDE_KILL {
                self.memory.steps_outside = 0;
                return Ok(s.restart(dev, "app not in foreground")?.is_some());
            }
            if self.memory.steps_outside > MAX_STEPS_OUTSIDE {
                return Ok(s.act(dev, &Action::Back, None, "back")?.is_some());
            }
        } else {
            self.memory.steps_outside = 0;
        }
        let next = self
            .memory
            .utg
            .get(&cur)
            .and_then(|st| (0..st.events.len()).find(|i| !st.explored.contains(i)));
        if let Some(e) = next {
            self.memory.navigating = false;
            return self.perform(s, dev, &cur, e, "explore");
        }
        if let Some(target) = self.nav_target(&cur) {
            if let Some(p) = self.path(&cur, &target) {
                if let Some((st, e)) = p.first().cloned() {
                    self.memory.navigating = true;
                    s.state.stats.replays += 1;
                    return self.perform(s, dev, &st, e, "replay");
                }
            }
        }
        self.memory.navigating = false;
        Ok(s.restart(dev, "no exploration target")?.is_some())
    }

    fn perform(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        state: &str,
        e: usize,
        purpose: &str,
    ) -> ExploreResult<bool> {
        let Some(st) = self.memory.utg.get_mut(state) else {
            return Ok(true);
        };
        st.explored.insert(e);
        let action = st.events[e].action.clone();
        self.memory.last = Some((state.to_string(), e));
        Ok(s.act(dev, &action, None, purpose)?.is_some())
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
    fn droidbot_inputs() {
        let a = Screen::parse(XML, "<t>").unwrap();
        let ev = droidbot_events(&a);
        let keys: Vec<_> = ev
            .iter()
            .map(|e| e.key.split(':').next().unwrap().to_string())
            .collect();
        // Touches on the clickable row and on every leaf (the "Hi" text under the
        // row too, as DroidBot does), four scrolls on the list; clickables first.
        assert_eq!(keys.iter().filter(|k| *k == "touch").count(), 4, "{keys:?}");
        assert_eq!(keys.iter().filter(|k| k.starts_with("scroll")).count(), 4);
        assert_eq!(keys[0], "touch");
        assert!(keys[1].starts_with("scroll"));
        assert!(ev.iter().any(|e| e.key.contains("Hi 12:01")));
    }
}
