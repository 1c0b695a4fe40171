//! Path enumeration from the entry screen to functional endpoints, and prior building.

use std::collections::{HashMap, VecDeque};

use petgraph::graph::EdgeIndex;
use petgraph::visit::EdgeRef;
use sage_graph::{
    Action, LaunchEntry, LaunchOverlay, Region, ScreenId, Target, Transition, UiGraph,
};

use crate::describe::{Describer, StepText};
use crate::error::{PriorError, Result};
use crate::prior::{Prior, PriorStep};

/// Bounds of the path enumeration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnumerateConfig {
    /// Longest path, in steps (default 8: deeper tasks are rare in mobile apps and the
    /// number of paths grows with the branching factor to this power).
    pub max_len: usize,
    /// Most distinct paths kept per endpoint (default 3): enough for T3/T5 donors that
    /// share a prefix, few enough that one hub does not dominate the priors.
    pub paths_per_endpoint: usize,
    /// Most paths in total (default 200,000): a hard stop on pathological graphs.
    pub max_paths: usize,
}

impl Default for EnumerateConfig {
    fn default() -> Self {
        EnumerateConfig {
            max_len: 8,
            paths_per_endpoint: 3,
            max_paths: 200_000,
        }
    }
}

impl EnumerateConfig {
    fn validate(&self) -> Result<()> {
        if self.max_len == 0 || self.max_len > 64 {
            return Err(PriorError::Config {
                name: "max_len",
                message: format!("{} is outside 1..=64", self.max_len),
            });
        }
        if self.paths_per_endpoint == 0 {
            return Err(PriorError::Config {
                name: "paths_per_endpoint",
                message: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// A path of the graph: the transitions taken and the screens visited.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct GraphPath {
    /// Transition indices (positions in [`UiGraph::transitions`]), in order.
    pub edges: Vec<u32>,
    /// Screens visited: the start, then where each step ends (`edges.len() + 1` ids):
    /// the edge's target, or the screen behind the overlays it passed through.
    pub screens: Vec<ScreenId>,
    /// Per edge, the overlays the step passed through ([`sage_explore::pass_overlays`]);
    /// empty for a step that lands where its edge does.
    pub overlays: Vec<Vec<LaunchOverlay>>,
}

impl GraphPath {
    /// The last screen.
    pub fn endpoint(&self) -> Option<ScreenId> {
        self.screens.last().copied()
    }
}

/// Texts that mark a crash, an ANR or an error page: such screens are dead ends.
const ERROR_MARKERS: &[&str] = &[
    "has stopped",
    "keeps stopping",
    "isn't responding",
    "is not responding",
    "unfortunately,",
    "no internet connection",
    "something went wrong",
    "已停止运行",
    "无响应",
    "网络连接失败",
];

/// Words in a control's id, text or description that mark an ad or a promo.
const AD_MARKERS: &[&str] = &["sponsored", "promo", "advert", "广告", "推广"];

/// Whether a control looks like an ad (by its id, text or description): `ad`, `ads`,
/// `banner_ad`, `sponsored`, `广告`...
pub fn looks_like_ad(t: &Target) -> bool {
    let rid = t
        .resource_id
        .rsplit('/')
        .next()
        .unwrap_or("")
        .to_ascii_lowercase();
    let words = rid
        .split(['_', '-', '.'])
        .any(|w| matches!(w, "ad" | "ads" | "adview" | "admob"));
    let hay = format!("{} {} {}", rid, t.text, t.content_desc).to_lowercase();
    words || AD_MARKERS.iter().any(|m| hay.contains(m))
}

/// Whether a screen is a dead end: it shows a crash, ANR or error message (or is not in
/// the graph). Paths never pass through or end at a dead end. A screen with no way
/// forward is not a dead end by itself: it is often the function a task ends at.
pub fn is_dead_end(graph: &UiGraph, id: ScreenId) -> bool {
    let Some(node) = graph.screen(id) else {
        return true;
    };
    if node.screen.nodes.is_empty() {
        return false; // imported graphs without XML (e.g. ColorBench): no evidence either way
    }
    node.screen.nodes.iter().any(|n| {
        let t = n.text.to_lowercase();
        !t.is_empty() && ERROR_MARKERS.iter().any(|m| t.contains(m))
    })
}

/// Whether a screen belongs to another app than the graph's (a browser or store opened
/// by an ad, a system dialog): a distraction, never on a prior's path.
pub fn is_foreign(graph: &UiGraph, id: ScreenId) -> bool {
    graph
        .screen(id)
        .is_some_and(|n| !graph.app.is_empty() && !n.package.is_empty() && n.package != graph.app)
}

/// Whether a screen is itself a distraction of the app: a promo overlay or an ad
/// interstitial, i.e. at least half of its clickable controls are in the
/// [`HeuristicAnnotator`](sage_explore::HeuristicAnnotator)'s distraction region (ad or
/// promo markers; [`sage_explore::is_promo_screen`]). Like a foreign screen, it is never
/// on a prior's path: it is not part of any task, and it shows up only now and then. One
/// banner among the functions of a screen does not make it one.
pub fn is_distraction_screen(graph: &UiGraph, id: ScreenId) -> bool {
    graph
        .screen(id)
        .is_some_and(|node| sage_explore::is_promo_screen(&node.screen))
}

/// Whether a transition may be a step of a prior: a forward action (not Back/Home, a
/// Launch only from the entry screen, [`UiGraph::entry_screen`]), not a self-loop, not on
/// a distraction control.
pub fn is_forward_edge(graph: &UiGraph, from: ScreenId, to: ScreenId, t: &Transition) -> bool {
    forward_from(graph.entry_screen(), from, to, t)
}

fn forward_from(entry: Option<ScreenId>, from: ScreenId, to: ScreenId, t: &Transition) -> bool {
    if from == to || t.region == Some(Region::Distraction) {
        return false;
    }
    match &t.action {
        Action::Back | Action::Home => false,
        Action::Launch { .. } => entry == Some(from),
        a => !a.target().is_some_and(looks_like_ad),
    }
}

/// The screen priors start from: the graph's entry screen, the app's first functional
/// screen after launch overlays are dismissed ([`sage_explore::entry_of`]: the one
/// recorded in the graph, else the rule applied now).
pub fn entry_screen(graph: &UiGraph) -> Result<ScreenId> {
    sage_explore::entry_of(graph)
        .map(|e| e.screen)
        .map_err(|e| match e {
            sage_explore::NoEntry::NoRoot => PriorError::NoRoot {
                app: graph.app.clone(),
            },
            other => PriorError::NoEntry {
                app: graph.app.clone(),
                reason: other.to_string(),
            },
        })
}

/// Enumerates paths from the graph's entry screen ([`entry_screen`]: the first
/// functional screen after launch overlays) to its functional endpoints.
///
/// Strategy: a breadth-first search over path *prefixes* (a prefix tree with parent
/// links), where every screen may be the end of at most `paths_per_endpoint` popped
/// prefixes (the k-shortest-paths label-setting scheme). Because the search is
/// breadth-first, the prefixes kept for a screen are its shortest ones. Each prefix
/// extends along forward edges ([`is_forward_edge`]) to screens not already on it (no
/// cycles) and not reachable in one step from an earlier screen of it (no detours: the
/// paths are chordless, so several paths to one endpoint are different routes, not one
/// route with a tour through the tabs on the way), never into a dead end
/// ([`is_dead_end`]), another app ([`is_foreign`]) or a promo overlay
/// ([`is_distraction_screen`]), and with at most one edge per target screen (parallel
/// edges would give the same screen sequence twice, so paths are deduplicated by
/// construction).
///
/// A popped prefix is emitted as a path when its last screen is a *functional endpoint*:
/// not the entry screen, reached by an edge that is not a pure navigation step
/// (`Region::Navigation`: tabs and drawers lead to hubs, not to functions) unless the
/// screen has nowhere further to go.
///
/// Paths come out shortest first, ties in edge-index order: deterministic.
///
/// # Complexity
/// Each screen is popped at most k = `paths_per_endpoint` times and each pop scans the
/// screen's out-edges and walks at most `max_len` parent links, so
/// O(k · (V + E) · max_len) time and O(k · E) memory.
pub fn enumerate_paths(graph: &UiGraph, config: &EnumerateConfig) -> Result<Vec<GraphPath>> {
    config.validate()?;
    let root = entry_screen(graph)?;
    let g = graph.petgraph();
    let n = g.node_count();
    if root.0 as usize >= n {
        return Err(PriorError::NoRoot {
            app: graph.app.clone(),
        });
    }
    let ForwardSteps { forward, through } = forward_steps(graph, root);
    // One-step reachability, for the no-detour rule.
    let direct: std::collections::HashSet<(u32, u32)> = forward
        .iter()
        .enumerate()
        .flat_map(|(a, list)| list.iter().map(move |(_, b)| (a as u32, *b)))
        .collect();

    struct Entry {
        screen: u32,
        edge: u32,
        parent: u32,
        len: u16,
    }
    const NONE: u32 = u32::MAX;
    let mut entries = vec![Entry {
        screen: root.0,
        edge: NONE,
        parent: NONE,
        len: 0,
    }];
    let mut pops = vec![0usize; n];
    let mut queue = VecDeque::from([0u32]);
    let mut out = Vec::new();
    let cap = config.paths_per_endpoint;
    while let Some(x) = queue.pop_front() {
        let (v, len, edge) = {
            let e = &entries[x as usize];
            (e.screen as usize, e.len as usize, e.edge)
        };
        if pops[v] >= cap {
            continue;
        }
        pops[v] += 1;
        if edge != NONE {
            let t = &g[EdgeIndex::new(edge as usize)];
            let navigation = t.region == Some(Region::Navigation);
            if !navigation || forward[v].is_empty() {
                let mut path = unwind(&entries, x, |e| (e.screen, e.edge, e.parent));
                path.overlays = path
                    .edges
                    .iter()
                    .map(|e| through.get(e).cloned().unwrap_or_default())
                    .collect();
                out.push(path);
                if out.len() >= config.max_paths {
                    break;
                }
            }
        }
        if len >= config.max_len {
            continue;
        }
        for &(eid, w) in &forward[v] {
            if pops[w as usize] >= cap {
                continue;
            }
            // No cycles: w must not be on the prefix already. No detours: no screen
            // before v may reach w in one step (that shorter route is a path of its own).
            let mut cur = x;
            let mut rejected = false;
            while cur != NONE {
                let e = &entries[cur as usize];
                if e.screen == w || (cur != x && direct.contains(&(e.screen, w))) {
                    rejected = true;
                    break;
                }
                cur = e.parent;
            }
            if rejected {
                continue;
            }
            entries.push(Entry {
                screen: w,
                edge: eid,
                parent: x,
                len: (len + 1) as u16,
            });
            queue.push_back((entries.len() - 1) as u32);
        }
    }
    Ok(out)
}

fn unwind<E>(entries: &[E], mut x: u32, get: impl Fn(&E) -> (u32, u32, u32)) -> GraphPath {
    let mut edges = Vec::new();
    let mut screens = Vec::new();
    loop {
        let (s, e, p) = get(&entries[x as usize]);
        screens.push(ScreenId(s));
        if e != u32::MAX {
            edges.push(e);
        }
        if p == u32::MAX {
            break;
        }
        x = p;
    }
    edges.reverse();
    screens.reverse();
    GraphPath {
        edges,
        screens,
        overlays: Vec::new(),
    }
}

/// The steps a prior may take, per screen: `(transition, screen the step ends on)`, in
/// transition order, at most one per target screen; and, for the steps that pass
/// through overlays, the overlays passed.
struct ForwardSteps {
    forward: Vec<Vec<(u32, u32)>>,
    through: HashMap<u32, Vec<LaunchOverlay>>,
}

/// The forward steps of `graph` for paths from `root` (see [`enumerate_paths`]).
///
/// A forward edge that lands on a screen a path may not visit because it is an overlay
/// (a promo, another app's screen, one of the launch overlays in front of the entry;
/// [`sage_explore::pass_overlays`]) is a step to the screen behind the overlay, through
/// its recorded dismissal, when that screen may be visited and is not the edge's source.
/// A direct edge to the same screen is preferred to one through an overlay.
fn forward_steps(graph: &UiGraph, root: ScreenId) -> ForwardSteps {
    let entry: Option<LaunchEntry> = sage_explore::entry_of(graph).ok();
    // The launch overlays in front of the entry are not part of any task either.
    let overlays: std::collections::HashSet<ScreenId> = entry
        .as_ref()
        .map(|e| e.overlays.iter().map(|o| o.screen).collect())
        .unwrap_or_default();
    let g = graph.petgraph();
    let n = g.node_count();
    let usable: Vec<bool> = (0..n)
        .map(|i| {
            let id = ScreenId(i as u32);
            !is_dead_end(graph, id)
                && !is_foreign(graph, id)
                && !is_distraction_screen(graph, id)
                && !overlays.contains(&id)
        })
        .collect();
    let mut passed: HashMap<u32, Option<(ScreenId, Vec<LaunchOverlay>)>> = HashMap::new();
    let mut through = HashMap::new();
    // (through an overlay, transition, target) per source screen.
    let mut forward: Vec<Vec<(bool, u32, u32)>> = vec![Vec::new(); n];
    for e in g.edge_references() {
        let (a, b) = (e.source().index(), e.target().index());
        let eid = e.id().index() as u32;
        if !forward_from(
            Some(root),
            ScreenId(a as u32),
            ScreenId(b as u32),
            e.weight(),
        ) {
            continue;
        }
        if usable[b] {
            forward[a].push((false, eid, b as u32));
            continue;
        }
        if is_dead_end(graph, ScreenId(b as u32)) {
            continue;
        }
        let pass = passed.entry(b as u32).or_insert_with(|| {
            sage_explore::pass_overlays(graph, entry.as_ref(), ScreenId(b as u32))
        });
        if let Some((behind, list)) = pass {
            let to = behind.0 as usize;
            if to != a && usable.get(to).copied().unwrap_or(false) {
                forward[a].push((true, eid, behind.0));
                through.insert(eid, list.clone());
            }
        }
    }
    let forward = forward
        .into_iter()
        .map(|mut list| {
            list.sort_unstable();
            let mut seen = std::collections::HashSet::new();
            list.retain(|(_, _, to)| seen.insert(*to));
            let mut list: Vec<(u32, u32)> = list.into_iter().map(|(_, e, to)| (e, to)).collect();
            list.sort_unstable();
            list
        })
        .collect();
    ForwardSteps { forward, through }
}

/// Settings of [`build_priors`].
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct BuildConfig {
    /// Bounds of the enumeration.
    pub enumerate: EnumerateConfig,
    /// The name recorded in each prior's `graph` field (a file name or an id).
    pub graph_name: String,
}

/// Describes every step of `edges` once per distinct edge, through `describer`.
pub struct StepCache<'a, D: Describer + ?Sized> {
    graph: &'a UiGraph,
    describer: &'a D,
    cache: HashMap<u32, PriorStep>,
}

impl<D: Describer + ?Sized> std::fmt::Debug for StepCache<'_, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepCache")
            .field("cached", &self.cache.len())
            .finish()
    }
}

impl<'a, D: Describer + ?Sized> StepCache<'a, D> {
    /// An empty cache over `graph`.
    pub fn new(graph: &'a UiGraph, describer: &'a D) -> Self {
        StepCache {
            graph,
            describer,
            cache: HashMap::new(),
        }
    }

