//! What DroidBot's `get_possible_input` yields on a screen, counted the same way on
//! real captures (DroidBot's `states/`, uiautomator dumps) and on simulated screens
//! (a run folder's `graph.json`), so that the simulator's list and detail pages can be
//! held against real ones (docs/simulator.md, "Lists and detail pages against real
//! dumps").
//!
//! Per screen: the possible events by kind ([`droidbot_inputs`], BACK not counted) and
//! how many are distinct (identical views are one event). Per list item (a visible
//! child of a `RecyclerView`, `ListView` or `GridView` with at least three visible
//! children): its leaves, the plain leaves among them (not clickable, checkable or
//! editable: a DroidBot touch on one lands on the item itself), the clickable views
//! inside it, and whether the item is long-clickable or carries a content-desc.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use sage_graph::{Node, Screen};
use serde::Serialize;

use super::baseline::{
    droidbot_enabled, droidbot_inputs, droidbot_state_key, droidbot_touch_excluded,
};
use super::candidate::{actionable, editable};
use crate::error::{ExploreError, ExploreResult};

/// DroidBot's possible events of one screen, by kind.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ScreenInputs {
    /// Where the screen came from (file, state or graph screen).
    pub origin: String,
    /// Touches on clickable views.
    pub clickable: u32,
    /// Scroll events (four per scrollable view).
    pub scroll: u32,
    /// Touches on checkable views.
    pub checkable: u32,
    /// Long touches on long-clickable views.
    pub long_clickable: u32,
    /// Text entries on editable views.
    pub editable: u32,
    /// Touches on leaves not excluded.
    pub leaf: u32,
    /// Leaf touches whose view lies inside a clickable view (they reach that view).
    pub leaf_in_clickable: u32,
    /// All possible events.
    pub total: u32,
    /// Distinct events (DroidBot's event strings).
    pub distinct: u32,
    /// Whether the screen holds a list (see [`ItemInputs`]).
    pub list: bool,
    /// The items of its lists.
    pub items: Vec<ItemInputs>,
}

/// One list item.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ItemInputs {
    /// Visible enabled leaves inside the item.
    pub leaves: u32,
    /// Leaves that are not clickable, checkable or editable.
    pub plain_leaves: u32,
    /// Clickable views inside the item (the item itself not counted).
    pub inner_clickable: u32,
    /// The item is clickable.
    pub clickable: bool,
    /// The item is long-clickable.
    pub long_clickable: bool,
    /// The item carries a content-desc (merged semantics).
    pub desc: bool,
}

fn is_list(n: &Node) -> bool {
    let short = n.class.rsplit('.').next().unwrap_or(&n.class);
    matches!(short, "RecyclerView" | "ListView" | "GridView")
}

fn visible(n: &Node) -> bool {
    n.flags.visible_to_user != Some(false) && n.bounds.area() > 0
}

/// Counts DroidBot's possible inputs of `screen` (foreground `activity`).
///
/// # Complexity
/// O(n * depth) for n nodes.
pub fn screen_inputs(origin: &str, activity: Option<&str>, screen: &Screen) -> ScreenInputs {
    let state = droidbot_state_key(activity, screen);
    let events = droidbot_inputs(activity, &state, screen);
    let mut s = ScreenInputs {
        origin: origin.to_string(),
        total: events.len() as u32,
        distinct: events
            .iter()
            .map(|e| e.key.as_str())
            .collect::<BTreeSet<_>>()
            .len() as u32,
        ..ScreenInputs::default()
    };
    let nodes = &screen.nodes;
    let in_clickable = |i: usize| {
        let mut p = nodes[i].parent;
        while let Some(j) = p {
            let Some(n) = nodes.get(j as usize) else {
                break;
            };
            if n.flags.clickable {
                return true;
            }
            p = n.parent;
        }
        false
    };
    for &i in &droidbot_enabled(screen) {
        let n = &nodes[i];
        if n.flags.clickable {
            s.clickable += 1;
        }
        if n.flags.scrollable {
            s.scroll += 4;
        }
        if n.flags.checkable {
            s.checkable += 1;
        }
        if n.flags.long_clickable {
            s.long_clickable += 1;
        }
        if editable(n) {
            s.editable += 1;
        }
        if n.children.is_empty() && !droidbot_touch_excluded(n) {
            s.leaf += 1;
            if in_clickable(i) {
                s.leaf_in_clickable += 1;
            }
        }
    }
    for n in nodes.iter().filter(|n| is_list(n) && visible(n)) {
        let kids: Vec<usize> = n
            .children
            .iter()
            .map(|c| *c as usize)
            .filter(|c| nodes.get(*c).is_some_and(visible))
            .collect();
        if kids.len() < 3 {
            continue;
        }
        s.list = true;
        for k in kids {
            let mut item = ItemInputs {
                clickable: nodes[k].flags.clickable,
                long_clickable: nodes[k].flags.long_clickable,
                desc: !nodes[k].content_desc.is_empty(),
                ..ItemInputs::default()
            };
            let mut stack = vec![k];
            while let Some(j) = stack.pop() {
                let m = &nodes[j];
                stack.extend(m.children.iter().map(|c| *c as usize));
                if !actionable(m) {
                    continue;
                }
                if j != k && m.flags.clickable {
                    item.inner_clickable += 1;
                }
                if m.children.is_empty() {
                    item.leaves += 1;
                    if !m.flags.clickable && !m.flags.checkable && !editable(m) {
                        item.plain_leaves += 1;
                    }
                }
            }
            s.items.push(item);
        }
    }
    s
}

