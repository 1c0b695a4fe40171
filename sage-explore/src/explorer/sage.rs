//! The SAGE explorer: region budgets, candidate queues per frontier screen,
//! control-level dedup and recovery-aware backtracking.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use sage_graph::{Action, Region, ScreenId, UiGraph};
use serde::{Deserialize, Serialize};

use super::candidate::{Candidate, reaim, sage_candidates};
use super::region::RegionAnnotator;
use super::session::{Event, Here, Session};
use crate::device::Device;
use crate::error::{ExploreError, ExploreResult};

/// Per-region budgets: how many controls of one region instance of one screen are
/// tried. The method's constraint is `B_nav >= B_func >> B_homog >= B_distract`, with
/// `B_distract = 0` by default (ads are never tapped).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Budgets {
    /// B_nav: tabs, drawers, toolbars.
    pub navigation: u32,
    /// B_func: the app's functions.
    pub functional: u32,
    /// B_homog: items of one list (they open the same template); about two tries.
    pub homogeneous: u32,
    /// B_distract: ads and promos.
    pub distraction: u32,
}

impl Default for Budgets {
    fn default() -> Self {
        Budgets {
            navigation: 40,
            functional: 30,
            homogeneous: 2,
            distraction: 0,
        }
    }
}

impl Budgets {
    /// Checks `B_nav >= B_func >= B_homog >= B_distract` and `B_func > B_homog`.
    pub fn validate(&self) -> ExploreResult<()> {
        if self.navigation >= self.functional
            && self.functional > self.homogeneous
            && self.homogeneous >= self.distraction
        {
            Ok(())
        } else {
            Err(ExploreError::Setting(format!(
                "region budgets must satisfy B_nav >= B_func > B_homog >= B_distract, got nav={} func={} homog={} distract={}",
                self.navigation, self.functional, self.homogeneous, self.distraction
            )))
        }
    }

    /// The budget of `region`.
    pub fn of(&self, region: Region) -> u32 {
        match region {
            Region::Navigation => self.navigation,
            Region::Functional => self.functional,
            Region::Homogeneous => self.homogeneous,
            Region::Distraction => self.distraction,
        }
    }
}

fn rank(region: Region) -> u8 {
    match region {
        Region::Navigation => 0,
        Region::Functional => 1,
        Region::Homogeneous => 2,
        Region::Distraction => 3,
    }
}

/// A candidate key without its place (`tap@1,2,3,4|sig` to `tap|sig`): what the
/// control is, wherever it is drawn.
fn kind_and_signature(key: &str) -> String {
    match (key.split_once('@'), key.split_once('|')) {
        (Some((kind, _)), Some((_, sig))) => format!("{kind}|{sig}"),
        _ => key.to_string(),
    }
}

fn group_key(c: &Candidate) -> String {
    format!("{:?}:{}", c.region, c.group)
}

/// The local exploration status of one screen: its candidate queue and the budget
/// spent per region instance.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Candidates in queue order (region priority, then document order).
    pub candidates: Vec<Candidate>,
    /// Tries per region group (`Region:group`).
    pub used: BTreeMap<String, u32>,
    /// Extra budget granted to a group (a "list" whose items open different screens).
    pub extra: BTreeMap<String, u32>,
    /// Where the tries of a homogeneous group landed.
    pub outcomes: BTreeMap<String, Vec<Option<ScreenId>>>,
}

/// Most times one candidate is performed when it keeps leaving the app. Twice: a
/// third try pays a replay to the screen for a control that left the app twice (more
/// tries measured worse under every fault at 10%: `sage explore faults`).
const MAX_ATTEMPTS: u8 = 2;

/// Most candidates kept per screen (a bound against endless feeds).
const MAX_CANDIDATES: usize = 256;

impl Frontier {
    fn merge(&mut self, fresh: Vec<Candidate>) {
        let known: BTreeSet<String> = self.candidates.iter().map(|c| c.key.clone()).collect();
        for c in fresh {
            if self.candidates.len() >= MAX_CANDIDATES {
                break;
            }
            if !known.contains(&c.key) {
                self.candidates.push(c);
            }
        }
        // Stable: keeps document order inside a region and order class.
        self.candidates.sort_by_key(|c| (rank(c.region), c.order));
    }

