//! Retrieval under rephrasing: how often a prior is found first by a reworded goal.

use sage_prior::{Prior, Retriever};

use crate::ops::rng_for;
use crate::perturbed::DriftOperator;
use crate::rephrase::Rephraser;

/// What [`measure_retrieval`] found, with three readings of "ranked first".
///
/// Several paths to one endpoint share its goal text, so a goal query cannot tell them
/// apart; the three figures differ only in how they treat that:
///
/// - **strict** ([`top1_exact`](Self::top1_exact)): the first hit is the very prior
///   the query was made from. A prior that shares its goal with a shorter path can
///   never pass, so this is a lower bound.
/// - **tie-aware** ([`top1_tied`](Self::top1_tied)): competition ranking, a prior
///   ranks first when no prior scores strictly higher. With the retriever's
///   `group_goals` (the default), priors with identical goal texts score identically.
/// - **goal-level** ([`top1_same_goal`](Self::top1_same_goal)): the first hit has the
///   prior's goal text (any of them achieves the task).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RetrievalReport {
    /// Queries asked (one per prior).
    pub queries: usize,
    /// Distinct goal texts among the priors: the strict figure can reach at most
    /// `goals / queries`, since only the first prior of a goal can be its first hit.
    pub goals: usize,
    /// Strict: queries whose first hit is the prior itself.
    pub top1_exact: usize,
    /// Tie-aware: queries for which no prior scores higher than the prior itself (and it
    /// scores above zero).
    pub top1_tied: usize,
    /// Goal-level: queries whose first hit has the prior's goal text.
    pub top1_same_goal: usize,
    /// Queries with a prior of the same goal among the top k.
    pub topk_same_goal: usize,
    /// The k of `topk_same_goal`.
    pub k: usize,
    /// Mean reciprocal rank of the first hit with the prior's goal (0 when absent from
    /// the top k).
    pub mrr: f64,
}

fn rate(n: usize, of: usize) -> f64 {
    if of == 0 { 0.0 } else { n as f64 / of as f64 }
}

impl RetrievalReport {
    /// Goal-level top-1 rate: `top1_same_goal / queries` (0 for no queries).
    pub fn top1_rate(&self) -> f64 {
        rate(self.top1_same_goal, self.queries)
    }

    /// Strict top-1 rate: `top1_exact / queries` (0 for no queries).
    pub fn top1_exact_rate(&self) -> f64 {
        rate(self.top1_exact, self.queries)
    }

    /// Tie-aware top-1 rate: `top1_tied / queries` (0 for no queries).
    pub fn top1_tied_rate(&self) -> f64 {
        rate(self.top1_tied, self.queries)
    }

    /// The most the strict rate can be: `goals / queries` (0 for no queries).
    pub fn strict_ceiling(&self) -> f64 {
        rate(self.goals, self.queries)
    }

    /// Top-k rate: `topk_same_goal / queries` (0 for no queries).
    pub fn topk_rate(&self) -> f64 {
        rate(self.topk_same_goal, self.queries)
    }

    /// Adds another report's counts (for several apps: pooled over queries).
    pub fn merge(&mut self, other: &RetrievalReport) {
        let q = (self.queries + other.queries) as f64;
        if q > 0.0 {
            self.mrr = (self.mrr * self.queries as f64 + other.mrr * other.queries as f64) / q;
        }
        self.queries += other.queries;
        self.goals += other.goals;
        self.top1_exact += other.top1_exact;
        self.top1_tied += other.top1_tied;
        self.top1_same_goal += other.top1_same_goal;
        self.topk_same_goal += other.topk_same_goal;
        self.k = self.k.max(other.k);
    }
}

/// Queries `retriever` (built over `priors`) with each prior's goal reworded by
/// `rephraser`, drawing from the same stream T1 uses for the goal
/// ([`rng_for`]`(run_seed, id, 1)`), and counts where the prior lands (see
/// [`RetrievalReport`] for the three readings of "first").
///
/// # Complexity
/// One rephrasing, one search and one scoring of all n priors per prior: O(n²) plus the
/// searches.
pub fn measure_retrieval<R: Rephraser + ?Sized>(
    priors: &[Prior],
    retriever: &Retriever,
    rephraser: &R,
    run_seed: u64,
    k: usize,
) -> RetrievalReport {
    let mut r = RetrievalReport {
        k,
        ..RetrievalReport::default()
    };
    let mut rr = 0.0;
    for (i, p) in priors.iter().enumerate() {
        let mut rng = rng_for(run_seed, &p.id, DriftOperator::Rephrase.k());
        let query = rephraser.rephrase(&p.goal, &mut rng);
        let hits = retriever.search(&query, k.max(1));
        r.queries += 1;
        if hits.first().is_some_and(|h| h.index == i) {
            r.top1_exact += 1;
        }
        let scores = retriever.scores(&query);
        let own = scores.get(i).copied().unwrap_or(0.0);
        if own > 0.0 && !scores.iter().any(|s| *s > own) {
            r.top1_tied += 1;
        }
        if let Some(rank) = hits
            .iter()
            .position(|h| priors.get(h.index).is_some_and(|q| q.goal == p.goal))
        {
            if rank == 0 {
                r.top1_same_goal += 1;
            }
            r.topk_same_goal += 1;
            rr += 1.0 / (rank as f64 + 1.0);
        }
    }
    if r.queries > 0 {
        r.mrr = rr / r.queries as f64;
    }
    r.goals = priors
        .iter()
        .map(|p| p.goal.as_str())
        .collect::<std::collections::HashSet<_>>()
        .len();
    r
}

#[cfg(test)]
mod tests {
    use sage_prior::RetrieverConfig;

    use super::*;
    use crate::rephrase::RuleRephraser;

    fn prior(id: &str, goal: &str, text: &str) -> Prior {
        let mut p = Prior::new(id.into(), goal.into(), vec![], "app".into(), "g".into());
        p.text = text.into();
        p
    }

    #[test]
    fn identical_goals_tie_and_only_the_first_passes_strictly() {
        let priors = [
            prior("a/0", "Open Notifications in Settings", "short way"),
            prior(
                "a/1",
                "Open Notifications in Settings",
                "a longer way via alerts",
            ),
            prior("b/0", "Open Wallpaper in Display", "display"),
        ];
        let rephraser = RuleRephraser::default();
        let grouped = Retriever::new(&priors);
        let r = measure_retrieval(&priors, &grouped, &rephraser, 0, 3);
        assert_eq!((r.queries, r.goals), (3, 2));
        // a/1 can never be the first hit: a/0 has its goal and comes first.
        assert!(r.top1_exact <= 2, "{r:?}");
        assert!(r.top1_tied >= r.top1_same_goal, "{r:?}");
        let s = grouped.scores("go to alerts in preferences");
        assert_eq!(s[0], s[1], "identical goals score identically");
        assert!(s[0] > s[2]);
        let plain = Retriever::with_config(
            &priors,
            RetrieverConfig {
                group_goals: false,
                ..RetrieverConfig::default()
            },
        );
        let s = plain.scores("go to alerts in preferences");
        assert_ne!(s[0], s[1], "ungrouped, the step texts break the tie: {s:?}");
    }
}