/// The screens of one source, read as [`collect_inputs`] says.
#[derive(Clone, Debug, Default, Serialize)]
pub struct InputsSource {
    /// The path given.
    pub path: String,
    /// What it was read as: `droidbot`, `graph` or `dumps`.
    pub kind: String,
    /// One entry per screen.
    pub screens: Vec<ScreenInputs>,
    /// Files passed over (unreadable dumps), with the reason.
    pub skipped: Vec<String>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExploreError + '_ {
    move |source| ExploreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn xml_files(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) -> ExploreResult<()> {
    if depth > 16 {
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        let meta = std::fs::symlink_metadata(&p).map_err(io(&p))?;
        if meta.is_dir() {
            xml_files(&p, out, depth + 1)?;
        } else if meta.is_file() && p.extension().is_some_and(|x| x == "xml") {
            out.push(p);
        }
    }
    Ok(())
}

/// Reads `path` as a DroidBot output folder (it has `states/`: every
/// `state_*.json`), a run folder of `sage explore` (it has `graph.json`: every screen
/// of the graph), a uiautomator dump (`.xml`) or a folder of dumps (every `.xml` below
/// it; a file that does not parse is passed over and listed in `skipped`).
pub fn collect_inputs(path: &Path) -> ExploreResult<InputsSource> {
    let mut src = InputsSource {
        path: path.display().to_string(),
        ..InputsSource::default()
    };
    if path.join("states").is_dir() {
        src.kind = "droidbot".into();
        let dir = path.join("states");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(io(&dir))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        for f in files {
            let origin = f.display().to_string();
            let text = std::fs::read_to_string(&f).map_err(io(&f))?;
            let v: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| ExploreError::App {
                    origin: origin.clone(),
                    message: format!(
                        "line {}, column {}: invalid JSON: {e}",
                        e.line(),
                        e.column()
                    ),
                })?;
            let views = v
                .get("views")
                .and_then(serde_json::Value::as_array)
                .ok_or_else(|| ExploreError::App {
                    origin: origin.clone(),
                    message: "field `views`: missing or not a list".into(),
                })?;
            let screen =
                sage_graph::screen_from_views(views, &origin).map_err(|e| ExploreError::App {
                    origin: origin.clone(),
                    message: e.to_string(),
                })?;
            let activity = v.get("foreground_activity").and_then(|a| a.as_str());
            src.screens.push(screen_inputs(&origin, activity, &screen));
        }
    } else if path.join("graph.json").is_file() {
        src.kind = "graph".into();
        let gp = path.join("graph.json");
        let g = sage_graph::UiGraph::load(&gp).map_err(|e| ExploreError::Graph(e.to_string()))?;
        for (id, n) in g.screens() {
            let origin = format!("{}#screen {}", gp.display(), id.0);
            src.screens
                .push(screen_inputs(&origin, n.activity.as_deref(), &n.screen));
        }
    } else {
        src.kind = "dumps".into();
        let mut files = Vec::new();
        if path.is_dir() {
            xml_files(path, &mut files, 0)?;
        } else {
            files.push(path.to_path_buf());
        }
        for f in files {
            match Screen::parse_file(&f) {
                Ok(screen) => {
                    let origin = f.display().to_string();
                    src.screens.push(screen_inputs(&origin, None, &screen));
                }
                Err(e) => src.skipped.push(format!("{}: {e}", f.display())),
            }
        }
    }
    Ok(src)
}

/// Summary figures of a set of screens: median and mean distinct events per screen
/// (all, list screens, other screens) and per list item.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct InputsSummary {
    /// Screens.
    pub screens: usize,
    /// Screens holding a list.
    pub list_screens: usize,
    /// Median distinct events per screen.
    pub distinct_median: f64,
    /// Median distinct events per list screen.
    pub list_distinct_median: f64,
    /// Median distinct events per other screen.
    pub other_distinct_median: f64,
    /// Median leaf touches per screen.
    pub leaf_median: f64,
    /// List items.
    pub items: usize,
    /// Mean leaves per item.
    pub item_leaves_mean: f64,
    /// Median plain leaves per item.
    pub item_plain_leaves_median: f64,
    /// Mean plain leaves per item.
    pub item_plain_leaves_mean: f64,
    /// Mean clickable views inside an item.
    pub item_inner_clickable_mean: f64,
    /// Share of items that are long-clickable.
    pub item_long_clickable_share: f64,
    /// Share of items carrying a content-desc.
    pub item_desc_share: f64,
}