    fn allowed(&self, c: &Candidate, budgets: &Budgets) -> bool {
        let g = group_key(c);
        let used = self.used.get(&g).copied().unwrap_or(0);
        let extra = self.extra.get(&g).copied().unwrap_or(0);
        used < budgets.of(c.region) + extra
    }

    /// Index of the next candidate to try, if any is left within budget, among those
    /// `keep` accepts.
    fn next(
        &self,
        budgets: &Budgets,
        nav_tried: &BTreeSet<String>,
        keep: impl Fn(&Frontier, &Candidate) -> bool,
    ) -> Option<usize> {
        self.candidates.iter().position(|c| {
            !c.tried
                && self.allowed(c, budgets)
                && !(c.region == Region::Navigation && nav_tried.contains(&c.key))
                && keep(self, c)
        })
    }
}

/// The serialisable state of the SAGE explorer (part of a checkpoint).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SageState {
    /// Budgets in force.
    pub budgets: Budgets,
    /// Local status of every visited screen, by screen id (a plain number so that the
    /// map is a JSON object).
    pub frontiers: BTreeMap<u32, Frontier>,
    /// Navigation controls tried anywhere (tabs look the same on every screen).
    pub nav_tried: BTreeSet<String>,
    /// Screens below the current one, as the run walked down (return-to-parent order).
    pub stack: Vec<ScreenId>,
    /// Failed replays per edge (`from>to:signature`): unreliable edges are avoided.
    pub edge_failures: BTreeMap<String, u32>,
    /// The screen a BACK was tried on when nothing else was left (to avoid loops).
    pub back_tried: Option<ScreenId>,
    /// Whether the last move was a restart that found nothing to do.
    pub restarted_idle: bool,
    /// The rest of the path being replayed: (expected screen, action) pairs.
    #[serde(default)]
    pub route: Vec<(ScreenId, Action)>,
    /// Where the route continues from.
    #[serde(default)]
    pub route_from: Option<ScreenId>,
    /// Whether failed edges and tried tabs were already given a second chance since
    /// the last explored control (so that doing it again cannot loop).
    #[serde(default)]
    pub reopened: bool,
    /// Whether nothing is left to explore.
    pub exhausted: bool,
    /// What each control (by candidate key) did where it was tried, across screens:
    /// the evidence that orders the candidates of a screen by their likelihood of a
    /// new screen ([`Yield`]).
    #[serde(default)]
    pub control_outcomes: BTreeMap<String, ControlOutcome>,
    /// Whether no reachable screen had likely work when last planned: unlikely
    /// candidates are tried then, until a new screen is found.
    #[serde(default)]
    pub unlikely_phase: bool,
    /// The screen whose BACK did nothing (a dialog that swallows BACK): its own
    /// controls, even unlikely ones (Cancel, OK), are the way off it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub back_stuck: Option<ScreenId>,
}

/// What one control (a candidate key: kind, place and semantic signature) did on the
/// screens it was tried on.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlOutcome {
    /// Tries whose landing was the screen it was tried on (a toggle, a button with no
    /// visible effect), the screen below it (an up arrow, a dialog's Cancel), or outside
    /// the app (an ad, a share sheet of another app).
    #[serde(default)]
    pub dead: u32,
    /// The known screen it opened, while it opened the same one every time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opens: Option<ScreenId>,
    /// Tries that opened [`ControlOutcome::opens`] (0 once it opened different screens).
    #[serde(default)]
    pub same_opens: u32,
    /// Whether it opened different screens (then it is never deferred).
    #[serde(default)]
    pub varies: bool,
}

/// How likely a candidate is to open a screen new to the graph: the order of SAGE's
/// work across the whole frontier. Every screen's likely candidates are tried before any
/// screen's unlikely ones; the region budgets still decide how many of each region
/// are tried at all.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Yield {
    /// Plain taps never seen to do nothing, first items of lists.
    Likely,
    /// Toggles, text entry, long presses, scrolls; further items of a list whose items
    /// open one template; controls that did nothing, went back or left the app on
    /// another screen, or opened the same known screen from two screens.
    Unlikely,
}

