//! The six drift operators T0..T5 and the mixture D_Pi.

use std::collections::HashSet;
use std::fmt::Write as _;
use std::hash::Hasher as _;
use std::sync::Arc;

use petgraph::graph::EdgeIndex;
use petgraph::visit::EdgeRef;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_graph::{Action, Region, ScreenId, UiGraph};
use sage_prior::{
    Describer, Prior, PriorStep, XmlDescriber, describe_step, is_dead_end, is_foreign,
    is_forward_edge, looks_like_ad,
};

use crate::error::{PerturbError, Result};
use crate::perturbed::{DriftOperator, PERTURBED_FORMAT_VERSION, PerturbedPrior};
use crate::rephrase::{Rephraser, RuleRephraser};
use crate::weights::Weights;

/// The slot of the per-prior random stream that picks the operator of the mixture
/// (operators themselves use slots k = 0..5).
pub const MIXTURE_SLOT: u8 = 6;

/// The random stream for (run seed, prior id, k): ChaCha8 seeded with XXH3-64 of
/// `prior_id`, a zero byte and `k`, keyed by the run seed. Outputs therefore depend only
/// on these three values, never on thread count or iteration order.
pub fn rng_for(run_seed: u64, prior_id: &str, k: u8) -> ChaCha8Rng {
    let mut h = twox_hash::XxHash3_64::with_seed(run_seed);
    h.write(prior_id.as_bytes());
    h.write(&[0, k]);
    ChaCha8Rng::seed_from_u64(h.finish())
}

/// Knobs of the operators.
#[derive(Clone, Debug, PartialEq)]
pub struct PerturbConfig {
    /// How hard the negatives of T3 and T5 are, from 0 to 1 (default 0.8): with this
    /// probability the donor is the topologically closest one (longest shared prefix:
    /// sibling branches and sibling endpoints), otherwise any eligible donor.
    pub hardness: f64,
    /// T2 deletes a contiguous run of 1 to `max_deleted` steps (default 2).
    pub max_deleted: usize,
    /// T4 inserts 1 to `max_inserted` foreign steps (default 2).
    pub max_inserted: usize,
    /// Longest suffix T3 walks along the graph when no prior can donate one (default 4).
    pub max_walk: usize,
}

impl Default for PerturbConfig {
    fn default() -> Self {
        PerturbConfig {
            hardness: 0.8,
            max_deleted: 2,
            max_inserted: 2,
            max_walk: 4,
        }
    }
}

impl PerturbConfig {
    fn validate(&self) -> Result<()> {
        let bad = |name, message: String| Err(PerturbError::Config { name, message });
        if !(0.0..=1.0).contains(&self.hardness) {
            return bad("hardness", format!("{} is outside 0..=1", self.hardness));
        }
        if self.max_deleted == 0 {
            return bad("max_deleted", "must be at least 1".into());
        }
        if self.max_inserted == 0 {
            return bad("max_inserted", "must be at least 1".into());
        }
        if self.max_walk == 0 {
            return bad("max_walk", "must be at least 1".into());
        }
        Ok(())
    }
}

/// A prefix tree of the priors' edge sequences: node = shared prefix.
#[derive(Debug, Default)]
struct Trie {
    /// (edge, child node), sorted by edge.
    children: Vec<Vec<(u32, u32)>>,
    /// Priors whose edge sequence passes through (or ends at) the node, ascending.
    below: Vec<Vec<u32>>,
    /// How many priors end exactly at the node.
    ends: Vec<u32>,
}

impl Trie {
    fn build(priors: &[Prior]) -> Self {
        let mut t = Trie {
            children: vec![Vec::new()],
            below: vec![Vec::new()],
            ends: vec![0],
        };
        for (i, p) in priors.iter().enumerate() {
            let mut node = 0usize;
            t.below[0].push(i as u32);
            for e in p.edges() {
                let next = match t.children[node].binary_search_by_key(&e, |c| c.0) {
                    Ok(pos) => t.children[node][pos].1 as usize,
                    Err(pos) => {
                        let id = t.children.len();
                        t.children.push(Vec::new());
                        t.below.push(Vec::new());
                        t.ends.push(0);
                        t.children[node].insert(pos, (e, id as u32));
                        id
                    }
                };
                node = next;
                t.below[node].push(i as u32);
            }
            t.ends[node] += 1;
        }
        t
    }