    /// The described step of transition `edge`; `None` when the graph has no such edge.
    pub fn step(&mut self, edge: u32) -> Option<PriorStep> {
        if let Some(s) = self.cache.get(&edge) {
            return Some(s.clone());
        }
        let step = describe_step(self.graph, self.describer, edge)?;
        self.cache.insert(edge, step.clone());
        Some(step)
    }

    /// The described step of transition `edge` that ends on `to` after passing through
    /// `overlays` (a step of a [`GraphPath`]); `None` when the graph has no such edge.
    /// Cached by edge: within one set of paths an edge always ends on the same screen.
    pub fn path_step(
        &mut self,
        edge: u32,
        to: ScreenId,
        overlays: &[LaunchOverlay],
    ) -> Option<PriorStep> {
        if overlays.is_empty() {
            return self.step(edge);
        }
        if let Some(s) = self.cache.get(&edge).filter(|s| s.to == to) {
            return Some(s.clone());
        }
        let step = describe_step_through(self.graph, self.describer, edge, to, overlays)?;
        self.cache.insert(edge, step.clone());
        Some(step)
    }
}

/// The [`PriorStep`] of transition `edge`, described by `describer`; `None` when the
/// graph has no such edge.
pub fn describe_step<D: Describer + ?Sized>(
    graph: &UiGraph,
    describer: &D,
    edge: u32,
) -> Option<PriorStep> {
    let (_, b) = graph
        .petgraph()
        .edge_endpoints(EdgeIndex::new(edge as usize))?;
    describe_step_through(graph, describer, edge, ScreenId(b.index() as u32), &[])
}

/// The [`PriorStep`] of transition `edge` passing through `overlays` to `to` (the
/// mid-path overlay rule, [`sage_explore::pass_overlays`]): described as the step from
/// its source to `to`, the overlays recorded on it; `None` when the graph has no such
/// edge or `to` no such screen.
pub fn describe_step_through<D: Describer + ?Sized>(
    graph: &UiGraph,
    describer: &D,
    edge: u32,
    to: ScreenId,
    overlays: &[LaunchOverlay],
) -> Option<PriorStep> {
    let g = graph.petgraph();
    let idx = EdgeIndex::new(edge as usize);
    let (a, _) = g.edge_endpoints(idx)?;
    let t = g.edge_weight(idx)?;
    graph.screen(to)?;
    let from = ScreenId(a.index() as u32);
    let StepText { pre, act, post } = describer.describe_edge(graph, from, to, t);
    Some(PriorStep {
        edge,
        from,
        to,
        action: t.action.clone(),
        pre,
        act,
        post,
        overlays: overlays.to_vec(),
    })
}

/// Builds one [`Prior`] per enumerated path of `graph` (see [`enumerate_paths`]), with
/// step texts and goals from `describer`.
///
/// Ids are `{app}/s{endpoint}/{n}`, n counting the paths to that endpoint from 0.
///
/// # Complexity
/// The enumeration, plus one description per distinct edge and O(total steps) copies.
pub fn build_priors<D: Describer + ?Sized>(
    graph: &UiGraph,
    describer: &D,
    config: &BuildConfig,
) -> Result<Vec<Prior>> {
    let paths = enumerate_paths(graph, &config.enumerate)?;
    let mut cache = StepCache::new(graph, describer);
    let mut per_endpoint: HashMap<ScreenId, usize> = HashMap::new();
    let mut out = Vec::with_capacity(paths.len());
    for p in paths {
        let steps: Vec<PriorStep> = p
            .edges
            .iter()
            .enumerate()
            .filter_map(|(i, e)| {
                let to = *p.screens.get(i + 1)?;
                let through = p.overlays.get(i).map_or(&[][..], Vec::as_slice);
                cache.path_step(*e, to, through)
            })
            .collect();
        let Some(end) = p.endpoint() else { continue };
        let n = per_endpoint.entry(end).or_insert(0);
        let id = format!("{}/{}/{}", graph.app, end, *n);
        *n += 1;
        let goal = describer.goal(graph, &steps);
        out.push(Prior::new(
            id,
            goal,
            steps,
            graph.app.clone(),
            config.graph_name.clone(),
        ));
    }
    Ok(out)
}

/// Why [`enumerate_paths`] finds no path in `graph`, in words that say what the graph
/// lacks: no launch screen, no way past the launch overlays, one screen only, no forward
/// transition out of the entry screen (and what the recorded ones are instead), or no
/// functional endpoint among the screens forward transitions reach.
///
/// # Complexity
/// O(V + E) plus one overlay and distraction classification per screen.
pub fn why_no_priors(graph: &UiGraph) -> String {
    let entry = match entry_screen(graph) {
        Ok(e) => e,
        Err(e) => return e.to_string(),
    };
    if graph.screen_count() == 1 {
        return format!(
            "the graph has one screen ({entry}): no transition leads from it to a function"
        );
    }
    let out = graph.outgoing(entry);
    let steps = forward_steps(graph, entry);
    let forward = steps
        .forward
        .get(entry.0 as usize)
        .map_or(&[][..], Vec::as_slice);
    if forward.is_empty() {
        let mut kinds: Vec<String> = out
            .iter()
            .map(|(to, t)| {
                if *to == entry {
                    "a self-loop".to_string()
                } else if is_foreign(graph, *to) {
                    format!("{} into another app", t.action.kind())
                } else if t.region == Some(Region::Distraction)
                    || t.action.target().is_some_and(looks_like_ad)
                {
                    format!("{} on an ad or promo", t.action.kind())
                } else if is_distraction_screen(graph, *to) {
                    format!(
                        "{} into a promo overlay with no recorded dismissal past it",
                        t.action.kind()
                    )
                } else if is_dead_end(graph, *to) {
                    format!("{} into a crash or error page", t.action.kind())
                } else {
                    t.action.kind().to_string()
                }
            })
            .collect();
        kinds.sort();
        kinds.dedup();
        let was = if graph.root == Some(entry) {
            String::new()
        } else {
            format!(
                ", behind the launch overlays in front of {}",
                graph.root.map_or_else(String::new, |r| r.to_string())
            )
        };
        return if out.is_empty() {
            format!("the entry screen {entry}{was} has no recorded transition out of it")
        } else {
            format!(
                "the entry screen {entry}{was} has no forward transition (a touch, swipe or typing to \
                 another screen of the app): its {} recorded transitions are {}",
                out.len(),
                kinds.join(", ")
            )
        };
    }
    format!(
        "no screen that forward transitions reach from the entry screen {entry} is a \
         functional endpoint: every step found is a pure navigation step (a tab or drawer \
         item) to a hub with somewhere further to go, and those further steps were not \
         recorded"
    )
}