/// The SAGE explorer (see the crate docs and docs/explorer.md).
pub struct SageExplorer {
    /// Checkpointable state.
    pub state: SageState,
    annotator: Box<dyn RegionAnnotator>,
    size: (u32, u32),
}

impl std::fmt::Debug for SageExplorer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SageExplorer")
            .field("frontiers", &self.state.frontiers.len())
            .field("budgets", &self.state.budgets)
            .finish_non_exhaustive()
    }
}

fn edge_key(from: ScreenId, to: ScreenId, a: &Action) -> String {
    format!("{}>{}:{}", from.0, to.0, a.signature())
}

impl SageExplorer {
    /// A fresh explorer with `budgets`, `annotator` and the device's screen size.
    pub fn new(
        budgets: Budgets,
        annotator: Box<dyn RegionAnnotator>,
        size: (u32, u32),
    ) -> ExploreResult<Self> {
        budgets.validate()?;
        Ok(SageExplorer {
            state: SageState {
                budgets,
                ..SageState::default()
            },
            annotator,
            size,
        })
    }

    /// An explorer continuing from a checkpointed state.
    pub fn resume(
        mut state: SageState,
        annotator: Box<dyn RegionAnnotator>,
        size: (u32, u32),
    ) -> Self {
        // The device restarts on resume: the walk-down stack no longer holds.
        state.stack.clear();
        state.route.clear();
        state.back_tried = None;
        SageExplorer {
            state,
            annotator,
            size,
        }
    }

    /// Builds or refreshes the candidate queue of the current screen from the current dump.
    fn refresh(&mut self, s: &Session, id: ScreenId) {
        let Some(screen) = s.current_screen() else {
            return;
        };
        let regions = self.annotator.annotate(screen, self.size);
        let fresh = sage_candidates(screen, &regions, self.size);
        self.state.frontiers.entry(id.0).or_default().merge(fresh);
    }

    fn has_work(&self, id: ScreenId, root: Option<ScreenId>, most: Yield) -> bool {
        match self.state.frontiers.get(&id.0) {
            // Seen in passing but never refreshed: worth a visit.
            None => true,
            Some(_) => self.next_candidate(id, root, most).is_some(),
        }
    }

    /// Whether any visited screen has likely work left.
    fn likely_work_anywhere(&self, root: Option<ScreenId>) -> bool {
        self.state.frontiers.keys().any(|k| {
            self.next_candidate(ScreenId(*k), root, Yield::Likely)
                .is_some()
        })
    }

    /// The next candidate of `id` whose yield is at most `most`.
    fn next_candidate(&self, id: ScreenId, root: Option<ScreenId>, most: Yield) -> Option<usize> {
        let f = self.state.frontiers.get(&id.0)?;
        f.next(&self.state.budgets, self.nav_tried_for(id, root), |f, c| {
            self.yield_of(f, c) <= most
        })
    }

    /// How likely `c` (a candidate of frontier `f`) is to open a new screen ([`Yield`]).
    fn yield_of(&self, f: &Frontier, c: &Candidate) -> Yield {
        // Checkable navigation items (a drawer's menu rows, tabs) select a section: they
        // are not toggles.
        let nav_item = c.region == Region::Navigation && matches!(c.action, Action::Tap { .. });
        if c.order >= 1 && !nav_item {
            return Yield::Unlikely;
        }
        if c.region == Region::Homogeneous {
            let g = group_key(c);
            if f.used.get(&g).copied().unwrap_or(0) >= 1 && !f.extra.contains_key(&g) {
                return Yield::Unlikely;
            }
        }
        if self
            .state
            .control_outcomes
            .get(&kind_and_signature(&c.key))
            .is_some_and(|o| o.dead > 0)
        {
            return Yield::Unlikely;
        }
        match self.state.control_outcomes.get(&c.key) {
            Some(o) if o.dead > 0 => Yield::Unlikely,
            Some(o) if !o.varies && o.same_opens >= 2 => Yield::Unlikely,
            _ => Yield::Likely,
        }
    }

