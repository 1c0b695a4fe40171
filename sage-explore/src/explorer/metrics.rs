//! The yardstick every policy is measured with: truth screens visited, screens after
//! dedup, and the pairwise quality of the dedup against the truth.

use std::collections::{BTreeSet, HashMap};

use sage_graph::ScreenId;
use serde::{Deserialize, Serialize};

use super::session::{Event, EventRecord};
use crate::device::{Device, DeviceError, Observation};
use crate::sim::SimTruth;

/// The truth of every observation of a run, in observation order (index = the `obs`
/// of the `observe` events). Only metrics read it; explorers never see it.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TruthLog {
    /// Truth screen id of observation `i`.
    pub ids: Vec<String>,
    /// Functional truth screens among them, sorted.
    pub functional: BTreeSet<String>,
}

impl TruthLog {
    /// Records one observation's truth.
    pub fn push(&mut self, id: &str, functional: bool) {
        self.ids.push(id.to_string());
        if functional {
            self.functional.insert(id.to_string());
        }
    }

    /// Distinct functional truth screens observed.
    pub fn visited(&self) -> usize {
        self.functional.len()
    }
}

/// A device wrapper that records the simulator's truth of every successful
/// observation into a [`TruthLog`], and is otherwise the device itself. The explorer is
/// handed the wrapper as a plain [`Device`].
#[derive(Debug)]
pub struct TruthTap<'a, D> {
    /// The wrapped device.
    pub inner: &'a mut D,
    /// The truth of every observation so far.
    pub log: &'a mut TruthLog,
}

impl<D: Device + SimTruth> Device for TruthTap<'_, D> {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<Observation, DeviceError> {
        let o = self.inner.observe()?;
        match self.inner.observed_truth() {
            Some(t) => self.log.push(&t.id, t.functional),
            None => self.log.push("unknown", false),
        }
        Ok(o)
    }
    fn perform(&mut self, action: &sage_graph::Action) -> Result<(), DeviceError> {
        self.inner.perform(action)
    }
    fn restart_app(&mut self) -> Result<(), DeviceError> {
        self.inner.restart_app()
    }
    fn stop_app(&mut self) -> Result<(), DeviceError> {
        self.inner.stop_app()
    }
}

impl<D: crate::sim::OracleDevice + SimTruth> crate::sim::OracleDevice for TruthTap<'_, D> {
    fn as_device(&mut self) -> &mut dyn Device {
        self
    }
    fn oracle_view(&mut self) -> crate::sim::OracleView {
        self.inner.oracle_view()
    }
    fn oracle_graph(&self) -> crate::sim::OracleGraph {
        self.inner.oracle_graph()
    }
}

/// Pairwise quality of a dedup against the truth over all in-app observations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DedupQuality {
    /// Observations compared.
    pub observations: u64,
    /// Of the pairs of observations merged into one screen, the share that are one
    /// truth screen (1 when no pair was merged).
    pub precision: f64,
    /// Of the pairs of observations of one truth screen, the share merged into one
    /// screen (1 when there is no such pair).
    pub recall: f64,
}

fn pairs(n: u64) -> u64 {
    n * n.saturating_sub(1) / 2
}

/// The (graph screen, truth screen) of every `observe` event with a screen whose truth
/// is known.
fn screens_and_truths<'a>(
    events: &'a [EventRecord],
    truth: &'a TruthLog,
) -> impl Iterator<Item = (ScreenId, &'a str)> + 'a {
    events.iter().filter_map(|r| {
        let Event::Observe {
            obs,
            screen: Some(id),
            ..
        } = &r.event
        else {
            return None;
        };
        truth.ids.get(*obs as usize).map(|t| (*id, t.as_str()))
    })
}

/// Pairwise merge precision and recall of the screen assignments in `events`
/// (`observe` events with a screen) against `truth`.
///
/// # Complexity
/// O(n) for n observations (hash counting of the contingency table).
pub fn dedup_quality(events: &[EventRecord], truth: &TruthLog) -> DedupQuality {
    let mut both: HashMap<(ScreenId, &str), u64> = HashMap::new();
    let mut by_screen: HashMap<ScreenId, u64> = HashMap::new();
    let mut by_truth: HashMap<&str, u64> = HashMap::new();
    let mut n = 0;
    for (id, t) in screens_and_truths(events, truth) {
        n += 1;
        *both.entry((id, t)).or_insert(0) += 1;
        *by_screen.entry(id).or_insert(0) += 1;
        *by_truth.entry(t).or_insert(0) += 1;
    }
    let tp: u64 = both.values().map(|c| pairs(*c)).sum();
    let merged: u64 = by_screen.values().map(|c| pairs(*c)).sum();
    let same: u64 = by_truth.values().map(|c| pairs(*c)).sum();
    DedupQuality {
        observations: n,
        precision: if merged == 0 {
            1.0
        } else {
            tp as f64 / merged as f64
        },
        recall: if same == 0 {
            1.0
        } else {
            tp as f64 / same as f64
        },
    }
}

/// One screen of a run's graph that holds observations of more than one truth screen:
/// a false merge of the dedup.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FalseMerge {
    /// The graph screen.
    pub screen: ScreenId,
    /// Pairs of its observations that are of different truth screens.
    pub wrong_pairs: u64,
    /// Its truth screens with their observation counts, most observed first.
    pub truth: Vec<(String, u64)>,
}

