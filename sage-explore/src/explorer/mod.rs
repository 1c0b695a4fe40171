//! The SAGE explorer and the baselines (see the crate docs and docs/explorer.md).
//!
//! [`Explorer`] drives one policy ([`Policy`]) over a [`Session`]: the session counts
//! steps, dedups every observation into the graph with sage-graph's
//! [`sage_graph::ScreenDeduper`], records the curve and the event log and recovers from
//! transient faults; the policy chooses the moves. [`Checkpoint`] captures a run so that
//! it can be resumed after a kill.

mod baseline;
mod candidate;
mod checkpoint;
mod churn;
mod inputs;
mod metrics;
mod oracle;
mod output;
mod pyset;
mod reach;
mod region;
mod sage;
mod session;
mod simrun;

use std::str::FromStr;

pub use crate::error::{ExploreError, ExploreResult};
pub use baseline::{
    GreedyExplorer, GreedyMemory, GreedyMove, GreedyState, InputEvent, RandomExplorer, SearchOrder,
    TraceFlag, droidbot_events, droidbot_foreground, droidbot_inputs, droidbot_md5,
    droidbot_state_key, droidbot_view_str,
};
pub use candidate::{
    Candidate, control_key, normalised_bounds, sage_candidates, semantic_signature,
};
pub use checkpoint::{CHECKPOINT_FORMAT_VERSION, Checkpoint, EdgeDoc, GraphDoc, write_atomic};
pub use churn::{
    ChurnAction, ChurnCount, ChurnNode, ChurnRecorder, ChurnTap, ChurnView, droidbot_run_churn,
};
pub use inputs::{
    InputsSource, InputsSummary, ItemInputs, ScreenInputs, collect_inputs, screen_inputs,
    summarise_inputs,
};
pub use metrics::{DedupQuality, FalseMerge, TruthLog, TruthTap, dedup_quality, false_merges};
pub use oracle::OracleExplorer;
pub use output::{curve_csv, events_jsonl, files, load_run, save_run};
pub use reach::{DroidBotReach, REACH_MARKS, ReachPoint, droidbot_run_reach};
pub use region::{HeuristicAnnotator, RegionAnnotator, RegionMap};
pub use sage::{Budgets, Frontier, SageExplorer, SageState};
pub use session::{
    CurvePoint, EVENTS_FORMAT_VERSION, Event, EventRecord, Here, Landing, MAX_FAILURES_IN_ROW,
    OFFLINE_WAITS, RecoveryMoves, RunConfig, RunStats, Session, SessionState, StepPurpose,
    StepsByPurpose,
};
pub use simrun::{
    FALSE_MERGES_KEPT, Mark, RunParts, SimRunReport, SimRunSettings, explore_sim,
    explore_sim_in_memory, explore_sim_with, recorded_settings, stopped,
};

use sage_graph::ScreenDeduper;
use serde::{Deserialize, Serialize};

use crate::device::Device;

/// The exploration policies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// The SAGE explorer.
    Sage,
    /// DroidBot's depth-first greedy search.
    DfsGreedy,
    /// DroidBot's breadth-first greedy search.
    BfsGreedy,
    /// Monkey-like random events.
    Random,
    /// The limit: walks to the nearest unvisited screen with the simulator's model
    /// (measurement only; simulator only).
    Oracle,
}

impl Policy {
    /// Every policy, SAGE first.
    pub const ALL: [Policy; 5] = [
        Policy::Sage,
        Policy::DfsGreedy,
        Policy::BfsGreedy,
        Policy::Random,
        Policy::Oracle,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Sage => "sage",
            Policy::DfsGreedy => "dfs-greedy",
            Policy::BfsGreedy => "bfs-greedy",
            Policy::Random => "random",
            Policy::Oracle => "oracle",
        }
    }
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Policy {
    type Err = ExploreError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Policy::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                ExploreError::Setting(format!(
                    "unknown policy {s:?}: expected one of sage, dfs-greedy, bfs-greedy, random, oracle"
                ))
            })
    }
}

