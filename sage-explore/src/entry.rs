//! The entry-screen rule: the app's first functional screen after launch overlays.
//!
//! Apps open with promos, permission dialogs, onboarding pages, "what's new" sheets and
//! splash screens, and which of them an exploration meets first depends on the run. A
//! prior must not: priors, online tasks and retrieval all start at the *entry screen*,
//! which this module defines once.
//!
//! - [`launch_overlay_kind`] says whether one screen is a launch overlay, and which kind
//!   (from its XML alone, so it applies to a live screen as well as to a graph node).
//! - [`find_entry`] walks from the graph's launch screen (`UiGraph::root`) through
//!   launch overlays along recorded transitions, breadth first, to the nearest screen of
//!   the app that is not an overlay and not a crash page: that is the entry screen, and
//!   the overlays on the way, with the transition that dismissed each, are the record
//!   ([`sage_graph::LaunchEntry`]).
//! - [`mark_entry`] stores that record in the graph; the explorer calls it before it
//!   writes `graph.json`. [`entry_of`] is what readers call: the recorded entry, or the
//!   rule applied now to a graph that has none (format_version 1, imports).
//!
//! ```
//! use sage_graph::{Action, ScreenNode, Screen, Transition, UiGraph};
//!
//! let xml = |pkg: &str, label: &str| format!(
//!     r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="{pkg}"
//!     bounds="[0,0][1080,1920]"><node class="android.widget.Button" text="{label}"
//!     resource-id="{pkg}:id/b" clickable="true" package="{pkg}" bounds="[10,10][500,100]"/>
//!     </node></hierarchy>"#);
//! let node = |pkg: &str, label: &str| {
//!     ScreenNode::new(Screen::parse(&xml(pkg, label), "<m>").unwrap(), None, None)
//! };
//! let mut g = UiGraph::new("com.example");
//! let dialog = g.add_screen(node("com.android.permissioncontroller", "Allow"));
//! let home = g.add_screen(node("com.example", "Search"));
//! g.add_transition(dialog, home, Transition {
//!     action: Action::Back, region: None, seen: 1, executed: true, verified: true,
//! });
//! let entry = sage_explore::find_entry(&g).unwrap();
//! assert_eq!(entry.screen, home);
//! assert_eq!(entry.overlays[0].kind, sage_graph::OverlayKind::Permission);
//! ```

use std::collections::VecDeque;

use sage_graph::{
    Action, LaunchEntry, LaunchOverlay, OverlayKind, Region, Screen, ScreenId, UiGraph,
};

use crate::explorer::{HeuristicAnnotator, RegionAnnotator};

/// Why a graph has no entry screen.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum NoEntry {
    /// The graph has no launch screen (`root` is missing or names no screen).
    NoRoot,
    /// Every screen reachable from the launch screen through recorded transitions is a
    /// launch overlay, another app's screen or a crash page: the exploration never got
    /// past the overlays. `overlays` lists them, launch screen first.
    OnlyOverlays {
        /// The launch overlays met, with their kind.
        overlays: Vec<(ScreenId, OverlayKind)>,
    },
}

impl std::fmt::Display for NoEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoEntry::NoRoot => f.write_str("the graph has no launch screen (field `root`)"),
            NoEntry::OnlyOverlays { overlays } => {
                let list: Vec<String> = overlays
                    .iter()
                    .map(|(id, k)| format!("{id} ({k})"))
                    .collect();
                write!(
                    f,
                    "the graph's launch screen is a launch overlay and no recorded transition \
                     leads past the overlays [{}] to a functional screen of the app \
                     (explore longer, or dismiss the overlay by hand before exploring)",
                    list.join(", ")
                )
            }
        }
    }
}

/// Labels of controls that dismiss an overlay or move through onboarding (lower case).
const DISMISS_WORDS: &[&str] = &[
    "skip",
    "next",
    "get started",
    "start",
    "continue",
    "done",
    "got it",
    "ok",
    "okay",
    "not now",
    "later",
    "maybe later",
    "no thanks",
    "close",
    "dismiss",
    "allow",
    "don\u{2019}t allow",
    "don't allow",
    "deny",
    "accept",
    "agree",
    "let's go",
    "跳过",
    "下一步",
    "开始",
    "知道了",
    "我知道了",
    "同意",
    "以后再说",
];

