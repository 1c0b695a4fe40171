//! Churn: how often the DroidBot state string of one screen changes between two
//! consecutive observations without the action between them causing it. Measured the
//! same way on DroidBot's own runs (its `states/` and `events/` folders) and on
//! simulated runs, so that the simulator's dynamic content can be held against real
//! apps (docs/simulator.md).
//!
//! The rule, for each action and the observations just before and just after it:
//! - the pair counts when both show one screen: the same content-free state string
//!   (DroidBot's `structure_str`: the activity and the set of class + resource-id);
//! - it *changed* when the state strings differ (`state_str`: texts and flags too);
//! - the change was *caused by the action* when the action is a text entry, or when
//!   every view that differs (on either side) lies under the parent of the view the
//!   action touched (the switch in a tapped row, a counter beside a tapped button, the
//!   typed field); otherwise it is *spontaneous*.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use sage_graph::Screen;
use serde::{Deserialize, Serialize};

use crate::error::{ExploreError, ExploreResult};

/// One view as the churn rule sees it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChurnNode {
    /// DroidBot's view signature (class, resource-id, text, flags).
    pub signature: String,
    /// Class and resource-id only.
    pub structure: String,
    /// Index of the parent view.
    pub parent: Option<usize>,
}

/// One observation: the foreground activity and its views in document order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChurnView {
    /// Foreground activity.
    pub activity: String,
    /// Views.
    pub nodes: Vec<ChurnNode>,
}

impl ChurnView {
    /// The view of a parsed dump.
    pub fn of_screen(activity: Option<&str>, screen: &Screen) -> Self {
        let nodes = screen
            .nodes
            .iter()
            .map(|n| {
                let text = if n.text.chars().count() > 50 {
                    "None"
                } else {
                    n.text.as_str()
                };
                let rid = if n.resource_id.is_empty() {
                    "None"
                } else {
                    n.resource_id.as_str()
                };
                let text = if text.is_empty() { "None" } else { text };
                ChurnNode {
                    signature: signature(&n.class, rid, text, &n.flags),
                    structure: format!("[class]{}[resource_id]{rid}", n.class),
                    parent: n.parent.map(|p| p as usize),
                }
            })
            .collect();
        ChurnView {
            activity: activity.unwrap_or("None").to_string(),
            nodes,
        }
    }

    fn state(&self) -> BTreeSet<&str> {
        self.nodes.iter().map(|n| n.signature.as_str()).collect()
    }

    fn structure(&self) -> BTreeSet<&str> {
        self.nodes.iter().map(|n| n.structure.as_str()).collect()
    }

    /// DroidBot's content-free state string (`device_state.py`
    /// `__get_content_free_state_str`: the activity and the sorted set of class +
    /// resource-id, `ACTIVITY{S1,S2,...}`), hashed with FNV-1a instead of md5, without
    /// writing the string out.
    pub fn structure_key(&self) -> u64 {
        use super::candidate::{FNV1A_START, fnv1a_more};
        let mut h = fnv1a_more(fnv1a_more(FNV1A_START, &self.activity), "{");
        for (k, s) in self.structure().into_iter().enumerate() {
            if k > 0 {
                h = fnv1a_more(h, ",");
            }
            h = fnv1a_more(h, s);
        }
        fnv1a_more(h, "}")
    }

    /// Whether view `i` is `root` or below it.
    fn under(&self, mut i: usize, root: usize) -> bool {
        for _ in 0..=self.nodes.len() {
            if i == root {
                return true;
            }
            match self.nodes.get(i).and_then(|n| n.parent) {
                Some(p) => i = p,
                None => return false,
            }
        }
        false
    }
}

fn signature(class: &str, rid: &str, text: &str, f: &sage_graph::NodeFlags) -> String {
    format!(
        "[class]{class}[resource_id]{rid}[text]{text}[{},{},{}]",
        if f.enabled { "enabled" } else { "" },
        if f.checked { "checked" } else { "" },
        if f.selected { "selected" } else { "" },
    )
}

/// What the action between two observations was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChurnAction {
    /// A touch, long touch or scroll on view `target` of the first observation
    /// (`None`: by coordinates only).
    Touch {
        /// The touched view.
        target: Option<usize>,
    },
    /// Text typed into a field.
    SetText,
    /// A key (BACK, HOME), an intent or anything else without a view.
    Other,
}

/// The counts of a churn measurement.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChurnCount {
    /// Action pairs of observations looked at.
    pub pairs: u64,
    /// Pairs that show one screen (equal content-free state strings).
    pub same_screen: u64,
    /// Of those, pairs whose state string changed.
    pub changed: u64,
    /// Changes the action caused.
    pub caused: u64,
    /// Changes the action did not cause.
    pub spontaneous: u64,
}