    /// Trie nodes along `edges`: the root, then one per matched edge.
    fn walk(&self, edges: impl Iterator<Item = u32>) -> Vec<usize> {
        let mut out = vec![0usize];
        let mut node = 0usize;
        for e in edges {
            match self.children[node].binary_search_by_key(&e, |c| c.0) {
                Ok(pos) => {
                    node = self.children[node][pos].1 as usize;
                    out.push(node);
                }
                Err(_) => break,
            }
        }
        out
    }
}

/// Applies the drift operators to priors of one graph.
///
/// Built once per graph from the graph and all its priors (the donor pool for T3 and
/// T5); every call is then a pure function of (prior, operator, run seed).
///
/// ```
/// # use sage_perturb::{DriftOperator, PerturbConfig, Perturber, Reliability};
/// # fn demo(graph: &sage_graph::UiGraph, priors: &[sage_prior::Prior]) -> sage_perturb::Result<()> {
/// let perturber = Perturber::new(graph, priors, PerturbConfig::default())?;
/// let p = perturber.apply(&priors[0], DriftOperator::SubPathDeletion, 42)?;
/// assert_eq!(p.label, Reliability::Partial);
/// # Ok(()) }
/// ```
pub struct Perturber<'a, R = RuleRephraser> {
    graph: &'a UiGraph,
    priors: &'a [Prior],
    /// `priors`, shared: every record of a prior of `priors` points at one copy of it as
    /// its source (and, under T0, as the perturbed prior too) instead of cloning it.
    shared: Vec<Arc<Prior>>,
    config: PerturbConfig,
    rephraser: R,
    /// Described step of every transition, by index.
    steps: Vec<Option<PriorStep>>,
    /// Forward transitions out of every screen (see `sage_prior::is_forward_edge`).
    forward: Vec<Vec<(u32, u32)>>,
    /// Transitions that model distractions: ads, overlays, permission dialogs.
    noise: Vec<u32>,
    trie: Trie,
}

impl<R> std::fmt::Debug for Perturber<'_, R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Perturber")
            .field("app", &self.graph.app)
            .field("priors", &self.priors.len())
            .field("noise_edges", &self.noise.len())
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// Labels of controls that dismiss or answer overlays and system dialogs.
const OVERLAY_LABELS: &[&str] = &[
    "allow",
    "deny",
    "don't allow",
    "close",
    "skip",
    "dismiss",
    "not now",
    "got it",
    "later",
    "no thanks",
    "允许",
    "拒绝",
    "关闭",
    "跳过",
    "知道了",
    "以后再说",
    "取消",
];

impl<'a> Perturber<'a, RuleRephraser> {
    /// A perturber over `graph` with donors from `priors`, the [`XmlDescriber`] for
    /// inserted and walked steps, and the [`RuleRephraser`].
    ///
    /// # Complexity
    /// O(V + E + total prior steps), plus describing each transition once and one copy of
    /// every prior (shared by all the records made from it).
    pub fn new(graph: &'a UiGraph, priors: &'a [Prior], config: PerturbConfig) -> Result<Self> {
        Self::with_parts(
            graph,
            priors,
            config,
            &XmlDescriber,
            RuleRephraser::default(),
        )
    }
}