/// Labels that only onboarding shows (lower case).
const ONBOARDING_WORDS: &[&str] = &["skip", "next", "get started", "跳过", "下一步"];

/// Texts that name a "what's new" sheet (lower case).
const WHATS_NEW_WORDS: &[&str] = &["what's new", "what\u{2019}s new", "whats new", "新功能"];

/// Packages of system permission dialogs.
fn is_permission_package(p: &str) -> bool {
    p.contains("permissioncontroller") || p.ends_with(".packageinstaller")
}

/// The label of a clickable node: its own text or description, else the first text or
/// description below it (rows carry their title in a child).
fn clickable_label(screen: &Screen, i: usize) -> String {
    let mut stack = vec![i];
    while let Some(j) = stack.pop() {
        let Some(n) = screen.nodes.get(j) else {
            continue;
        };
        for s in [&n.text, &n.content_desc] {
            let t = s.trim();
            if !t.is_empty() {
                return t.to_lowercase();
            }
        }
        stack.extend(n.children.iter().rev().map(|c| *c as usize));
    }
    String::new()
}

/// Whether a screen is a promo or ad interstitial: at least half of its clickable
/// controls are in the [`HeuristicAnnotator`]'s distraction region (ad or promo markers).
/// One banner among the functions of a screen does not make it one.
pub fn is_promo_screen(screen: &Screen) -> bool {
    let map = HeuristicAnnotator.annotate(screen, (0, 0));
    let (mut clickable, mut ads) = (0usize, 0usize);
    for (i, n) in screen.nodes.iter().enumerate() {
        if n.flags.clickable {
            clickable += 1;
            if map.region(i) == Region::Distraction {
                ads += 1;
            }
        }
    }
    ads > 0 && ads * 2 >= clickable
}

/// Whether `screen`, shown by app `app` at launch, is a launch overlay, and which kind.
///
/// In order: a screen of another package is a [`OverlayKind::Permission`] dialog (a
/// permission controller) or another [`OverlayKind::System`] surface (when `app` is
/// known; graphs of several apps, `app` empty, have no foreign screens); a screen with an
/// editable field is never an overlay (a sign-in form is a function); a promo screen
/// ([`is_promo_screen`]) is a [`OverlayKind::Promo`]; a screen with no clickable control
/// is a [`OverlayKind::Splash`] (a screen of at most one node shows nothing and is no
/// evidence: no overlay); a screen of at most five clickable controls that saying
/// "what's new" is a [`OverlayKind::WhatsNew`]; one whose clickable controls are all
/// dismissal words (`Skip`, `Next`, `Got it`, `Not now`...) is an
/// [`OverlayKind::Onboarding`] page when one of them is `Skip`, `Next` or `Get started`,
/// else a [`OverlayKind::WhatsNew`] sheet. Anything else is a functional screen.
///
/// # Complexity
/// O(nodes) plus one region annotation of the screen.
pub fn launch_overlay_kind(screen: &Screen, app: &str) -> Option<OverlayKind> {
    let package = screen.package();
    if !app.is_empty() && !package.is_empty() && package != app {
        return Some(if is_permission_package(package) {
            OverlayKind::Permission
        } else {
            OverlayKind::System
        });
    }
    if screen.nodes.len() <= 1 {
        // Imported graphs without XML, or with one bare container (ColorBench's home
        // screen, whose app launches have no control): no evidence either way.
        return None;
    }
    if screen
        .nodes
        .iter()
        .any(|n| n.class.ends_with("EditText") || n.class.ends_with("AutoCompleteTextView"))
    {
        return None;
    }
    if is_promo_screen(screen) {
        return Some(OverlayKind::Promo);
    }
    let labels: Vec<String> = screen
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.flags.clickable)
        .map(|(i, _)| clickable_label(screen, i))
        .collect();
    if labels.is_empty() {
        return Some(OverlayKind::Splash);
    }
    if labels.len() > 5 {
        return None;
    }
    let says_whats_new = screen.nodes.iter().any(|n| {
        let t = n.text.to_lowercase();
        WHATS_NEW_WORDS.iter().any(|w| t.contains(w))
    });
    if says_whats_new {
        return Some(OverlayKind::WhatsNew);
    }
    if labels.iter().all(|l| DISMISS_WORDS.contains(&l.as_str())) {
        let onboarding = labels
            .iter()
            .any(|l| ONBOARDING_WORDS.contains(&l.as_str()));
        return Some(if onboarding {
            OverlayKind::Onboarding
        } else {
            OverlayKind::WhatsNew
        });
    }
    None
}