impl ChurnCount {
    /// Adds one pair.
    pub fn add(&mut self, before: &ChurnView, action: ChurnAction, after: &ChurnView) {
        self.pairs += 1;
        if before.activity != after.activity || before.structure() != after.structure() {
            return;
        }
        self.same_screen += 1;
        let (sa, sb) = (before.state(), after.state());
        if sa == sb {
            return;
        }
        self.changed += 1;
        let caused = match action {
            ChurnAction::SetText => true,
            ChurnAction::Other | ChurnAction::Touch { target: None } => false,
            ChurnAction::Touch { target: Some(t) } => {
                let root = before.nodes.get(t).and_then(|n| n.parent).unwrap_or(t);
                let near = |v: &ChurnView, other: &BTreeSet<&str>| {
                    v.nodes
                        .iter()
                        .enumerate()
                        .filter(|(_, n)| !other.contains(n.signature.as_str()))
                        .all(|(i, _)| v.under(i, root))
                };
                near(before, &sb) && near(after, &sa)
            }
        };
        if caused {
            self.caused += 1;
        } else {
            self.spontaneous += 1;
        }
    }

    /// Adds the counts of another measurement.
    pub fn merge(&mut self, o: &ChurnCount) {
        self.pairs += o.pairs;
        self.same_screen += o.same_screen;
        self.changed += o.changed;
        self.caused += o.caused;
        self.spontaneous += o.spontaneous;
    }

    /// Pairs whose state string (activity included) did not change: events without an
    /// effect DroidBot could see, self-loops of its UTG.
    pub fn unchanged(&self) -> u64 {
        self.same_screen - self.changed
    }

    /// Unchanged pairs per pair: the share of events without an effect (0 when there
    /// is no pair).
    pub fn unchanged_share(&self) -> f64 {
        if self.pairs == 0 {
            0.0
        } else {
            self.unchanged() as f64 / self.pairs as f64
        }
    }

    /// Spontaneous changes per same-screen pair (0 when there is none).
    pub fn churn(&self) -> f64 {
        if self.same_screen == 0 {
            0.0
        } else {
            self.spontaneous as f64 / self.same_screen as f64
        }
    }
}

fn field<'a>(v: &'a serde_json::Value, k: &str) -> Option<&'a str> {
    v.get(k).and_then(serde_json::Value::as_str)
}

fn flag(v: &serde_json::Value, k: &str) -> bool {
    v.get(k)
        .and_then(serde_json::Value::as_bool)
        .unwrap_or(false)
}

/// A DroidBot state file (`states/state_*.json`) as a churn view, with its state
/// string.
fn droidbot_state(path: &Path) -> ExploreResult<(String, ChurnView)> {
    let bad = |message: String| ExploreError::App {
        origin: path.display().to_string(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|source| ExploreError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        bad(format!(
            "line {}, column {}: invalid JSON: {e}",
            e.line(),
            e.column()
        ))
    })?;
    let state = field(&v, "state_str")
        .ok_or_else(|| bad("field `state_str`: missing".into()))?
        .to_string();
    let views = v
        .get("views")
        .and_then(serde_json::Value::as_array)
        .ok_or_else(|| bad("field `views`: missing or not a list".into()))?;
    let mut nodes = Vec::with_capacity(views.len());
    for (i, w) in views.iter().enumerate() {
        let class = field(w, "class").unwrap_or("None");
        let rid = field(w, "resource_id").unwrap_or("None");
        let text = match field(w, "text") {
            Some(t) if t.chars().count() <= 50 => t,
            _ => "None",
        };
        let flags = sage_graph::NodeFlags {
            enabled: flag(w, "enabled"),
            checked: flag(w, "checked"),
            selected: flag(w, "selected"),
            ..sage_graph::NodeFlags::default()
        };
        let parent = w
            .get("parent")
            .and_then(serde_json::Value::as_i64)
            .filter(|p| *p >= 0 && (*p as usize) < views.len() && *p as usize != i)
            .map(|p| p as usize);
        nodes.push(ChurnNode {
            signature: signature(class, rid, text, &flags),
            structure: format!("[class]{class}[resource_id]{rid}"),
            parent,
        });
    }
    let activity = field(&v, "foreground_activity")
        .unwrap_or("None")
        .to_string();
    Ok((state, ChurnView { activity, nodes }))
}