    /// Records what the explored control `key`, tried on `id`, did: it landed on
    /// `landed` (`None`: outside the app), `below` being the screen under `id`.
    fn record_control(
        &mut self,
        key: &str,
        id: ScreenId,
        below: Option<ScreenId>,
        landed: Option<ScreenId>,
    ) {
        let dead = match landed {
            None => true,
            Some(to) => to == id || Some(to) == below,
        };
        if dead {
            // A control that did nothing is likely to do nothing wherever it sits (a
            // detail page's buttons move with the length of its title).
            self.state
                .control_outcomes
                .entry(kind_and_signature(key))
                .or_default()
                .dead += 1;
        }
        let o = self
            .state
            .control_outcomes
            .entry(key.to_string())
            .or_default();
        match landed {
            None => o.dead += 1,
            Some(to) if to == id || Some(to) == below => o.dead += 1,
            Some(to) => {
                if o.varies {
                    // Opened different screens: stays likely.
                } else if o.opens.is_none() || o.opens == Some(to) {
                    o.opens = Some(to);
                    o.same_opens += 1;
                } else {
                    o.varies = true;
                }
            }
        }
    }

    /// The navigation controls `id` skips because they were tried elsewhere: none on
    /// the root (the entry screen tries each of its own tabs, so that the graph holds the
    /// direct edges from the entry that priors and agents start with, not only a tour
    /// through the tabs in the order they were first met).
    fn nav_tried_for(&self, id: ScreenId, root: Option<ScreenId>) -> &BTreeSet<String> {
        static NONE: BTreeSet<String> = BTreeSet::new();
        if root == Some(id) {
            &NONE
        } else {
            &self.state.nav_tried
        }
    }

    /// Shortest path (by edge count) from `from` to the nearest screen with work,
    /// over executed non-BACK edges that have not failed twice.
    ///
    /// # Complexity
    /// O(V + E) breadth-first search.
    fn plan(
        &self,
        graph: &UiGraph,
        from: ScreenId,
        with_back: bool,
        most: Yield,
    ) -> Option<Vec<(ScreenId, Action)>> {
        let mut prev: BTreeMap<ScreenId, (ScreenId, Action)> = BTreeMap::new();
        let mut seen = BTreeSet::from([from]);
        let mut queue = VecDeque::from([from]);
        while let Some(u) = queue.pop_front() {
            if u != from && self.has_work(u, graph.root, most) {
                let mut path = Vec::new();
                let mut cur = u;
                while cur != from {
                    let (p, a) = prev.get(&cur)?.clone();
                    path.push((cur, a));
                    cur = p;
                }
                path.reverse();
                return Some(path);
            }
            for (v, t) in graph.outgoing(u) {
                let back = matches!(t.action, Action::Back);
                if (back && !with_back)
                    || matches!(t.action, Action::Home | Action::Launch { .. })
                    || !t.executed
                {
                    continue;
                }
                if self
                    .state
                    .edge_failures
                    .get(&edge_key(u, v, &t.action))
                    .copied()
                    .unwrap_or(0)
                    >= 2
                {
                    continue;
                }
                if seen.insert(v) {
                    prev.insert(v, (u, t.action.clone()));
                    queue.push_back(v);
                }
            }
        }
        None
    }