/// [`launch_overlay_kind`] of a graph's screen.
pub fn overlay_kind_in(graph: &UiGraph, id: ScreenId) -> Option<OverlayKind> {
    let node = graph.screen(id)?;
    let app = if node.package.is_empty() || graph.app.is_empty() {
        ""
    } else {
        graph.app.as_str()
    };
    if !app.is_empty() && node.package != app {
        return Some(if is_permission_package(&node.package) {
            OverlayKind::Permission
        } else {
            OverlayKind::System
        });
    }
    launch_overlay_kind(&node.screen, app)
}

/// Whether a screen shows a crash, ANR or error message (such a screen is no entry).
fn is_error_page(graph: &UiGraph, id: ScreenId) -> bool {
    const MARKERS: &[&str] = &[
        "has stopped",
        "keeps stopping",
        "isn't responding",
        "is not responding",
        "unfortunately,",
        "something went wrong",
        "已停止运行",
        "无响应",
    ];
    graph.screen(id).is_some_and(|n| {
        n.screen.nodes.iter().any(|x| {
            let t = x.text.to_lowercase();
            !t.is_empty() && MARKERS.iter().any(|m| t.contains(m))
        })
    })
}

/// The order a dismissal is preferred in among the transitions out of an overlay: a
/// touch first (a button says how), then BACK, then a launch; HOME and taps on ads never.
fn dismissal_rank(a: &Action, region: Option<Region>) -> Option<u8> {
    if region == Some(Region::Distraction) {
        return None;
    }
    match a {
        Action::Home => None,
        Action::Back => Some(1),
        Action::Launch { .. } => Some(2),
        other => {
            let ad = other.target().is_some_and(|t| {
                let hay = format!("{} {} {}", t.resource_id, t.text, t.content_desc).to_lowercase();
                hay.contains("sponsored")
                    || hay.contains("promo_cta")
                    || hay.contains("advert")
                    || hay.contains("广告")
            });
            (!ad).then_some(0)
        }
    }
}

/// The entry screen of `graph` by the rule of this module (see the module doc), ignoring
/// any entry already recorded.
///
/// From the launch screen the search moves only through launch overlays
/// ([`overlay_kind_in`]); out of each, along its recorded transitions (touches before
/// BACK before launches, in insertion order within a kind; never HOME or an ad); it stops
/// at the first screen (fewest dismissals) that is the app's own, not an overlay and not
/// a crash page. A launch screen that is no overlay is its own entry, with no overlays.
///
/// # Complexity
/// O(V + E) plus one overlay classification per screen visited.
pub fn find_entry(graph: &UiGraph) -> Result<LaunchEntry, NoEntry> {
    let root = graph.root.ok_or(NoEntry::NoRoot)?;
    if graph.screen(root).is_none() {
        return Err(NoEntry::NoRoot);
    }
    let Some(root_kind) = overlay_kind_in(graph, root) else {
        return Ok(LaunchEntry {
            screen: root,
            overlays: Vec::new(),
        });
    };
    walk_past(graph, root, root_kind, |id| overlay_kind_in(graph, id))
        .map(|(screen, overlays)| LaunchEntry { screen, overlays })
        .map_err(|overlays| NoEntry::OnlyOverlays { overlays })
}

/// A screen past overlays, and the overlays dismissed to reach it.
type Passed = (ScreenId, Vec<LaunchOverlay>);