impl<'a, R: Rephraser> Perturber<'a, R> {
    /// A perturber with an explicit describer (for steps taken from the graph) and
    /// rephraser (for T1).
    pub fn with_parts<D: Describer + ?Sized>(
        graph: &'a UiGraph,
        priors: &'a [Prior],
        config: PerturbConfig,
        describer: &D,
        rephraser: R,
    ) -> Result<Self> {
        config.validate()?;
        let g = graph.petgraph();
        let steps: Vec<Option<PriorStep>> = (0..g.edge_count() as u32)
            .map(|e| describe_step(graph, describer, e))
            .collect();
        let screens = g.node_count();
        let usable: Vec<bool> = (0..screens)
            .map(|i| {
                let id = ScreenId(i as u32);
                !is_dead_end(graph, id) && !is_foreign(graph, id)
            })
            .collect();
        let mut forward = vec![Vec::new(); screens];
        let mut noise = Vec::new();
        for e in g.edge_references() {
            let (src, dst) = (e.source().index(), e.target().index());
            let t = e.weight();
            let eid = e.id().index() as u32;
            if usable[dst] && is_forward_edge(graph, ScreenId(src as u32), ScreenId(dst as u32), t)
            {
                forward[src].push((eid, dst as u32));
            }
            let overlay = graph
                .screen(ScreenId(dst as u32))
                .is_some_and(|s| s.screen.roots.len() > 1);
            let label = t
                .action
                .target()
                .map(|t| t.label().to_lowercase())
                .unwrap_or_default();
            let is_noise = t.region == Some(Region::Distraction)
                || t.action.target().is_some_and(looks_like_ad)
                || is_foreign(graph, ScreenId(dst as u32))
                || overlay
                || OVERLAY_LABELS.contains(&label.as_str());
            if is_noise && !matches!(t.action, Action::Home) {
                noise.push(eid);
            }
        }
        Ok(Perturber {
            graph,
            priors,
            shared: priors.iter().cloned().map(Arc::new).collect(),
            config,
            rephraser,
            steps,
            forward,
            noise,
            trie: Trie::build(priors),
        })
    }

    /// The graph.
    pub fn graph(&self) -> &UiGraph {
        self.graph
    }

    /// The donor pool.
    pub fn priors(&self) -> &[Prior] {
        self.priors
    }

    /// The settings.
    pub fn config(&self) -> &PerturbConfig {
        &self.config
    }

    /// Number of transitions that model distractions (T4's preferred source).
    pub fn noise_edge_count(&self) -> usize {
        self.noise.len()
    }

    fn not_applicable(op: DriftOperator, prior: &Prior, reason: impl Into<String>) -> PerturbError {
        PerturbError::NotApplicable {
            operator: op,
            prior: prior.id.clone(),
            reason: reason.into(),
        }
    }

    /// The shared copy of `prior` when it is one of the perturber's priors (the same
    /// object, not an equal one), else a new one.
    fn shared_source(&self, prior: &Prior) -> Arc<Prior> {
        let range = self.priors.as_ptr_range();
        let at = std::ptr::from_ref(prior);
        if range.contains(&at) {
            // In range of the slice, so a whole element of it: the offset is its index.
            let i = (at as usize - range.start as usize) / std::mem::size_of::<Prior>();
            if let Some(p) = self.shared.get(i) {
                return Arc::clone(p);
            }
        }
        Arc::new(prior.clone())
    }

    fn record(
        &self,
        source: &Prior,
        op: DriftOperator,
        run_seed: u64,
        prior: Option<Prior>,
        trusted: Vec<usize>,
        donor: Option<String>,
    ) -> PerturbedPrior {
        let shared = self.shared_source(source);
        PerturbedPrior {
            format_version: PERTURBED_FORMAT_VERSION,
            id: format!("{}/t{}", source.id, op.k()),
            k: op.k(),
            operator: op,
            label: op.label(),
            trusted,
            // `None`: the source itself (T0).
            prior: prior.map_or_else(|| Arc::clone(&shared), Arc::new),
            source: shared,
            donor,
            seed: run_seed,
        }
    }

    fn with_steps(source: &Prior, goal: String, steps: Vec<PriorStep>) -> Prior {
        Prior::new(
            source.id.clone(),
            goal,
            steps,
            source.app.clone(),
            source.graph.clone(),
        )
    }