    /// Performs the next move (at least one step unless the budget is spent). Returns
    /// `false` when the run should stop: budget spent or nothing left to explore.
    pub fn step(&mut self, s: &mut Session, dev: &mut dyn Device) -> ExploreResult<bool> {
        if s.remaining() == 0 || self.state.exhausted {
            return Ok(false);
        }
        let Some(id) = s.here().screen() else {
            self.state.stack.clear();
            if matches!(s.here(), Here::Unknown) && s.current_screen().is_none() && s.steps() == 0 {
                // Start of a run: launch the app.
                return Ok(s.restart(dev, "start")?.is_some());
            }
            return Ok(s.recover(dev)?.is_some());
        };
        self.refresh(s, id);

        // 1. Try the next likely candidate of the current screen (any candidate once no
        // reachable screen has likely work).
        let most = if self.state.unlikely_phase {
            Yield::Unlikely
        } else {
            Yield::Likely
        };
        if let Some(ci) = self.next_candidate(id, s.graph.root, most) {
            return self.explore(s, dev, id, ci);
        }

        // 2. On the way to a screen with work: follow the replayed path.
        if !self.state.route.is_empty() && self.state.route_from == Some(id) {
            return self.follow(s, dev, id);
        }
        self.state.route.clear();

        // 3. Nothing likely left here: return to the parent.
        if !self.state.stack.is_empty() {
            return self.back_to_parent(s, dev);
        }

        // 4. Replay a path through the graph to the nearest screen with likely work, then
        // (once no screen has any) try this screen's unlikely candidates, then travel to
        // the nearest screen with unlikely work.
        // BACK edges depend on the back stack: use them only when nothing else leads on.
        if let Some(path) = self
            .plan(&s.graph, id, false, Yield::Likely)
            .or_else(|| self.plan(&s.graph, id, true, Yield::Likely))
        {
            self.state.route = path;
            return self.follow(s, dev, id);
        }
        // BACK did nothing here: leave by the screen's own controls (a dialog's Cancel)
        // rather than by a restart.
        if self.state.back_stuck == Some(id) {
            if let Some(ci) = self.next_candidate(id, s.graph.root, Yield::Unlikely) {
                return self.explore(s, dev, id, ci);
            }
        }
        // Likely work that no path reaches from here (a section entered by a tab switch,
        // a screen below a lost back stack): a restart is one step and the paths from
        // the root usually reach it; once only (a restart that found no path either
        // goes on with the unlikely work).
        if !self.state.restarted_idle && self.likely_work_anywhere(s.graph.root) {
            self.state.restarted_idle = true;
            return Ok(s
                .restart(dev, "no path to a screen with likely controls")?
                .is_some());
        }
        self.state.unlikely_phase = true;
        if let Some(ci) = self.next_candidate(id, s.graph.root, Yield::Unlikely) {
            return self.explore(s, dev, id, ci);
        }
        if let Some(path) = self
            .plan(&s.graph, id, false, Yield::Unlikely)
            .or_else(|| self.plan(&s.graph, id, true, Yield::Unlikely))
        {
            self.state.route = path;
            return self.follow(s, dev, id);
        }
        self.nothing_reachable(s, dev, id)
    }

    /// Tries candidate `ci` of the current screen `id`.
    fn explore(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        id: ScreenId,
        ci: usize,
    ) -> ExploreResult<bool> {
        {
            let f = self.state.frontiers.entry(id.0).or_default();
            let cand = f.candidates[ci].clone();
            f.candidates[ci].tried = true;
            f.candidates[ci].attempts = f.candidates[ci].attempts.saturating_add(1);
            *f.used.entry(group_key(&cand)).or_insert(0) += 1;
            if cand.region == Region::Navigation {
                self.state.nav_tried.insert(cand.key.clone());
            }
            let action = s
                .current_screen()
                .map_or_else(|| cand.action.clone(), |sc| reaim(sc, &cand.action));
            let Some(l) = s.act(dev, &action, Some(cand.region), "explore")? else {
                return Ok(false);
            };
            self.state.back_tried = None;
            self.state.restarted_idle = false;
            self.state.reopened = false;
            self.state.route.clear();
            if l.new {
                // New work may be likely again.
                self.state.unlikely_phase = false;
            }
            let landed = l.here.screen();
            if landed.is_none() {
                return self.recover_after_explore(s, dev, id, &cand);
            }
            if cand.region == Region::Homogeneous {
                self.record_outcome(id, &cand, landed);
            }
            let below = self.state.stack.last().copied();
            self.record_control(&cand.key, id, below, landed);
            match landed {
                Some(to) if to == id => {}
                // Up to a screen below us ("Navigate up", a dialog's OK): the stack
                // unwinds to it.
                Some(to) if self.state.stack.contains(&to) => {
                    let at = self.state.stack.iter().rposition(|x| *x == to).unwrap_or(0);
                    self.state.stack.truncate(at);
                }
                Some(_) | None => self.state.stack.push(id),
            }
            Ok(true)
        }
    }