/// The churn of a DroidBot output folder (with `states/` and `events/`): every event
/// whose start and stop states were both saved is one pair (empty event files, which
/// DroidBot leaves for events it could not log, are skipped).
///
/// # Errors
/// [`ExploreError::Io`] or [`ExploreError::App`] naming the file that cannot be read.
pub fn droidbot_run_churn(dir: &Path) -> ExploreResult<ChurnCount> {
    let list = |sub: &str| super::reach::json_files(&dir.join(sub));
    let mut states = BTreeMap::new();
    for p in list("states")? {
        let (k, view) = droidbot_state(&p)?;
        states.insert(k, view);
    }
    let mut count = ChurnCount::default();
    for p in list("events")? {
        let text = std::fs::read_to_string(&p).map_err(|source| ExploreError::Io {
            path: p.clone(),
            source,
        })?;
        // DroidBot leaves an empty file for an event it could not log.
        if text.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ExploreError::App {
            origin: p.display().to_string(),
            message: format!("invalid JSON: {e}"),
        })?;
        let (Some(a), Some(b)) = (field(&v, "start_state"), field(&v, "stop_state")) else {
            continue;
        };
        let (Some(before), Some(after)) = (states.get(a), states.get(b)) else {
            continue;
        };
        let ev = v.get("event").cloned().unwrap_or_default();
        let action = match field(&ev, "event_type") {
            Some("set_text") => ChurnAction::SetText,
            Some("touch" | "long_touch" | "scroll") => ChurnAction::Touch {
                target: ev
                    .get("view")
                    .and_then(|w| w.get("temp_id"))
                    .and_then(serde_json::Value::as_u64)
                    .map(|t| t as usize),
            },
            _ => ChurnAction::Other,
        };
        count.add(before, action, after);
    }
    Ok(count)
}

/// Records the churn of a run: wrap the device handed to an explorer in a
/// [`ChurnTap`] with this recorder; restarts and stops are not pairs.
#[derive(Debug, Default)]
pub struct ChurnRecorder {
    last: Option<(Screen, ChurnView)>,
    pending: Option<ChurnAction>,
    /// The counts so far.
    pub count: ChurnCount,
    /// The content-free state strings (DroidBot's `structure_str`, as
    /// [`ChurnView::structure_key`]) of the app's observations so far: the screens
    /// DroidBot could tell apart without texts, as `sage explore reach` counts them on
    /// DroidBot's own runs.
    pub structures: BTreeSet<u64>,
}

/// A [`crate::Device`] wrapper that feeds a [`ChurnRecorder`].
#[derive(Debug)]
pub struct ChurnTap<'a, D: ?Sized> {
    /// The wrapped device.
    pub inner: &'a mut D,
    /// The recorder.
    pub rec: &'a mut ChurnRecorder,
}

impl<D: crate::Device + ?Sized> crate::Device for ChurnTap<'_, D> {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<crate::Observation, crate::DeviceError> {
        let o = self.inner.observe()?;
        if let Ok(screen) = Screen::parse(&o.xml, "<observation>") {
            let view = ChurnView::of_screen(o.activity.as_deref(), &screen);
            if o.package.as_deref() == Some(self.inner.app_package()) {
                self.rec.structures.insert(view.structure_key());
            }
            if let (Some((_, last)), Some(a)) = (&self.rec.last, self.rec.pending.take()) {
                self.rec.count.add(last, a, &view);
            }
            self.rec.last = Some((screen, view));
        } else {
            self.rec.last = None;
            self.rec.pending = None;
        }
        Ok(o)
    }
    fn perform(&mut self, action: &sage_graph::Action) -> Result<(), crate::DeviceError> {
        use sage_graph::Action;
        let target = match action {
            Action::Tap { target } | Action::LongPress { target } => Some(target),
            Action::Swipe { target, .. } => target.as_ref(),
            _ => None,
        };
        self.rec.pending = Some(match action {
            Action::TypeText { .. } => ChurnAction::SetText,
            Action::Tap { .. } | Action::LongPress { .. } | Action::Swipe { .. } => {
                ChurnAction::Touch {
                    target: target.and_then(|t| {
                        self.rec
                            .last
                            .as_ref()
                            .and_then(|(s, _)| s.nodes.iter().rposition(|n| n.bounds == t.bounds))
                    }),
                }
            }
            _ => ChurnAction::Other,
        });
        self.inner.perform(action)
    }
    fn restart_app(&mut self) -> Result<(), crate::DeviceError> {
        self.rec.pending = None;
        self.inner.restart_app()
    }
    fn stop_app(&mut self) -> Result<(), crate::DeviceError> {
        self.rec.pending = None;
        self.inner.stop_app()
    }
}