/// The checkpointable state of whichever policy runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
// Externally tagged: an internally tagged enum buffers its content, and buffered
// JSON cannot turn the string keys of integer-keyed maps back into numbers.
#[serde(rename_all = "kebab-case")]
#[allow(clippy::large_enum_variant)]
pub enum PolicyState {
    /// SAGE.
    Sage(SageState),
    /// A DroidBot greedy search.
    Greedy {
        /// DFS or BFS.
        order: SearchOrder,
        /// Its transition graph and bookkeeping.
        memory: GreedyMemory,
    },
    /// Random.
    Random {
        /// The run seed.
        seed: u64,
    },
    /// The oracle.
    Oracle {
        /// Functional truth screens visited.
        visited: std::collections::BTreeSet<String>,
    },
}

// One driver per run: its size does not matter.
#[allow(clippy::large_enum_variant)]
enum Driver {
    Sage(SageExplorer),
    Greedy(GreedyExplorer),
    Random(RandomExplorer),
    Oracle(OracleExplorer),
}

/// One exploration run: a policy over a session.
///
/// ```
/// use sage_explore::{Budgets, Explorer, HeuristicAnnotator, Policy, RunConfig};
/// use sage_graph::ScreenDeduper;
///
/// let ex = Explorer::new(
///     Policy::Sage,
///     7,
///     "com.example",
///     RunConfig::with_budget(100),
///     Budgets::default(),
///     Box::new(HeuristicAnnotator),
///     ScreenDeduper::xml_only(sage_graph::DEFAULT_TAU_XML),
///     (1080, 1920),
/// )
/// .unwrap();
/// assert_eq!(ex.session().steps(), 0);
/// ```
pub struct Explorer {
    policy: Policy,
    seed: u64,
    session: Session,
    driver: Driver,
    done: bool,
}

impl std::fmt::Debug for Explorer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Explorer")
            .field("policy", &self.policy)
            .field("session", &self.session)
            .finish_non_exhaustive()
    }
}