    /// Applies T_k to `prior` with the random stream [`rng_for`]`(run_seed, prior.id, k)`.
    ///
    /// - T0 identity: the prior unchanged; all steps trusted; FOLLOW.
    /// - T1 rephrase: goal and step texts reworded by the rephraser, same edges; FOLLOW.
    /// - T2 sub-path deletion: a contiguous run of 1..=`max_deleted` steps before the
    ///   last one removed; the kept steps trusted; PARTIAL. Needs 2 or more steps.
    /// - T3 suffix branch replacement: the first c >= 1 steps kept (trusted), then the
    ///   branch of a donor prior sharing exactly that prefix, else a walk along real
    ///   forward edges that leaves the original path at step c; PARTIAL.
    /// - T4 irrelevant insertion: 1..=`max_inserted` steps of transitions outside the
    ///   prior (distractions first: ads, overlays, dialogs) inserted; the original steps
    ///   trusted; PARTIAL.
    /// - T5 other goal: a donor prior with another endpoint and another goal that leads
    ///   elsewhere (its path leaves the original one, neither is a prefix of the other,
    ///   and neither passes through the other's endpoint: a truncated or extended copy of
    ///   the original would be a correct prior, not a misleading one), the closest one
    ///   (longest shared prefix) with probability `hardness`; nothing trusted; IGNORE.
    ///
    /// # Complexity
    /// O(prior length + donors scanned); T5 with no close donor may scan the pool once.
    pub fn apply(&self, prior: &Prior, op: DriftOperator, run_seed: u64) -> Result<PerturbedPrior> {
        let mut rng = rng_for(run_seed, &prior.id, op.k());
        let n = prior.steps.len();
        if n == 0 {
            return Err(Self::not_applicable(op, prior, "the prior has no steps"));
        }
        match op {
            DriftOperator::Identity => {
                Ok(self.record(prior, op, run_seed, None, (0..n).collect(), None))
            }
            DriftOperator::Rephrase => {
                let goal = self.rephraser.rephrase(&prior.goal, &mut rng);
                let steps = prior
                    .steps
                    .iter()
                    .map(|s| PriorStep {
                        edge: s.edge,
                        from: s.from,
                        to: s.to,
                        action: s.action.clone(),
                        pre: self.rephraser.rephrase(&s.pre, &mut rng),
                        act: self.rephraser.rephrase(&s.act, &mut rng),
                        post: self.rephraser.rephrase(&s.post, &mut rng),
                        overlays: s.overlays.clone(),
                    })
                    .collect();
                let p = Self::with_steps(prior, goal, steps);
                Ok(self.record(prior, op, run_seed, Some(p), (0..n).collect(), None))
            }
            DriftOperator::SubPathDeletion => {
                if n < 2 {
                    return Err(Self::not_applicable(
                        op,
                        prior,
                        "a one-step prior has no intermediate step",
                    ));
                }
                let d = rng.random_range(1..=self.config.max_deleted.min(n - 1));
                let start = rng.random_range(0..=n - 1 - d);
                let steps: Vec<PriorStep> = prior
                    .steps
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i < start || *i >= start + d)
                    .map(|(_, s)| s.clone())
                    .collect();
                let kept = steps.len();
                let p = Self::with_steps(prior, prior.goal.clone(), steps);
                Ok(self.record(prior, op, run_seed, Some(p), (0..kept).collect(), None))
            }
            DriftOperator::SuffixBranchReplacement => self.suffix_branch(prior, run_seed, &mut rng),
            DriftOperator::IrrelevantInsertion => self.insertion(prior, run_seed, &mut rng),
            DriftOperator::OtherGoal => self.other_goal(prior, run_seed, &mut rng),
        }
    }

    /// Picks the cut among `cuts` (ascending): the deepest with probability `hardness`.
    fn pick_cut(&self, cuts: &[usize], rng: &mut ChaCha8Rng) -> usize {
        if rng.random_bool(self.config.hardness) {
            cuts[cuts.len() - 1]
        } else {
            cuts[rng.random_range(0..cuts.len())]
        }
    }

    fn suffix_branch(
        &self,
        prior: &Prior,
        run_seed: u64,
        rng: &mut ChaCha8Rng,
    ) -> Result<PerturbedPrior> {
        let op = DriftOperator::SuffixBranchReplacement;
        let n = prior.steps.len();
        let nodes = self.trie.walk(prior.edges());
        // Donor priors share exactly c steps with `prior` and then take another edge
        // (for a one-step prior, c = 1: they continue past its endpoint). They are the
        // priors below the trie node of the prefix, minus those that follow `prior`'s
        // next edge; counted from subtree sizes, without collecting them.
        let excluded = |c: usize| prior.steps.get(c).map(|s| s.edge);
        let count_at = |c: usize| -> usize {
            let Some(&node) = nodes.get(c) else { return 0 };
            // Everything below the node's children, minus the excluded child's subtree.
            let below_children = self.trie.below[node].len() - self.trie.ends[node] as usize;
            let via_excluded = excluded(c).map_or(0, |e| {
                self.trie.children[node]
                    .binary_search_by_key(&e, |c| c.0)
                    .map_or(0, |pos| {
                        self.trie.below[self.trie.children[node][pos].1 as usize].len()
                    })
            });
            below_children - via_excluded
        };
        let nth_at = |c: usize, mut r: usize| -> Option<u32> {
            let node = *nodes.get(c)?;
            for (e, child) in &self.trie.children[node] {
                if Some(*e) == excluded(c) {
                    continue;
                }
                let list = &self.trie.below[*child as usize];
                if r < list.len() {
                    return Some(list[r]);
                }
                r -= list.len();
            }
            None
        };
        let cut_range: Vec<usize> = if n >= 2 { (1..n).collect() } else { vec![1] };
        let donor_cuts: Vec<usize> = cut_range
            .iter()
            .copied()
            .filter(|c| count_at(*c) > 0)
            .collect();
        if !donor_cuts.is_empty() {
            let c = self.pick_cut(&donor_cuts, rng);
            let pick = rng.random_range(0..count_at(c));
            let Some(donor) = nth_at(c, pick) else {
                return Err(Self::not_applicable(op, prior, "donor index out of range"));
            };
            let q = &self.priors[donor as usize];
            let mut steps: Vec<PriorStep> = prior.steps[..c].to_vec();
            steps.extend(q.steps[c..].iter().cloned());
            let p = Self::with_steps(prior, prior.goal.clone(), steps);
            return Ok(self.record(
                prior,
                op,
                run_seed,
                Some(p),
                (0..c).collect(),
                Some(q.id.clone()),
            ));
        }
        // No donor prior: walk real forward edges away from the original path.
        let branches_at = |c: usize| -> Vec<(u32, u32)> {
            let here = prior.path.get(c).copied().unwrap_or(ScreenId(u32::MAX));
            let next = prior.steps.get(c).map(|s| s.edge);
            let on_prefix: HashSet<ScreenId> = prior.path[..=c.min(prior.path.len() - 1)]
                .iter()
                .copied()
                .collect();
            self.forward
                .get(here.0 as usize)
                .map(|v| {
                    v.iter()
                        .copied()
                        .filter(|(e, to)| {
                            Some(*e) != next
                                && !on_prefix.contains(&ScreenId(*to))
                                && self.steps[*e as usize].is_some()
                        })
                        .collect()
                })
                .unwrap_or_default()
        };
        let walk_cuts: Vec<usize> = cut_range
            .iter()
            .copied()
            .filter(|c| !branches_at(*c).is_empty())
            .collect();
        if walk_cuts.is_empty() {
            return Err(Self::not_applicable(
                op,
                prior,
                "no other branch leaves the path at any step",
            ));
        }
        let c = self.pick_cut(&walk_cuts, rng);
        let branches = branches_at(c);
        let (mut e, mut at) = branches[rng.random_range(0..branches.len())];
        let mut visited: HashSet<ScreenId> = prior.path[..=c].iter().copied().collect();
        let mut steps: Vec<PriorStep> = prior.steps[..c].to_vec();
        let mut walked = Vec::new();
        let extra = rng.random_range(0..self.config.max_walk);
        loop {
            if let Some(s) = &self.steps[e as usize] {
                steps.push(s.clone());
            }
            walked.push(e.to_string());
            visited.insert(ScreenId(at));
            if walked.len() > extra {
                break;
            }
            let next: Vec<(u32, u32)> = self.forward[at as usize]
                .iter()
                .copied()
                .filter(|(e, to)| {
                    !visited.contains(&ScreenId(*to)) && self.steps[*e as usize].is_some()
                })
                .collect();
            if next.is_empty() {
                break;
            }
            (e, at) = next[rng.random_range(0..next.len())];
        }
        let donor = format!("walk:{}", walked.join(","));
        let p = Self::with_steps(prior, prior.goal.clone(), steps);
        Ok(self.record(prior, op, run_seed, Some(p), (0..c).collect(), Some(donor)))
    }

    fn insertion(
        &self,
        prior: &Prior,
        run_seed: u64,
        rng: &mut ChaCha8Rng,
    ) -> Result<PerturbedPrior> {
        let op = DriftOperator::IrrelevantInsertion;
        // Priors are short: a linear scan beats hashing.
        let own: Vec<u32> = prior.edges().collect();
        let total = self.steps.len() as u32;
        let m = rng.random_range(1..=self.config.max_inserted);
        let mut foreign: Vec<u32> = Vec::with_capacity(m);
        let usable =
            |e: u32| !own.contains(&e) && self.steps.get(e as usize).is_some_and(Option::is_some);
        let has_noise = self.noise.iter().any(|e| usable(*e));
        for _ in 0..m {
            // Distractions first, any other transition otherwise: a few random picks,
            // then a scan.
            let pool: &[u32] = if has_noise { &self.noise } else { &[] };
            let mut pick = None;
            for _ in 0..16 {
                let e = if has_noise {
                    pool[rng.random_range(0..pool.len())]
                } else {
                    rng.random_range(0..total.max(1))
                };
                if usable(e) {
                    pick = Some(e);
                    break;
                }
            }
            if pick.is_none() {
                let rest: Vec<u32> = if has_noise {
                    pool.iter().copied().filter(|e| usable(*e)).collect()
                } else {
                    (0..total).filter(|e| usable(*e)).collect()
                };
                pick = (!rest.is_empty()).then(|| rest[rng.random_range(0..rest.len())]);
            }
            match pick {
                Some(e) => foreign.push(e),
                None => {
                    return Err(Self::not_applicable(
                        op,
                        prior,
                        "the graph has no transition outside the prior",
                    ));
                }
            }
        }
        // Insert each foreign step at a random position of the growing sequence.
        let mut seq: Vec<Option<u32>> = prior.steps.iter().map(|_| None).collect(); // None = original
        for e in foreign {
            let pos = rng.random_range(0..=seq.len());
            seq.insert(pos, Some(e));
        }
        let mut steps = Vec::with_capacity(seq.len());
        let mut trusted = Vec::with_capacity(prior.steps.len());
        let mut orig = prior.steps.iter();
        let mut donors = String::from("edges:");
        for (i, slot) in seq.iter().enumerate() {
            match slot {
                None => {
                    if let Some(s) = orig.next() {
                        steps.push(s.clone());
                        trusted.push(i);
                    }
                }
                Some(e) => {
                    if let Some(s) = &self.steps[*e as usize] {
                        steps.push(s.clone());
                        if donors.len() > "edges:".len() {
                            donors.push(',');
                        }
                        let _ = write!(donors, "{e}");
                    }
                }
            }
        }
        let p = Self::with_steps(prior, prior.goal.clone(), steps);
        Ok(self.record(prior, op, run_seed, Some(p), trusted, Some(donors)))
    }

    fn other_goal(
        &self,
        prior: &Prior,
        run_seed: u64,
        rng: &mut ChaCha8Rng,
    ) -> Result<PerturbedPrior> {
        let op = DriftOperator::OtherGoal;
        let end = prior.endpoint();
        let valid = |q: u32| {
            let q = &self.priors[q as usize];
            q.endpoint() != end
                && q.goal != prior.goal
                && !q.steps.is_empty()
                && leads_elsewhere(prior, q)
        };
        let mut chosen: Option<u32> = None;
        if rng.random_bool(self.config.hardness) {
            // The closest donors: the deepest shared prefix with another endpoint.
            let nodes = self.trie.walk(prior.edges());
            for &node in nodes.iter().skip(1).rev() {
                let list = &self.trie.below[node];
                // Most candidates are valid: try a few random picks before a scan.
                for _ in 0..8 {
                    let q = list[rng.random_range(0..list.len())];
                    if valid(q) {
                        chosen = Some(q);
                        break;
                    }
                }
                if chosen.is_some() {
                    break;
                }
                let cands: Vec<u32> = list.iter().copied().filter(|q| valid(*q)).collect();
                if !cands.is_empty() {
                    chosen = Some(cands[rng.random_range(0..cands.len())]);
                    break;
                }
            }
        }
        if chosen.is_none() && !self.priors.is_empty() {
            for _ in 0..32 {
                let q = rng.random_range(0..self.priors.len()) as u32;
                if valid(q) {
                    chosen = Some(q);
                    break;
                }
            }
            if chosen.is_none() {
                let cands: Vec<u32> = (0..self.priors.len() as u32)
                    .filter(|q| valid(*q))
                    .collect();
                if !cands.is_empty() {
                    chosen = Some(cands[rng.random_range(0..cands.len())]);
                }
            }
        }
        let Some(q) = chosen else {
            return Err(Self::not_applicable(
                op,
                prior,
                "no prior of the graph ends at another endpoint with another goal",
            ));
        };
        let q = &self.priors[q as usize];
        let mut p = q.clone();
        p.id.clone_from(&prior.id);
        Ok(self.record(prior, op, run_seed, Some(p), Vec::new(), Some(q.id.clone())))
    }

    /// All six operators applied to `prior` (index = k); inapplicable ones are `Err`.
    pub fn apply_all(&self, prior: &Prior, run_seed: u64) -> Vec<Result<PerturbedPrior>> {
        DriftOperator::ALL
            .iter()
            .map(|op| self.apply(prior, *op, run_seed))
            .collect()
    }

    /// One draw from the mixture D_Pi = sum_k w_k · delta(T_k(pi*)): the operator is
    /// drawn with probability proportional to `weights` from the stream
    /// [`rng_for`]`(run_seed, prior.id, MIXTURE_SLOT)`, then applied. An operator that
    /// does not apply to this prior is dropped and the draw repeated among the rest
    /// (T0 always applies).
    pub fn sample(
        &self,
        prior: &Prior,
        run_seed: u64,
        weights: &Weights,
    ) -> Result<PerturbedPrior> {
        let mut rng = rng_for(run_seed, &prior.id, MIXTURE_SLOT);
        let mut w = *weights.as_array();
        loop {
            let total: f64 = w.iter().sum();
            if total <= 0.0 {
                return Err(PerturbError::NotApplicable {
                    operator: DriftOperator::Identity,
                    prior: prior.id.clone(),
                    reason: "no operator with a positive weight applies".into(),
                });
            }
            let mut u = rng.random::<f64>() * total;
            let mut k = 5;
            for (i, wi) in w.iter().enumerate() {
                if *wi > 0.0 && u < *wi {
                    k = i;
                    break;
                }
                u -= wi;
            }
            // Guard against rounding leaving u just past the last positive weight.
            while w[k] <= 0.0 && k > 0 {
                k -= 1;
            }
            let op = DriftOperator::ALL[k];
            match self.apply(prior, op, run_seed) {
                Err(PerturbError::NotApplicable { .. }) => w[k] = 0.0,
                other => return other,
            }
        }
    }

    /// Whether `edge` is a transition of the graph with these endpoints (for checks).
    pub fn is_edge(&self, edge: u32, from: ScreenId, to: ScreenId) -> bool {
        self.graph
            .petgraph()
            .edge_endpoints(EdgeIndex::new(edge as usize))
            .is_some_and(|(a, b)| a.index() as u32 == from.0 && b.index() as u32 == to.0)
    }
}

/// Whether following `donor` leads away from `prior`'s goal: their edge sequences
/// diverge (neither is a prefix of the other) and neither path visits the other's
/// endpoint. An ancestor path (a prefix of the original) or a descendant one (the
/// original plus more steps) is right for every step it shares with the original, so
/// T5 must not draw it: its IGNORE label would be false.
fn leads_elsewhere(prior: &Prior, donor: &Prior) -> bool {
    let diverge = prior.edges().zip(donor.edges()).any(|(a, b)| a != b);
    let (Some(end), Some(donor_end)) = (prior.endpoint(), donor.endpoint()) else {
        return false;
    };
    diverge && !prior.path.contains(&donor_end) && !donor.path.contains(&end)
}