impl<D: crate::sim::OracleDevice + ?Sized> crate::sim::OracleDevice for ChurnTap<'_, D> {
    fn as_device(&mut self) -> &mut dyn crate::Device {
        self
    }
    fn oracle_view(&mut self) -> crate::sim::OracleView {
        self.inner.oracle_view()
    }
    fn oracle_graph(&self) -> crate::sim::OracleGraph {
        self.inner.oracle_graph()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(texts: &[&str]) -> ChurnView {
        // root > row > [label, value]; root > other
        let mk = |s: &str, parent: Option<usize>| ChurnNode {
            signature: format!("[class]T[resource_id]x[text]{s}"),
            structure: "[class]T[resource_id]x".into(),
            parent,
        };
        ChurnView {
            activity: "A".into(),
            nodes: vec![
                mk("root", None),
                mk("row", Some(0)),
                mk(texts[0], Some(1)),
                mk(texts[1], Some(1)),
                mk(texts[2], Some(0)),
            ],
        }
    }

    /// Hands out canned observations, one per `observe`.
    struct Canned(Vec<(&'static str, &'static str)>);

    impl crate::Device for Canned {
        fn app_package(&self) -> &'static str {
            "com.app"
        }
        fn screen_size(&self) -> (u32, u32) {
            (1080, 1920)
        }
        fn observe(&mut self) -> Result<crate::Observation, crate::DeviceError> {
            let (package, text) = self.0.remove(0);
            let xml = format!(
                r#"<hierarchy rotation="0"><node index="0" text="" resource-id="{package}:id/root" class="android.widget.FrameLayout" package="{package}" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,1920]"><node index="0" text="{text}" resource-id="{package}:id/{id}" class="android.widget.TextView" package="{package}" content-desc="" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,200]" /></node></hierarchy>"#,
                id = if text.starts_with("Settings") {
                    "title"
                } else {
                    "counter"
                },
            );
            Ok(crate::Observation {
                xml,
                screenshot: None,
                package: Some(package.into()),
                activity: Some(".Main".into()),
                app_in_task: None,
            })
        }
        fn perform(&mut self, _: &sage_graph::Action) -> Result<(), crate::DeviceError> {
            Ok(())
        }
        fn restart_app(&mut self) -> Result<(), crate::DeviceError> {
            Ok(())
        }
    }

    #[test]
    fn the_structure_key_hashes_droidbots_content_free_string() {
        let v = view(&["a", "b", "c"]);
        let mut other = v.clone();
        other.nodes[0].structure = "[class]Root[resource_id]r".into();
        assert_eq!(
            v.structure_key(),
            super::super::candidate::fnv1a("A{[class]T[resource_id]x}"),
            "one structure however many views share it"
        );
        assert_eq!(
            other.structure_key(),
            super::super::candidate::fnv1a("A{[class]Root[resource_id]r,[class]T[resource_id]x}")
        );
    }

    #[test]
    fn the_recorder_counts_the_apps_content_free_state_strings() {
        let mut dev = Canned(vec![
            ("com.app", "3 likes"),
            ("com.app", "4 likes"),
            ("com.launcher", "Settings"),
            ("com.app", "Settings of the app"),
            ("com.app", "5 likes"),
        ]);
        let mut rec = ChurnRecorder::default();
        let mut tap = ChurnTap {
            inner: &mut dev,
            rec: &mut rec,
        };
        for _ in 0..5 {
            crate::Device::observe(&mut tap).unwrap();
        }
        assert_eq!(
            rec.structures.len(),
            2,
            "a counter changes the state string, not the structure; the launcher is not the app: {:?}",
            rec.structures
        );
    }

    #[test]
    fn changes_near_the_touched_view_are_caused_others_spontaneous() {
        let a = view(&["label", "1", "12:01"]);
        let mut c = ChurnCount::default();
        c.add(&a, ChurnAction::Touch { target: Some(2) }, &a.clone());
        assert_eq!((c.same_screen, c.changed), (1, 0));
        c.add(
            &a,
            ChurnAction::Touch { target: Some(2) },
            &view(&["label", "2", "12:01"]),
        );
        assert_eq!((c.changed, c.caused), (1, 1), "a counter beside the tap");
        c.add(
            &a,
            ChurnAction::Touch { target: Some(2) },
            &view(&["label", "1", "12:02"]),
        );
        assert_eq!(c.spontaneous, 1, "a clock elsewhere");
        c.add(&a, ChurnAction::Other, &view(&["label", "2", "12:01"]));
        assert_eq!(c.spontaneous, 2, "a key causes no text change");
        c.add(&a, ChurnAction::SetText, &view(&["typed", "1", "12:01"]));
        assert_eq!(c.caused, 2);
        let mut other = a.clone();
        other.activity = "B".into();
        c.add(&a, ChurnAction::Other, &other);
        assert_eq!((c.pairs, c.same_screen), (6, 5));
        assert!((c.churn() - 2.0 / 5.0).abs() < 1e-12);
        assert_eq!(
            c.unchanged(),
            1,
            "only the first touch left the state string as it was"
        );
        assert!((c.unchanged_share() - 1.0 / 6.0).abs() < 1e-12);
    }
}