    /// Returns to the screen below the current one with a BACK; a landing elsewhere is
    /// recorded as an unexpected BACK and clears the walk-down stack.
    fn back_to_parent(&mut self, s: &mut Session, dev: &mut dyn Device) -> ExploreResult<bool> {
        if let Some(parent) = self.state.stack.pop() {
            let before = s.here().screen();
            let Some(l) = s.act(dev, &Action::Back, None, "back")? else {
                return Ok(false);
            };
            if l.here.screen().is_some() && l.here.screen() == before {
                self.state.back_stuck = before;
            }
            let mut landed = l.here.clone();
            if landed.screen().is_none() {
                // A system dialog over the app after the BACK (an ANR), a crash, a dump
                // that kept failing. Dismissed without a BACK or a restart, the app is as
                // the BACK left it: the landing is the screen now shown.
                let stack = std::mem::take(&mut self.state.stack);
                if s.recover(dev)?.is_none() {
                    return Ok(false);
                }
                if s.last_recovery().app_untouched() {
                    self.state.stack = stack;
                    landed = s.here().clone();
                }
            }
            if landed.screen() != Some(parent) {
                s.state.stats.unexpected_backs += 1;
                s.log(Event::Unexpected {
                    expected: parent,
                    landed,
                });
                self.state.stack.clear();
            }
        }
        Ok(true)
    }

    /// No path to a screen with work: one BACK (an overlay, a wall), then a restart,
    /// then stop.
    fn nothing_reachable(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        id: ScreenId,
    ) -> ExploreResult<bool> {
        if self.state.back_tried != Some(id) {
            self.state.back_tried = Some(id);
            let Some(l) = s.act(dev, &Action::Back, None, "back")? else {
                return Ok(false);
            };
            if l.here.screen().is_none() {
                return Ok(s.recover(dev)?.is_some());
            }
            return Ok(true);
        }
        if self.state.restarted_idle && !self.state.reopened {
            self.state.reopened = true;
            // Edges avoided as unreliable may be the only way on, and a tab tried on one
            // screen may be the only way to a section from another: trust the edges
            // again and let every screen try its navigation controls, once.
            self.state.edge_failures.clear();
            self.state.nav_tried.clear();
            self.state.restarted_idle = false;
            self.state.back_tried = None;
            return Ok(true);
        }
        if self.state.restarted_idle {
            self.state.exhausted = true;
            s.log(Event::Exhausted);
            return Ok(false);
        }
        self.state.restarted_idle = true;
        Ok(s.restart(dev, "no path to a screen with untried controls")?
            .is_some())
    }

    /// Performs the next edge of the route; a landing elsewhere marks the edge as failed
    /// and drops the route (the next step plans again from where the device is).
    fn follow(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        id: ScreenId,
    ) -> ExploreResult<bool> {
        let (expected, edge) = self.state.route.remove(0);
        let action = s
            .current_screen()
            .map_or_else(|| edge.clone(), |sc| reaim(sc, &edge));
        s.state.stats.replays += 1;
        let Some(l) = s.act(dev, &action, None, "replay")? else {
            return Ok(false);
        };
        self.state.restarted_idle = false;
        match l.here.screen() {
            Some(to) if to == expected => {
                self.state.stack.push(id);
                self.state.route_from = Some(to);
            }
            Some(_) => {
                // An in-app landing elsewhere says the edge is unreliable.
                *self
                    .state
                    .edge_failures
                    .entry(edge_key(id, expected, &action))
                    .or_insert(0) += 1;
                s.log(Event::Unexpected {
                    expected,
                    landed: l.here.clone(),
                });
                self.state.stack.clear();
                self.state.route.clear();
            }
            None => {
                // A crash, a dialog or a dump that failed says nothing about the edge.
                // When the run gets back without a restart, on the screen the edge left
                // or on the one it leads to, the route (and the walk-down stack) still
                // hold: go on from there instead of planning anew.
                s.log(Event::Unexpected {
                    expected,
                    landed: l.here.clone(),
                });
                let rest = std::mem::take(&mut self.state.route);
                let mut stack = std::mem::take(&mut self.state.stack);
                let restarts = s.state.stats.restarts;
                if s.recover(dev)?.is_none() {
                    return Ok(false);
                }
                if s.state.stats.restarts == restarts {
                    match s.here().screen() {
                        Some(to) if to == expected => {
                            stack.push(id);
                            self.state.stack = stack;
                            self.state.route = rest;
                            self.state.route_from = Some(to);
                        }
                        Some(to) if to == id => {
                            self.state.stack = stack;
                            self.state.route =
                                std::iter::once((expected, edge)).chain(rest).collect();
                            self.state.route_from = Some(id);
                        }
                        _ => {}
                    }
                }
            }
        }
        Ok(true)
    }

