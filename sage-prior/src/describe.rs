//! The `Describer` seam: an edge of the graph in plain words, and a goal for a path.

use petgraph::graph::EdgeIndex;
use sage_explore::{HeuristicAnnotator, RegionAnnotator};
use sage_graph::{Action, Region, Screen, ScreenId, Target, Transition, UiGraph};

use crate::prior::PriorStep;

/// The three texts of one step: pre-state, action and post-state.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StepText {
    /// Pre-state, e.g. `On the Settings screen`.
    pub pre: String,
    /// Action, e.g. `tap "Notifications"`.
    pub act: String,
    /// Post-state, e.g. `the Notifications screen opens`.
    pub post: String,
}

/// Puts graph edges and paths into words.
///
/// The default, [`XmlDescriber`], reads only the XML of the screens and is
/// deterministic; a VLM describer can be plugged in by the binary.
pub trait Describer {
    /// A short human name for a screen, e.g. `Settings`.
    fn screen_name(&self, graph: &UiGraph, screen: ScreenId) -> String;

    /// Describes one edge `from --t--> to` as pre-state, action and post-state.
    fn describe_edge(
        &self,
        graph: &UiGraph,
        from: ScreenId,
        to: ScreenId,
        t: &Transition,
    ) -> StepText;

    /// A goal consistent with where `steps` end (the path's endpoint).
    fn goal(&self, graph: &UiGraph, steps: &[PriorStep]) -> String;
}

/// The deterministic default describer.
///
/// - Screen names: the toolbar title, else the selected tab, else the humanised
///   activity name (`NotificationSettingsActivity` -> `Notification Settings`), else the
///   first short text near the top, else `screen s12`. Content never names a screen:
///   texts of list items and ads (the [`HeuristicAnnotator`]'s homogeneous and
///   distraction regions) are skipped, and a screen opened by tapping a list item (a
///   detail *template*, whose representative shows one item among many, or a feed item
///   that changes on every visit) is named by its toolbar title only when that title is
///   not one of the list's item texts, else by its activity, else `{list screen} item`.
/// - Control labels: text, else content-desc, else the humanised resource-id
///   ([`sage_graph::Target::label`]).
/// - Goals: from the last step, e.g. `Open Notifications in Settings`,
///   `Open Details via "Help" in Inbox`, `Search for "pizza" in Home`. The tapped
///   label of a list item is content too, so a goal ending on an item tap names the
///   template and the list's screen only: `Open Details in Inbox`.
#[derive(Clone, Copy, Debug, Default)]
pub struct XmlDescriber;

/// Words in resource-ids and classes that mark a toolbar or title bar.
const TOOLBAR_MARKERS: &[&str] = &[
    "toolbar",
    "action_bar",
    "actionbar",
    "title_bar",
    "titlebar",
    "appbar",
    "app_bar",
];
/// Words in resource-ids and classes that mark a tab strip or bottom navigation.
const TAB_MARKERS: &[&str] = &[
    "tab",
    "bottom_nav",
    "bottomnav",
    "navigation",
    "nav_bar",
    "navbar",
];

fn lower_contains_any(s: &str, markers: &[&str]) -> bool {
    let l = s.to_ascii_lowercase();
    markers.iter().any(|m| l.contains(m))
}

/// Nodes of `screen` whose text is content rather than chrome: items of a homogeneous
/// list or grid, and ads (the default region annotator's homogeneous and distraction
/// regions). Feed titles, counters in cards and sponsored texts live there.
fn content_nodes(screen: &Screen) -> Vec<bool> {
    HeuristicAnnotator
        .annotate(screen, (0, 0))
        .regions
        .iter()
        .map(|r| matches!(r, Region::Homogeneous | Region::Distraction))
        .collect()
}

/// Top and height of the first window root (a dialog's own frame when it is alone),
/// `(0, 0)` when unknown.
fn screen_frame(screen: &Screen) -> (i32, i32) {
    screen
        .roots
        .first()
        .and_then(|r| screen.nodes.get(*r as usize))
        .map_or((0, 0), |n| (n.bounds.top, n.bounds.height()))
}

/// Whether `n` starts in the top quarter of a frame (always true for an unknown frame).
fn near_top(n: &sage_graph::Node, (top, height): (i32, i32)) -> bool {
    height <= 0 || n.bounds.top - top < height / 4
}