/// The walk of [`find_entry`] from the overlay `start` (of kind `start_kind`) through
/// the screens `classify` calls overlays, to the nearest screen of the app that is none
/// and no crash page: that screen and the overlays dismissed on the way, or every
/// overlay met when none leads past them.
fn walk_past(
    graph: &UiGraph,
    start: ScreenId,
    start_kind: OverlayKind,
    classify: impl Fn(ScreenId) -> Option<OverlayKind>,
) -> Result<Passed, Vec<(ScreenId, OverlayKind)>> {
    let n = graph.screen_count();
    // Transitions by source screen, with their index, in insertion order.
    let mut by_source: Vec<Vec<(u32, ScreenId, &sage_graph::Transition)>> = vec![Vec::new(); n];
    for (i, (a, b, t)) in graph.transitions().enumerate() {
        if let Some(list) = by_source.get_mut(a.0 as usize) {
            list.push((i as u32, b, t));
        }
    }
    // prev[v] = (overlay it was reached from, transition index).
    let mut prev: Vec<Option<(u32, u32)>> = vec![None; n];
    let mut kind: Vec<Option<OverlayKind>> = vec![None; n];
    let mut seen = vec![false; n];
    let Some(slot) = seen.get_mut(start.0 as usize) else {
        return Err(Vec::new());
    };
    *slot = true;
    kind[start.0 as usize] = Some(start_kind);
    let mut met = vec![(start, start_kind)];
    let mut queue = VecDeque::from([start.0]);
    while let Some(v) = queue.pop_front() {
        let mut out: Vec<(u8, u32, u32)> = by_source[v as usize]
            .iter()
            .filter_map(|(i, to, t)| dismissal_rank(&t.action, t.region).map(|r| (r, *i, to.0)))
            .collect();
        out.sort_unstable();
        for (_, edge, w) in out {
            let wi = w as usize;
            if seen[wi] {
                continue;
            }
            seen[wi] = true;
            prev[wi] = Some((v, edge));
            let id = ScreenId(w);
            match classify(id) {
                Some(k) => {
                    kind[wi] = Some(k);
                    met.push((id, k));
                    queue.push_back(w);
                }
                None if !is_error_page(graph, id) => {
                    return Ok((id, unwind(&by_source, &prev, &kind, w)));
                }
                None => {}
            }
        }
    }
    Err(met)
}

/// Whether a screen that a forward step lands on *inside* the app is an overlay to pass
/// through ([`pass_overlays`]), and which kind: a screen of another package (a
/// [`OverlayKind::Permission`] dialog or another [`OverlayKind::System`] surface) or a
/// [`OverlayKind::Promo`] ([`is_promo_screen`]). The other launch kinds (splash, what's
/// new, onboarding) need the launch to tell them: met after a step, a screen with no
/// control or with only `OK` is as likely the function the step opened (an About page, a
/// confirmation), so it stays a screen of the path.
pub fn mid_path_overlay_kind(graph: &UiGraph, id: ScreenId) -> Option<OverlayKind> {
    let node = graph.screen(id)?;
    if !graph.app.is_empty() && !node.package.is_empty() && node.package != graph.app {
        return Some(if is_permission_package(&node.package) {
            OverlayKind::Permission
        } else {
            OverlayKind::System
        });
    }
    is_promo_screen(&node.screen).then_some(OverlayKind::Promo)
}