    /// Recovers after an explored control `cand` of `id` left the app or lost the
    /// position (a crash, a system dialog, another app, a dump that kept failing), and
    /// settles what the control did:
    ///
    /// - back in the app without a BACK or a restart (a system dialog dismissed, a dump
    ///   taken again) on another screen: the app is as the control left it, so that
    ///   screen is the control's landing (the session records the transition) and the
    ///   walk-down stack holds as after an ordinary move;
    /// - back by a BACK from another app, nothing else: the control opens that app; it
    ///   was performed and is not tried again;
    /// - otherwise (a crash, a restart, back on `id` itself): the control may not have
    ///   been reached at all; it gets another chance, [`MAX_ATTEMPTS`] performs in all.
    ///
    /// Returns `false` when the budget is spent.
    fn recover_after_explore(
        &mut self,
        s: &mut Session,
        dev: &mut dyn Device,
        id: ScreenId,
        cand: &Candidate,
    ) -> ExploreResult<bool> {
        let mut stack = std::mem::take(&mut self.state.stack);
        if s.recover(dev)?.is_none() {
            return Ok(false);
        }
        let moves = s.last_recovery();
        let back_in = s.here().screen();
        let landed = back_in.filter(|to| *to != id && moves.app_untouched());
        let opens_another_app = moves.restarts == 0 && moves.dialog_taps == 0 && moves.backs > 0;
        if cand.region == Region::Homogeneous {
            self.record_outcome(id, cand, landed);
        }
        if opens_another_app {
            self.record_control(&cand.key, id, None, None);
        } else if let Some(to) = landed {
            let below = stack.last().copied();
            self.record_control(&cand.key, id, below, Some(to));
        }
        if landed.is_none() && !opens_another_app && cand.attempts < MAX_ATTEMPTS {
            let f = self.state.frontiers.entry(id.0).or_default();
            if let Some(c) = f.candidates.iter_mut().find(|c| c.key == cand.key) {
                c.tried = false;
            }
            if let Some(u) = f.used.get_mut(&group_key(cand)) {
                *u = u.saturating_sub(1);
            }
            if cand.region == Region::Navigation {
                self.state.nav_tried.remove(&cand.key);
            }
        }
        // Without a restart the app's back stack is what it was: keep the walk-down
        // stack, as after an ordinary move to where the device now is.
        if moves.restarts == 0 {
            match back_in {
                Some(to) if to == id => self.state.stack = stack,
                Some(to) => {
                    if let Some(at) = stack.iter().rposition(|x| *x == to) {
                        stack.truncate(at);
                    } else {
                        stack.push(id);
                    }
                    self.state.stack = stack;
                }
                None => {}
            }
        }
        Ok(true)
    }

    fn record_outcome(&mut self, id: ScreenId, cand: &Candidate, landed: Option<ScreenId>) {
        let budgets = self.state.budgets;
        let f = self.state.frontiers.entry(id.0).or_default();
        let g = group_key(cand);
        let outs = f.outcomes.entry(g.clone()).or_default();
        outs.push(landed);
        // "Homogeneous" items that open different screens are a menu, not a feed:
        // give the group the functional budget.
        if outs.len() as u32 == budgets.homogeneous.max(2) && !f.extra.contains_key(&g) {
            let distinct: BTreeSet<_> = outs.iter().flatten().filter(|x| **x != id).collect();
            if distinct.len() == outs.len() {
                f.extra
                    .insert(g, budgets.functional.saturating_sub(budgets.homogeneous));
            }
        }
    }
}