/// Whether a resource-id names a title: a `title` word in it (`title`, `alertTitle`,
/// `toolbar_title`; not `subtitle`).
fn is_title_id(resource_id: &str) -> bool {
    let short = resource_id.rsplit('/').next().unwrap_or("");
    let mut word = String::new();
    let mut prev_lower = false;
    for c in short.chars().chain(std::iter::once('_')) {
        let boundary = !c.is_alphanumeric() || (c.is_uppercase() && prev_lower);
        if boundary {
            if word == "title" {
                return true;
            }
            word.clear();
        }
        prev_lower = c.is_lowercase() || c.is_ascii_digit();
        if c.is_alphanumeric() {
            word.extend(c.to_lowercase());
        }
    }
    false
}

/// A text that reads like a moving value (a counter, a clock, "5 min ago") rather than a
/// name: it holds a digit. Only the weak fallbacks (a title-like id, the top text) use it.
fn looks_volatile(text: &str) -> bool {
    text.chars().any(|c| c.is_ascii_digit())
}

/// First non-empty text of `i` or its descendants (pre-order), preferring nodes whose
/// resource-id says `title`, skipping content nodes.
fn first_text_below(screen: &Screen, i: usize, content: &[bool]) -> Option<String> {
    let mut stack = vec![i];
    let mut first: Option<String> = None;
    let mut guard = 0usize;
    while let Some(n) = stack.pop() {
        guard += 1;
        if guard > screen.nodes.len() + 1 {
            break; // malformed child links: never loop forever
        }
        let Some(node) = screen.nodes.get(n) else {
            continue;
        };
        if content.get(n).copied().unwrap_or(false) {
            continue;
        }
        let t = node.text.trim();
        if !t.is_empty() {
            if node.resource_id.to_ascii_lowercase().contains("title") {
                return Some(t.to_string());
            }
            if first.is_none() {
                first = Some(t.to_string());
            }
        }
        for c in node.children.iter().rev() {
            stack.push(*c as usize);
        }
    }
    first
}

/// Whether a node or one of its ancestors is clickable (a row, a card): its text is
/// the control's label, not the screen's title.
fn inside_clickable(screen: &Screen, i: usize) -> bool {
    let mut cur = Some(i);
    let mut hops = 0;
    while let Some(n) = cur {
        let Some(node) = screen.nodes.get(n) else {
            return false;
        };
        if node.flags.clickable {
            return true;
        }
        hops += 1;
        if hops > 64 {
            return false;
        }
        cur = node.parent.map(|p| p as usize);
    }
    false
}

/// The node of `screen` a target was aimed at: same class, resource-id and bounds.
fn node_of(screen: &Screen, target: &Target) -> Option<usize> {
    screen.nodes.iter().position(|n| {
        n.bounds == target.bounds && n.resource_id == target.resource_id && n.class == target.class
    })
}

/// Whether `t`, taken on screen `from`, taps an item of a homogeneous list: by the region
/// the explorer recorded, else (imported graphs) by annotating `from`.
fn is_item_tap(graph: &UiGraph, from: ScreenId, t: &Transition) -> bool {
    if let Some(r) = t.region {
        return r == Region::Homogeneous;
    }
    let (Some(target), Some(node)) = (t.action.target(), graph.screen(from)) else {
        return false;
    };
    node_of(&node.screen, target).is_some_and(|i| {
        HeuristicAnnotator.annotate(&node.screen, (0, 0)).region(i) == Region::Homogeneous
    })
}