fn median(mut v: Vec<u32>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable();
    let n = v.len();
    if n % 2 == 1 {
        f64::from(v[n / 2])
    } else {
        f64::midpoint(f64::from(v[n / 2 - 1]), f64::from(v[n / 2]))
    }
}

fn mean(v: &[u32]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().map(|x| f64::from(*x)).sum::<f64>() / v.len() as f64
    }
}

/// Summarises `screens`.
pub fn summarise_inputs<'a>(screens: impl IntoIterator<Item = &'a ScreenInputs>) -> InputsSummary {
    let screens: Vec<&ScreenInputs> = screens.into_iter().collect();
    let items: Vec<&ItemInputs> = screens.iter().flat_map(|s| s.items.iter()).collect();
    let share = |f: fn(&ItemInputs) -> bool| {
        if items.is_empty() {
            0.0
        } else {
            items.iter().filter(|i| f(i)).count() as f64 / items.len() as f64
        }
    };
    let plain: Vec<u32> = items.iter().map(|i| i.plain_leaves).collect();
    InputsSummary {
        screens: screens.len(),
        list_screens: screens.iter().filter(|s| s.list).count(),
        distinct_median: median(screens.iter().map(|s| s.distinct).collect()),
        list_distinct_median: median(
            screens
                .iter()
                .filter(|s| s.list)
                .map(|s| s.distinct)
                .collect(),
        ),
        other_distinct_median: median(
            screens
                .iter()
                .filter(|s| !s.list)
                .map(|s| s.distinct)
                .collect(),
        ),
        leaf_median: median(screens.iter().map(|s| s.leaf).collect()),
        items: items.len(),
        item_leaves_mean: mean(&items.iter().map(|i| i.leaves).collect::<Vec<_>>()),
        item_plain_leaves_median: median(plain.clone()),
        item_plain_leaves_mean: mean(&plain),
        item_inner_clickable_mean: mean(
            &items.iter().map(|i| i.inner_clickable).collect::<Vec<_>>(),
        ),
        item_long_clickable_share: share(|i| i.long_clickable),
        item_desc_share: share(|i| i.desc),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_card_list_counts_its_items_leaves_and_droidbot_events() {
        let xml = r#"<?xml version="1.0" encoding="UTF-8"?><hierarchy rotation="0">
<node index="0" text="" resource-id="" class="android.widget.FrameLayout" package="p" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,1920]">
<node index="0" text="" resource-id="p:id/list" class="androidx.recyclerview.widget.RecyclerView" package="p" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="true" focused="false" scrollable="true" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,1500]">
<node index="0" text="" resource-id="p:id/card" class="android.view.ViewGroup" package="p" content-desc="" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="true" password="false" selected="false" bounds="[0,0][1080,500]"><node index="0" text="One" resource-id="p:id/title" class="android.widget.TextView" package="p" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[10,10][500,100]"/><node index="1" text="" resource-id="p:id/like" class="android.widget.ImageButton" package="p" content-desc="Like" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[600,10][700,100]"/></node>
<node index="1" text="" resource-id="p:id/card" class="android.view.ViewGroup" package="p" content-desc="" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,500][1080,1000]"><node index="0" text="Two" resource-id="p:id/title" class="android.widget.TextView" package="p" content-desc="" checkable="false" checked="false" clickable="false" enabled="true" focusable="false" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[10,510][500,600]"/></node>
<node index="2" text="" resource-id="p:id/card" class="android.view.ViewGroup" package="p" content-desc="Three" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,1000][1080,1500]"/>
</node></node></hierarchy>"#;
        let screen = Screen::parse(xml, "t.xml").expect("parses");
        let s = screen_inputs("t", None, &screen);
        // 3 cards + the like button clickable, 4 scrolls, 1 long touch, leaf "One" and
        // "Two" (the like button is clickable, the third card is clickable).
        assert_eq!(
            (s.clickable, s.scroll, s.long_clickable, s.leaf),
            (4, 4, 1, 2)
        );
        assert_eq!(s.leaf_in_clickable, 2);
        assert_eq!(s.total, 11);
        assert!(s.list);
        assert_eq!(s.items.len(), 3);
        assert_eq!(
            s.items[0],
            ItemInputs {
                leaves: 2,
                plain_leaves: 1,
                inner_clickable: 1,
                clickable: true,
                long_clickable: true,
                desc: false,
            }
        );
        assert!(s.items[2].desc && s.items[2].leaves == 1 && s.items[2].plain_leaves == 0);
        let sum = summarise_inputs([&s]);
        assert_eq!((sum.screens, sum.list_screens, sum.items), (1, 1, 3));
        assert!((sum.item_long_clickable_share - 1.0 / 3.0).abs() < 1e-9);
    }
}