/// The overlay rule after a forward step: when a step lands on an overlay instead of a
/// screen of the task (a promo on a tab's first visit, a permission dialog in front of a
/// camera), the step *passes through* it. From `overlay` the walk of [`find_entry`] goes
/// through overlays ([`mid_path_overlay_kind`], and `entry`'s launch overlays, which are
/// overlays wherever they are met) along their recorded dismissals (touches, then BACK,
/// then a launch; never HOME or an ad) to the nearest screen of the app that is no overlay
/// and no crash page. Returns that screen and the overlays dismissed on the way (first
/// met first), or `None` when `overlay` is no overlay or no recorded dismissal leads past.
///
/// A prior's step that passes through overlays goes from its source to the screen behind
/// them, so a prior is the same whether or not the exploration met the overlay on that
/// step (`sage_prior` records the passed overlays on the step).
///
/// # Complexity
/// O(V + E) plus one classification per screen visited.
pub fn pass_overlays(
    graph: &UiGraph,
    entry: Option<&LaunchEntry>,
    overlay: ScreenId,
) -> Option<(ScreenId, Vec<LaunchOverlay>)> {
    let classify = |id: ScreenId| {
        entry
            .and_then(|e| e.overlays.iter().find(|o| o.screen == id).map(|o| o.kind))
            .or_else(|| mid_path_overlay_kind(graph, id))
    };
    let kind = classify(overlay)?;
    walk_past(graph, overlay, kind, classify).ok()
}

fn unwind(
    by_source: &[Vec<(u32, ScreenId, &sage_graph::Transition)>],
    prev: &[Option<(u32, u32)>],
    kind: &[Option<OverlayKind>],
    mut at: u32,
) -> Vec<LaunchOverlay> {
    let mut out = Vec::new();
    while let Some((from, edge)) = prev[at as usize] {
        let action = by_source[from as usize]
            .iter()
            .find(|(i, _, _)| *i == edge)
            .map_or(Action::Back, |(_, _, t)| t.action.clone());
        out.push(LaunchOverlay {
            screen: ScreenId(from),
            kind: kind[from as usize].unwrap_or(OverlayKind::System),
            transition: edge,
            action,
            to: ScreenId(at),
        });
        at = from;
    }
    out.reverse();
    out
}

/// Records the entry of [`find_entry`] in `graph.entry` (`None` when the graph has none)
/// and returns it.
pub fn mark_entry(graph: &mut UiGraph) -> Result<LaunchEntry, NoEntry> {
    let found = find_entry(graph);
    graph.entry = found.as_ref().ok().cloned();
    found
}

/// The entry of `graph` for a reader: the recorded one when there is one, else
/// [`find_entry`] now (graphs of format_version 1, imports, hand-made graphs).
pub fn entry_of(graph: &UiGraph) -> Result<LaunchEntry, NoEntry> {
    match &graph.entry {
        Some(e) if graph.screen(e.screen).is_some() => Ok(e.clone()),
        _ => find_entry(graph),
    }
}

/// Dismissal labels in the order a harness tries them on a live launch overlay: declining
/// an offer before accepting it, skipping onboarding before paging through it.
const DISMISS_ORDER: &[&str] = &[
    "no thanks",
    "not now",
    "maybe later",
    "later",
    "skip",
    "close",
    "dismiss",
    "got it",
    "allow",
    "continue",
    "get started",
    "next",
    "done",
    "ok",
    "okay",
    "跳过",
    "知道了",
    "我知道了",
    "以后再说",
];

/// The clickable node to touch to dismiss the launch overlay `screen` (see
/// [`launch_overlay_kind`]): the first whose label is one of `preferred` (the labels a
/// graph's record dismissed its overlays with), else the first in a fixed order of
/// dismissal words (`No thanks`, `Not now`, `Skip`, `Close`, `Got it`, `Allow`, ...).
/// `None` means: press BACK. Controls in the distraction region (an offer's call to
/// action) are never chosen.
pub fn dismissal_control(screen: &Screen, preferred: &[String]) -> Option<usize> {
    let map = HeuristicAnnotator.annotate(screen, (0, 0));
    let clickable: Vec<(usize, String)> = screen
        .nodes
        .iter()
        .enumerate()
        .filter(|(i, n)| n.flags.clickable && map.region(*i) != Region::Distraction)
        .map(|(i, _)| (i, clickable_label(screen, i)))
        .filter(|(_, l)| !l.is_empty())
        .collect();
    let wanted = preferred
        .iter()
        .map(|p| p.trim().to_lowercase())
        .chain(DISMISS_ORDER.iter().map(|w| (*w).to_string()));
    for w in wanted {
        if let Some((i, _)) = clickable.iter().find(|(_, l)| *l == w) {
            return Some(*i);
        }
    }
    None
}

