//! The `oracle` policy: the physical limit of a budget. It reads the simulator's model
//! ([`OracleDevice`]) and walks to the nearest functional screen it has not visited:
//! for every move the current screen offers (a tap that opens a screen, BACK, a
//! restart) the number of steps to an unvisited reachable screen along the model's
//! graph, the fewest first. It is for measurement only: nothing it sees feeds priors or
//! datasets, and it runs on the simulator only.

use std::collections::{BTreeSet, HashMap, VecDeque};

use sage_graph::Action;

use super::session::Session;
use crate::error::ExploreResult;
use crate::sim::{OracleDevice, OracleTarget};

/// The oracle's state: the functional screens it has seen.
#[derive(Clone, Debug, Default)]
pub struct OracleExplorer {
    /// Functional truth screens visited.
    pub visited: BTreeSet<String>,
    graph: Option<Graph>,
}

#[derive(Clone, Debug)]
struct Graph {
    /// Reverse edges: screen to the screens one tap before it.
    rev: HashMap<String, Vec<String>>,
    reachable: BTreeSet<String>,
    launch: String,
}

const FAR: u64 = u64::MAX / 4;

enum Move {
    Tap(Action),
    Back,
    Restart,
}

impl OracleExplorer {
    /// An oracle that has seen `visited` (a resumed run).
    pub fn resume(visited: BTreeSet<String>) -> Self {
        OracleExplorer {
            visited,
            graph: None,
        }
    }

    /// Steps from each screen to the nearest unvisited reachable screen (multi-source
    /// breadth-first search over the reverse graph).
    ///
    /// # Complexity
    /// O(screens + edges).
    fn distances(&self, g: &Graph) -> HashMap<String, u64> {
        let mut dist: HashMap<String, u64> = HashMap::new();
        let mut queue = VecDeque::new();
        for s in g.reachable.iter().filter(|s| !self.visited.contains(*s)) {
            dist.insert(s.clone(), 0);
            queue.push_back(s.clone());
        }
        while let Some(u) = queue.pop_front() {
            let d = dist[&u];
            for p in g.rev.get(&u).into_iter().flatten() {
                if !dist.contains_key(p) {
                    dist.insert(p.clone(), d + 1);
                    queue.push_back(p.clone());
                }
            }
        }
        dist
    }

    /// Performs the next move. Returns `false` when the budget is spent or every
    /// reachable screen was visited.
    pub fn step(&mut self, s: &mut Session, dev: &mut dyn OracleDevice) -> ExploreResult<bool> {
        if s.remaining() == 0 {
            return Ok(false);
        }
        if self.graph.is_none() {
            let (succ, reachable, launch) = dev.oracle_graph();
            let mut rev: HashMap<String, Vec<String>> = HashMap::new();
            let mut keys: Vec<&String> = succ.keys().collect();
            keys.sort();
            for from in keys {
                for to in &succ[from] {
                    rev.entry(to.clone()).or_default().push(from.clone());
                }
            }
            self.graph = Some(Graph {
                rev,
                reachable,
                launch,
            });
        }
        if s.current_screen().is_none() {
            let why = if s.steps() == 0 {
                "start"
            } else {
                "no usable dump"
            };
            return Ok(s.restart(dev.as_device(), why)?.is_some());
        }
        let view = dev.oracle_view();
        if view.here.functional {
            self.visited.insert(view.here.id.clone());
        }
        let Some(g) = self.graph.as_mut() else {
            return Ok(false);
        };
        // Where a restart lands changes (an onboarding shown once).
        if g.launch != view.start {
            g.launch.clone_from(&view.start);
        }
        let g = g.clone();
        if g.reachable.iter().all(|x| self.visited.contains(x)) {
            return Ok(false);
        }
        let dist = self.distances(&g);
        let d = |id: &str| dist.get(id).copied().unwrap_or(FAR);
        // Off the app's screens: dismiss, go back from another app, or restart.
        let in_app = !view.stack.is_empty() && !view.here.id.starts_with("system:");
        if !in_app {
            let dismiss = view
                .moves
                .iter()
                .find(|(_, t)| matches!(t, OracleTarget::Dismiss | OracleTarget::Launch));
            if let Some((a, _)) = dismiss {
                return Ok(s.act(dev.as_device(), a, None, "explore")?.is_some());
            }
            if view.here.id.starts_with("external:") {
                return Ok(s
                    .act(dev.as_device(), &Action::Back, None, "back")?
                    .is_some());
            }
            return Ok(s.restart(dev.as_device(), "outside the app")?.is_some());
        }
        // The value of going back: the screen below, or further down by more BACKs.
        let below = view.stack.len().checked_sub(2).map(|k| {
            let mut v = FAR;
            for id in &view.stack[..=k] {
                v = v.saturating_add(1).min(d(id));
            }
            v
        });
        let mut best: (u64, Move) = (1 + d(&g.launch).saturating_add(1).min(FAR), Move::Restart);
        for (a, t) in &view.moves {
            let cost = match t {
                OracleTarget::Screen(id) => 1 + d(id),
                OracleTarget::Back => 1 + below.unwrap_or(FAR),
                OracleTarget::Dismiss | OracleTarget::Launch => continue,
            };
            if cost < best.0 {
                best = (cost, Move::Tap(a.clone()));
            }
        }
        if let Some(b) = below {
            if 1 + b < best.0 {
                best = (1 + b, Move::Back);
            }
        }
        if best.0 >= FAR {
            return Ok(false);
        }
        let landed = match best.1 {
            Move::Tap(a) => s.act(dev.as_device(), &a, None, "explore")?,
            Move::Back => s.act(dev.as_device(), &Action::Back, None, "back")?,
            Move::Restart => s.restart(dev.as_device(), "nearest unvisited screen")?,
        };
        Ok(landed.is_some())
    }
}