impl Explorer {
    /// A fresh run of `policy` on `app_package`. `size` is the device screen size
    /// (for region rules and normalised bounds).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        policy: Policy,
        seed: u64,
        app_package: &str,
        config: RunConfig,
        budgets: Budgets,
        annotator: Box<dyn RegionAnnotator>,
        dedup: ScreenDeduper,
        size: (u32, u32),
    ) -> ExploreResult<Self> {
        if config.budget == 0 {
            return Err(ExploreError::Setting(
                "the step budget must be at least 1".into(),
            ));
        }
        let greedy = |order| {
            if config.droidbot_random {
                GreedyExplorer::shuffled(order, seed)
            } else {
                GreedyExplorer::new(order)
            }
            .keyed(seed)
        };
        let driver = match policy {
            Policy::Sage => Driver::Sage(SageExplorer::new(budgets, annotator, size)?),
            Policy::DfsGreedy => Driver::Greedy(greedy(SearchOrder::Dfs)),
            Policy::BfsGreedy => Driver::Greedy(greedy(SearchOrder::Bfs)),
            Policy::Random => Driver::Random(RandomExplorer { seed, outside: 0 }),
            Policy::Oracle => Driver::Oracle(OracleExplorer::default()),
        };
        Ok(Explorer {
            policy,
            seed,
            session: Session::new(app_package, config, dedup),
            driver,
            done: false,
        })
    }

    /// A run continuing from `cp` with a (possibly larger) total `budget`. `dedup` must
    /// be built from `cp`'s graph ([`ScreenDeduper::from_graph`]).
    pub fn resume(
        cp: &Checkpoint,
        budget: u64,
        annotator: Box<dyn RegionAnnotator>,
        dedup: ScreenDeduper,
        size: (u32, u32),
    ) -> ExploreResult<Self> {
        let graph = cp.graph.to_graph();
        let mut state = cp.session.clone();
        state.config.budget = budget;
        let session = Session::resume(graph, state, dedup)?;
        let driver = match &cp.policy_state {
            PolicyState::Sage(s) => Driver::Sage(SageExplorer::resume(s.clone(), annotator, size)),
            PolicyState::Greedy { order, memory } => {
                let mut g = if cp.session.config.droidbot_random {
                    GreedyExplorer::shuffled(*order, cp.seed)
                } else {
                    GreedyExplorer::new(*order)
                }
                .keyed(cp.seed);
                g.memory = memory.clone();
                g.memory.restore_preds();
                // The device restarts on resume: the last event's landing is unknown.
                g.memory.last = None;
                Driver::Greedy(g)
            }
            PolicyState::Random { seed } => Driver::Random(RandomExplorer {
                seed: *seed,
                outside: 0,
            }),
            PolicyState::Oracle { visited } => {
                Driver::Oracle(OracleExplorer::resume(visited.clone()))
            }
        };
        Ok(Explorer {
            policy: cp.policy,
            seed: cp.seed,
            session,
            driver,
            done: false,
        })
    }

    /// The policy.
    pub fn policy(&self) -> Policy {
        self.policy
    }

    /// The run seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The session (graph, counters, curve, log).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Whether the policy ran out of things to try (before or at the end of the budget).
    pub fn is_exhausted(&self) -> bool {
        self.done && self.session.remaining() > 0
    }

    /// Whether the run ended (budget spent or nothing left).
    pub fn is_done(&self) -> bool {
        self.done || self.session.remaining() == 0
    }

    /// Performs the next move of the policy. Returns `false` once the run is over.
    pub fn step(&mut self, dev: &mut dyn Device) -> ExploreResult<bool> {
        if self.is_done() {
            return Ok(false);
        }
        let s = &mut self.session;
        let more = match &mut self.driver {
            Driver::Sage(x) => x.step(s, dev)?,
            Driver::Greedy(x) => x.step(s, dev)?,
            Driver::Random(x) => x.step(s, dev)?,
            Driver::Oracle(_) => {
                return Err(ExploreError::Setting(
                    "the oracle policy reads the simulator's model: it runs on the simulator only (Explorer::step_oracle)".into(),
                ));
            }
        };
        if !more {
            self.done = true;
        }
        Ok(more)
    }

    /// [`Explorer::step`] on a device whose model the `oracle` policy may read; the
    /// other policies see it as a plain [`Device`].
    pub fn step_oracle(&mut self, dev: &mut dyn crate::sim::OracleDevice) -> ExploreResult<bool> {
        if self.is_done() {
            return Ok(false);
        }
        let more = match &mut self.driver {
            Driver::Oracle(x) => x.step(&mut self.session, dev)?,
            _ => return self.step(dev.as_device()),
        };
        if !more {
            self.done = true;
        }
        Ok(more)
    }

    /// Runs to the end, calling `each` after every move.
    pub fn run(
        &mut self,
        dev: &mut dyn Device,
        mut each: impl FnMut(&Explorer),
    ) -> ExploreResult<()> {
        while self.step(dev)? {
            each(self);
        }
        each(self);
        Ok(())
    }

    /// The checkpoint of the run as it is now; `extra` is the caller's own record
    /// (settings, metrics) stored alongside.
    pub fn checkpoint(&self, extra: serde_json::Value) -> Checkpoint {
        let policy_state = match &self.driver {
            Driver::Sage(x) => PolicyState::Sage(x.state.clone()),
            Driver::Greedy(x) => PolicyState::Greedy {
                order: x.order,
                memory: x.memory.clone(),
            },
            Driver::Random(x) => PolicyState::Random { seed: x.seed },
            Driver::Oracle(x) => PolicyState::Oracle {
                visited: x.visited.clone(),
            },
        };
        Checkpoint {
            format_version: CHECKPOINT_FORMAT_VERSION,
            policy: self.policy,
            seed: self.seed,
            graph: GraphDoc::of(&self.session.graph),
            session: self.session.state.clone(),
            policy_state,
            extra,
        }
    }
}
