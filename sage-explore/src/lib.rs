//! # sage-explore
//!
//! The acquisition stage: a [`Device`] seam, a realistic app simulator, the SAGE
//! explorer (region budgets, recovery-aware backtracking) and the baselines it is
//! measured against. Exploration produces a deduplicated `sage_graph::UiGraph` whose
//! edges were all executed.
#![deny(missing_docs)]

mod device;
mod entry;
mod error;
mod explorer;
mod sim;

pub use device::{Device, DeviceError, Observation};
pub use entry::{
    NoEntry, dismissal_control, dismissal_labels, entry_of, find_entry, is_promo_screen,
    launch_overlay_kind, mark_entry, mid_path_overlay_kind, overlay_kind_in, pass_overlays,
};
// simulator re-exports (sim/):
pub use sim::{
    Archetype, ArchetypeChoice, BackRule, Control, ControlClass, DEFAULT_SCREENS,
    DRIFT_LOG_FORMAT_VERSION, DriftChange, DriftLog, DriftSettings, Effect, FaultConfig,
    FaultCounters, FaultKind, Field, Intro, ItemTemplate, KEYCODE_BACK, KEYCODE_DEL, KEYCODE_ENTER,
    KEYCODE_HOME, MAX_SCREENS, MIN_SCREENS, OracleDevice, OracleTarget, OracleView, Realism,
    SIM_FORMAT_VERSION, ScreenKind, ScreenRole, Section, SimApp, SimDevice, SimScreen, SimTruth,
    TextContent, TruthScreen, drift, generate, generate_as, obfuscated, parse_gen_spec,
};
// explorer re-exports (explorer/):
pub use explorer::{
    Budgets, CHECKPOINT_FORMAT_VERSION, Candidate, Checkpoint, ChurnAction, ChurnCount, ChurnNode,
    ChurnRecorder, ChurnTap, ChurnView, CurvePoint, DedupQuality, DroidBotReach,
    EVENTS_FORMAT_VERSION, EdgeDoc, Event, EventRecord, ExploreError, ExploreResult, Explorer,
    FALSE_MERGES_KEPT, FalseMerge, Frontier, GraphDoc, GreedyExplorer, GreedyMemory, GreedyMove,
    GreedyState, Here, HeuristicAnnotator, InputEvent, Landing, MAX_FAILURES_IN_ROW, Mark,
    OFFLINE_WAITS, OracleExplorer, Policy, PolicyState, REACH_MARKS, RandomExplorer, ReachPoint,
    RecoveryMoves, RegionAnnotator, RegionMap, RunConfig, RunParts, RunStats, SageExplorer,
    SageState, SearchOrder, Session, SessionState, SimRunReport, SimRunSettings, StepPurpose,
    StepsByPurpose, TraceFlag, TruthLog, TruthTap, control_key, curve_csv, dedup_quality,
    droidbot_events, droidbot_foreground, droidbot_inputs, droidbot_md5, droidbot_run_churn,
    droidbot_run_reach, droidbot_state_key, droidbot_view_str, events_jsonl, explore_sim,
    explore_sim_in_memory, explore_sim_with, false_merges, files, load_run, normalised_bounds,
    recorded_settings, sage_candidates, save_run, semantic_signature, stopped, write_atomic,
};
pub use explorer::{
    InputsSource, InputsSummary, ItemInputs, ScreenInputs, collect_inputs, screen_inputs,
    summarise_inputs,
};