/// The graph screens of `events` that merged observations of different truth screens,
/// most wrong pairs first (ties by screen id), at most `limit` of them.
///
/// # Complexity
/// O(n + s log s) for n observations and s screens.
pub fn false_merges(events: &[EventRecord], truth: &TruthLog, limit: usize) -> Vec<FalseMerge> {
    let mut per: HashMap<ScreenId, HashMap<&str, u64>> = HashMap::new();
    for (id, t) in screens_and_truths(events, truth) {
        *per.entry(id).or_default().entry(t).or_insert(0) += 1;
    }
    let mut out: Vec<FalseMerge> = per
        .into_iter()
        .filter(|(_, m)| m.len() > 1)
        .map(|(screen, m)| {
            let total: u64 = m.values().sum();
            let same: u64 = m.values().map(|c| pairs(*c)).sum();
            let mut truth: Vec<(String, u64)> =
                m.into_iter().map(|(t, c)| (t.to_string(), c)).collect();
            truth.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
            FalseMerge {
                screen,
                wrong_pairs: pairs(total) - same,
                truth,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.wrong_pairs
            .cmp(&a.wrong_pairs)
            .then_with(|| a.screen.cmp(&b.screen))
    });
    out.truncate(limit);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explorer::session::EVENTS_FORMAT_VERSION;

    fn obs(i: u64, s: u32) -> EventRecord {
        EventRecord {
            format_version: EVENTS_FORMAT_VERSION,
            step: i,
            event: Event::Observe {
                obs: i,
                screen: Some(ScreenId(s)),
                new: false,
                package: "p".into(),
                activity: None,
            },
        }
    }

    #[test]
    fn pairwise_precision_and_recall() {
        let mut t = TruthLog::default();
        for id in ["a", "a", "a", "b"] {
            t.push(id, true);
        }
        // Perfect.
        let ev = vec![obs(0, 0), obs(1, 0), obs(2, 0), obs(3, 1)];
        let q = dedup_quality(&ev, &t);
        assert_eq!((q.precision, q.recall), (1.0, 1.0));
        // Over-merged: b joins a's screen: 6 merged pairs, 3 right.
        let ev = vec![obs(0, 0), obs(1, 0), obs(2, 0), obs(3, 0)];
        let q = dedup_quality(&ev, &t);
        assert_eq!((q.precision, q.recall), (0.5, 1.0));
        // Split: one a observation apart: 1 of 3 true pairs merged.
        let ev = vec![obs(0, 0), obs(1, 2), obs(2, 2), obs(3, 1)];
        let q = dedup_quality(&ev, &t);
        assert_eq!(q.precision, 1.0);
        assert!((q.recall - 1.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn false_merges_name_the_screen_and_its_truths() {
        let mut t = TruthLog::default();
        for id in ["a", "a", "b", "c", "c"] {
            t.push(id, true);
        }
        let ev = vec![obs(0, 0), obs(1, 0), obs(2, 0), obs(3, 1), obs(4, 1)];
        let f = false_merges(&ev, &t, 10);
        assert_eq!(f.len(), 1, "screen 1 holds only c");
        assert_eq!(f[0].screen, ScreenId(0));
        // Pairs: (a,a) right; (a,b) twice wrong.
        assert_eq!(f[0].wrong_pairs, 2);
        assert_eq!(f[0].truth, vec![("a".to_string(), 2), ("b".to_string(), 1)]);
        assert!(false_merges(&ev, &t, 0).is_empty());
    }
}