/// The screens that open `id` by a list-item tap, ascending: `id` is then a template.
fn template_sources(graph: &UiGraph, id: ScreenId) -> Vec<ScreenId> {
    let mut out: Vec<ScreenId> = graph
        .incoming(id)
        .into_iter()
        .filter(|(from, t)| *from != id && is_item_tap(graph, *from, t))
        .map(|(from, _)| from)
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

fn is_tab_like(screen: &Screen, i: usize) -> bool {
    let mut cur = Some(i);
    let mut hops = 0;
    while let Some(n) = cur {
        let Some(node) = screen.nodes.get(n) else {
            return false;
        };
        if lower_contains_any(&node.class, TAB_MARKERS)
            || lower_contains_any(&node.resource_id, TAB_MARKERS)
        {
            return true;
        }
        hops += 1;
        if hops > 6 {
            return false;
        }
        cur = node.parent.map(|p| p as usize);
    }
    false
}

/// `com.app.ui.NotificationSettingsActivity` -> `Notification Settings`.
pub fn humanise_activity(activity: &str) -> String {
    let short = activity.rsplit(['.', '/', '$']).next().unwrap_or(activity);
    let short = short.strip_suffix("Activity").unwrap_or(short);
    let short = short.strip_suffix("Fragment").unwrap_or(short);
    let mut out = String::new();
    let mut prev_lower = false;
    for c in short.chars() {
        if c == '_' || c == '-' {
            if !out.ends_with(' ') && !out.is_empty() {
                out.push(' ');
            }
            prev_lower = false;
            continue;
        }
        if c.is_uppercase() && prev_lower && !out.ends_with(' ') {
            out.push(' ');
        }
        prev_lower = c.is_lowercase() || c.is_ascii_digit();
        out.push(c);
    }
    out.trim().to_string()
}

impl XmlDescriber {
    /// The toolbar title of a screen, if it has one.
    ///
    /// A toolbar is a node whose class or resource-id says toolbar / action bar / title
    /// bar and that looks like one: in the top quarter and at most a quarter of the
    /// screen high (so `android:id/action_bar_root`, the whole window, is not one). Its
    /// title is its first text, preferring a `title` resource-id. Without a toolbar, a
    /// short text near the top whose resource-id says it is the title. Content texts
    /// (list items, ads) never count.
    pub fn toolbar_title(screen: &Screen) -> Option<String> {
        Self::toolbar_title_with(screen, &content_nodes(screen))
    }

    fn toolbar_title_with(screen: &Screen, content: &[bool]) -> Option<String> {
        let frame = screen_frame(screen);
        let is_content = |i: usize| content.get(i).copied().unwrap_or(false);
        let bar_like = |n: &sage_graph::Node| {
            frame.1 <= 0
                || (n.bounds.height() > 0 && n.bounds.height() * 4 <= frame.1 && near_top(n, frame))
        };
        for (i, n) in screen.nodes.iter().enumerate() {
            if (lower_contains_any(&n.class, TOOLBAR_MARKERS)
                || lower_contains_any(&n.resource_id, TOOLBAR_MARKERS))
                && !is_content(i)
                && bar_like(n)
            {
                if let Some(t) = first_text_below(screen, i, content) {
                    return Some(t);
                }
            }
        }
        // A node whose id says it is the screen title (not a row's or a card's title).
        screen.nodes.iter().enumerate().find_map(|(i, n)| {
            let t = n.text.trim();
            (!t.is_empty()
                && is_title_id(&n.resource_id)
                && !is_content(i)
                && !looks_volatile(t)
                && near_top(n, frame)
                && !inside_clickable(screen, i))
            .then(|| t.to_string())
        })
    }

    /// The label of the selected tab of a screen, if it has one.
    pub fn selected_tab(screen: &Screen) -> Option<String> {
        Self::selected_tab_with(screen, &content_nodes(screen))
    }

    fn selected_tab_with(screen: &Screen, content: &[bool]) -> Option<String> {
        screen.nodes.iter().enumerate().find_map(|(i, n)| {
            if !(n.flags.selected && is_tab_like(screen, i))
                || content.get(i).copied().unwrap_or(false)
            {
                return None;
            }
            let own = n.label();
            let has_own = !n.text.trim().is_empty() || !n.content_desc.trim().is_empty();
            if has_own {
                Some(own)
            } else {
                first_text_below(screen, i, content)
                    .or(Some(own))
                    .filter(|s| !s.is_empty())
            }
        })
    }

    /// The first short, non-content, non-numeric text in the top quarter of the screen.
    fn top_text(screen: &Screen, content: &[bool]) -> Option<String> {
        let frame = screen_frame(screen);
        screen.nodes.iter().enumerate().find_map(|(i, n)| {
            let t = n.text.trim();
            (!t.is_empty()
                && t.chars().count() <= 30
                && near_top(n, frame)
                && !content.get(i).copied().unwrap_or(false)
                && !looks_volatile(t))
            .then(|| t.to_string())
        })
    }

    /// The name of a screen from its own XML and activity, ignoring how it was reached.
    fn own_name(graph: &UiGraph, id: ScreenId, content: &[bool]) -> Option<String> {
        let node = graph.screen(id)?;
        Self::toolbar_title_with(&node.screen, content)
            .or_else(|| Self::selected_tab_with(&node.screen, content))
            .or_else(|| {
                node.activity
                    .as_deref()
                    .map(humanise_activity)
                    .filter(|s| !s.is_empty())
            })
            .or_else(|| Self::top_text(&node.screen, content))
    }

    /// The name of a template screen `id` opened by list items of `sources`: its toolbar
    /// title unless that title is an item text of one of the lists (the item's content,
    /// shown as the title), else its activity unless a list screen shares it, else
    /// `{first list screen} item`.
    fn template_name(graph: &UiGraph, id: ScreenId, sources: &[ScreenId]) -> Option<String> {
        let node = graph.screen(id)?;
        let content = content_nodes(&node.screen);
        let mut item_texts: Vec<&str> = Vec::new();
        let mut source_activities: Vec<&str> = Vec::new();
        for s in sources {
            let Some(src) = graph.screen(*s) else {
                continue;
            };
            let src_content = content_nodes(&src.screen);
            item_texts.extend(
                src.screen
                    .nodes
                    .iter()
                    .zip(&src_content)
                    .filter(|(n, c)| **c && !n.text.trim().is_empty())
                    .map(|(n, _)| n.text.trim()),
            );
            source_activities.extend(src.activity.as_deref());
        }
        if let Some(t) = Self::toolbar_title_with(&node.screen, &content) {
            if !item_texts.contains(&t.as_str()) {
                return Some(t);
            }
        }
        if let Some(a) = node.activity.as_deref() {
            let name = humanise_activity(a);
            if !name.is_empty() && !source_activities.contains(&a) {
                return Some(name);
            }
        }
        let first = *sources.first()?;
        let list = graph.screen(first)?;
        let list_name = Self::own_name(graph, first, &content_nodes(&list.screen))
            .unwrap_or_else(|| format!("screen {first}"));
        Some(format!("{list_name} item"))
    }
}

fn quote(label: &str) -> String {
    format!("\"{}\"", label.replace('"', "'"))
}

/// `the Settings screen`, unless the name already says screen/page.
fn the_screen(name: &str) -> String {
    let l = name.to_ascii_lowercase();
    if l.ends_with(" screen") || l.ends_with(" page") || name.starts_with("screen s") {
        format!("the {name}")
    } else {
        format!("the {name} screen")
    }
}

impl Describer for XmlDescriber {
    fn screen_name(&self, graph: &UiGraph, id: ScreenId) -> String {
        let Some(node) = graph.screen(id) else {
            return format!("screen {id}");
        };
        let sources = template_sources(graph, id);
        let name = if sources.is_empty() {
            Self::own_name(graph, id, &content_nodes(&node.screen))
        } else {
            Self::template_name(graph, id, &sources)
        };
        name.unwrap_or_else(|| format!("screen {id}"))
    }

    fn describe_edge(
        &self,
        graph: &UiGraph,
        from: ScreenId,
        to: ScreenId,
        t: &Transition,
    ) -> StepText {
        let from_name = self.screen_name(graph, from);
        let pre = format!("On {}", the_screen(&from_name));
        let label = |a: &Action| a.target().map(|t| quote(&t.label())).unwrap_or_default();
        let act = match &t.action {
            Action::Tap { .. } => format!("tap {}", label(&t.action)),
            Action::LongPress { .. } => format!("long-press {}", label(&t.action)),
            Action::Swipe { target, .. } => {
                let dir = match t.action.direction() {
                    Some(sage_graph::Direction::Up) => "up",
                    Some(sage_graph::Direction::Down) => "down",
                    Some(sage_graph::Direction::Left) => "left",
                    Some(sage_graph::Direction::Right) => "right",
                    None => "",
                };
                match target {
                    Some(tg) => format!("swipe {dir} on {}", quote(&tg.label())),
                    None => format!("swipe {dir}"),
                }
            }
            Action::TypeText { text, .. } => {
                format!("type {} into {}", quote(text), label(&t.action))
            }
            Action::Back => "press Back".to_string(),
            Action::Home => "press Home".to_string(),
            Action::Launch { package, .. } => format!("launch {package}"),
        };
        let post = if from == to {
            format!("{} updates", the_screen(&from_name))
        } else {
            format!("{} opens", the_screen(&self.screen_name(graph, to)))
        };
        StepText { pre, act, post }
    }

    fn goal(&self, graph: &UiGraph, steps: &[PriorStep]) -> String {
        let Some(last) = steps.last() else {
            return format!("Stay in {}", graph.app);
        };
        let from = self.screen_name(graph, last.from);
        let to = self.screen_name(graph, last.to);
        // The label of a list item is its content (a feed title, "Item 3"): the goal
        // names the template and the list's screen instead.
        let item_tap = graph
            .petgraph()
            .edge_weight(EdgeIndex::new(last.edge as usize))
            .is_some_and(|t| is_item_tap(graph, last.from, t));
        let label = if item_tap {
            String::new()
        } else {
            last.action
                .target()
                .map(sage_graph::Target::label)
                .unwrap_or_default()
        };
        match &last.action {
            Action::TypeText { text, target } => {
                let l = format!("{} {}", target.resource_id, target.label()).to_ascii_lowercase();
                if l.contains("search") || l.contains("搜索") {
                    format!("Search for {} in {from}", quote(text))
                } else {
                    format!("Enter {} in {} on {from}", quote(text), quote(&label))
                }
            }
            Action::Launch { package, .. } => format!("Launch {package}"),
            _ if last.from == last.to => {
                if label.is_empty() {
                    format!("Use {from}")
                } else {
                    format!("Use {} in {from}", quote(&label))
                }
            }
            _ if label.is_empty() || label.to_lowercase().contains(&to.to_lowercase()) => {
                format!("Open {to} in {from}")
            }
            _ => format!("Open {to} via {} in {from}", quote(&label)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn humanises_activity_names() {
        assert_eq!(
            humanise_activity("com.app.ui.NotificationSettingsActivity"),
            "Notification Settings"
        );
        assert_eq!(humanise_activity("com.app/.MainActivity"), "Main");
        assert_eq!(humanise_activity("com.app.settings_page"), "settings page");
    }

    #[test]
    fn the_window_root_is_no_toolbar_and_content_never_names_a_screen() {
        // android:id/action_bar_root spans the whole window; the feed's item titles
        // (homogeneous cards) come before the real toolbar in document order.
        let card = |i: u32| {
            let top = 400 + i * 200;
            format!(
                r#"<node class="android.view.ViewGroup" resource-id="p:id/feed_card" clickable="true" package="p" bounds="[0,{top}][1080,{}]">
                   <node class="android.widget.TextView" resource-id="p:id/item_title" text="Fresh story {i}" package="p" bounds="[40,{}][1000,{}]"/></node>"#,
                top + 200,
                top + 20,
                top + 90
            )
        };
        let cards: String = (0..4).map(card).collect();
        let xml = format!(
            r#"<hierarchy rotation="0"><node class="android.widget.LinearLayout" resource-id="android:id/action_bar_root" package="p" bounds="[0,0][1080,1920]">
              <node class="androidx.recyclerview.widget.RecyclerView" resource-id="p:id/feed" scrollable="true" package="p" bounds="[0,300][1080,1800]">{cards}</node>
              <node class="android.view.ViewGroup" resource-id="p:id/toolbar" package="p" bounds="[0,60][1080,200]">
                <node class="android.widget.TextView" text="Discover" package="p" bounds="[40,90][400,170]"/>
              </node></node></hierarchy>"#
        );
        let s = Screen::parse(&xml, "<memory>").unwrap();
        assert_eq!(XmlDescriber::toolbar_title(&s).as_deref(), Some("Discover"));
        let no_toolbar = xml.replace("p:id/toolbar", "p:id/header");
        let s = Screen::parse(&no_toolbar, "<memory>").unwrap();
        assert_eq!(
            XmlDescriber::toolbar_title(&s),
            None,
            "item titles are content"
        );
        assert_eq!(
            XmlDescriber::top_text(&s, &content_nodes(&s)).as_deref(),
            Some("Discover")
        );
    }

    #[test]
    fn title_ids_are_words_not_substrings() {
        for id in [
            "p:id/title",
            "p:id/alertTitle",
            "toolbar_title",
            "title_text",
        ] {
            assert!(is_title_id(id), "{id}");
        }
        for id in ["p:id/subtitle", "p:id/entitled", ""] {
            assert!(!is_title_id(id), "{id}");
        }
    }

    #[test]
    fn reads_toolbar_title_and_selected_tab() {
        let xml = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="p" bounds="[0,0][1080,1920]">
          <node class="androidx.appcompat.widget.Toolbar" resource-id="p:id/toolbar" package="p" bounds="[0,0][1080,160]">
            <node class="android.widget.TextView" text="Preferences" package="p" bounds="[40,40][400,120]"/>
          </node>
          <node class="com.google.android.material.bottomnavigation.BottomNavigationView" resource-id="p:id/bottom_nav" package="p" bounds="[0,1800][1080,1920]">
            <node class="android.widget.FrameLayout" content-desc="Me" selected="true" clickable="true" package="p" bounds="[540,1800][1080,1920]"/>
          </node></node></hierarchy>"#;
        let s = Screen::parse(xml, "<memory>").unwrap();
        assert_eq!(
            XmlDescriber::toolbar_title(&s).as_deref(),
            Some("Preferences")
        );
        assert_eq!(XmlDescriber::selected_tab(&s).as_deref(), Some("Me"));
    }
}