/// The labels of the touches that dismissed `entry`'s overlays (for
/// [`dismissal_control`]'s `preferred`).
pub fn dismissal_labels(entry: &LaunchEntry) -> Vec<String> {
    entry
        .overlays
        .iter()
        .filter_map(|o| o.action.target().map(sage_graph::Target::label))
        .filter(|l| !l.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use std::fmt::Write as _;

    use super::*;

    fn screen(pkg: &str, texts: &[&str], buttons: &[&str], field: bool) -> Screen {
        let mut xml = format!(
            r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="{pkg}" resource-id="" bounds="[0,0][1080,1920]">"#
        );
        let mut top = 100;
        for t in texts {
            let _ = write!(
                xml,
                r#"<node class="android.widget.TextView" text="{t}" resource-id="" package="{pkg}" bounds="[0,{top}][1080,{}]"/>"#,
                top + 100
            );
            top += 150;
        }
        if field {
            let _ = write!(
                xml,
                r#"<node class="android.widget.EditText" text="" resource-id="{pkg}:id/email" clickable="true" package="{pkg}" bounds="[0,{top}][1080,{}]"/>"#,
                top + 100
            );
            top += 150;
        }
        for (i, b) in buttons.iter().enumerate() {
            let _ = write!(
                xml,
                r#"<node class="android.widget.Button" text="{b}" resource-id="{pkg}:id/b{i}" clickable="true" package="{pkg}" bounds="[0,{top}][1080,{}]"/>"#,
                top + 100
            );
            top += 150;
        }
        xml.push_str("</node></hierarchy>");
        Screen::parse(&xml, "<test>").unwrap()
    }

    #[test]
    fn overlays_are_told_apart_from_functional_screens() {
        let app = "com.example";
        let kind = |s: &Screen| launch_overlay_kind(s, app);
        let whats_new = screen(app, &["What's new"], &["Continue", "Not now"], false);
        assert_eq!(kind(&whats_new), Some(OverlayKind::WhatsNew));
        let onboarding = screen(app, &["Welcome"], &["Skip", "Next"], false);
        assert_eq!(kind(&onboarding), Some(OverlayKind::Onboarding));
        let splash = screen(app, &["Example"], &[], false);
        assert_eq!(kind(&splash), Some(OverlayKind::Splash));
        // One bare container (an imported graph's screen without controls) is no splash.
        let bare = Screen::parse(
            r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.example" bounds="[0,0][1080,1920]"/></hierarchy>"#,
            "<test>",
        )
        .unwrap();
        assert_eq!(kind(&bare), None);
        let perm = screen(
            "com.google.android.permissioncontroller",
            &["Allow Example to send you notifications?"],
            &["Allow", "Don\u{2019}t allow"],
            false,
        );
        assert_eq!(kind(&perm), Some(OverlayKind::Permission));
        // A sign-in form with a guest path is a function, dismissal words or not.
        let login = screen(app, &["Sign in"], &["Continue", "Skip"], true);
        assert_eq!(kind(&login), None);
        let home = screen(app, &["Home"], &["Search", "Library", "Next up"], false);
        assert_eq!(kind(&home), None);
        // A graph of several apps (no package of its own) has no foreign screens: the
        // dialog is judged by its controls alone (two dismissal words, no onboarding one).
        assert_eq!(launch_overlay_kind(&perm, ""), Some(OverlayKind::WhatsNew));
    }

    #[test]
    fn the_dismissal_prefers_recorded_labels_then_declining() {
        let s = screen(app_pkg(), &["What's new"], &["Continue", "Not now"], false);
        let label = |i: Option<usize>| i.map(|i| clickable_label(&s, i));
        assert_eq!(label(dismissal_control(&s, &[])), Some("not now".into()));
        assert_eq!(
            label(dismissal_control(&s, &["Continue".into()])),
            Some("continue".into())
        );
        let splash = screen(app_pkg(), &["Example"], &[], false);
        assert_eq!(dismissal_control(&splash, &[]), None, "BACK");
    }

    fn app_pkg() -> &'static str {
        "com.example"
    }
}
