//! # sage-eval
//!
//! Step-level datasets (shared prompt building for export and evaluation), response
//! parsing, action matching, metrics with paired bootstrap intervals, and reference agents.
//!
//! Scoring starts from:
//! - [`parse_response`]: any model answer (tool call, bare JSON, UI-TARS) to a
//!   [`ParsedResponse`] with the action and the stated reliability decision;
//! - [`score`]: predictions against [`TestSample`]s with a [`MatcherPreset`];
//! - [`OfflineReport`] / [`CompareReport`]: accuracy, Delta, harm, Macro-F1 and paired
//!   bootstrap intervals, rendered as Markdown, CSV, JSON and LaTeX;
//! - [`Agent`] and the [`ReferenceAgent`]s; [`evaluate_online`] on the simulator.
//!
//! ```
//! use sage_eval::{MatcherPreset, ScreenRef, CoordSystem, actions_match, parse_response};
//!
//! let screen = ScreenRef { xml: "s.xml".into(), image: None, width: 1080, height: 2400,
//!     device_width: 1080, device_height: 2400 };
//! let target = parse_response("click(point='<point>540 1200</point>')").tool.unwrap();
//! let pred = parse_response("<tool_call>{\"name\": \"mobile_use\", \"arguments\": \
//!     {\"action\": \"click\", \"coordinate\": [560, 1230]}}</tool_call>").tool.unwrap();
//! // 36 px away: within 0.04 of the longer side (96 px), the Qwen2.5-VL protocol.
//! assert!(actions_match(MatcherPreset::AndroidControl, &pred, &target, None, &screen,
//!     CoordSystem::Abs));
//! ```
#![deny(missing_docs)]

mod agents;
mod bootstrap;
mod dataset;
mod error;
mod matching;
mod metrics;
mod online;
mod parse;
mod plot;
mod prompt;
mod report;
mod sample;
mod teacher;
mod tool;

pub use agents::{
    Agent, BlindFollowAgent, GatedAgent, NoPriorAgent, OracleAgent, ReferenceAgent, run_agent,
};
pub use bootstrap::{
    BootstrapConfig, DEFAULT_B, DeltaIntervals, Interval, PairedUnits, Resample, bootstrap,
    delta_intervals, delta_units, difference_intervals, difference_units, percentile_interval,
    quantile,
};
pub use dataset::{
    DATASET_INFO_FILE, DEFAULT_MAX_PIXELS, Dataset, DatasetBuilder, DatasetConfig, DatasetResult,
    DatasetStats, ExportFormat, ImportedEpisode, ImportedStep, STATS_FORMAT_VERSION, ScreenAsset,
    SplitBy, SplitStats, StepAction, StepSample, ToolFormat, action_text, compute_stats,
    import_aitz, import_androidcontrol, read_inside, read_perturbed, resolve_inside, safe_relative,
    slug, smart_resize, tool_call, write_dataset, write_records,
};
pub use error::{EvalError, Result};
pub use matching::{
    MatchContext, MatcherPreset, Verdict, Why, actions_match, judge, normalize_text, text_match,
};
pub use metrics::{
    CONDITIONS, ClassScore, NO_PRIOR, PREDICTION_FORMAT_VERSION, Prediction, ReliabilityMetrics,
    SampleVerdict, Scored, ScreenElements, StepMetrics, StepScore, UnparsedExample,
    UnparsedSummary, VERDICT_FORMAT_VERSION, VerdictRecord, read_jsonl, read_jsonl_with_limits,
    read_predictions, read_test_samples, reliability_metrics, score, score_with_elements,
    step_metrics,
};
pub use online::{
    Episode, ONLINE_FORMAT_VERSION, OnlineConfig, OnlineReport, OnlineSetup, OnlineTask, RETRIEVED,
    evaluate_online, online_tasks,
};
pub use parse::{ParsedResponse, ResponseFormat, parse_response, tool_from_value};
pub use plot::{BarSeries, Series, bar_chart, line_chart};
pub use prompt::{
    ChatMessage, IMAGE_PLACEHOLDER, MAX_SCREEN_ELEMENTS, Prompt, PromptVariant, Response,
    assistant_message, build_prompt, clean_text, coordinate_statement, device_point_to_coords,
    framework_system_prompt, framework_tools, python_json, qwen_mobile_use_function,
    qwen_system_prompt, render_decision, render_response, render_tool_call, render_tool_call_qwen,
    screen_digest, screen_digest_from_file, strip_placeholders, system_prompt, tool_call_json,
};
pub use report::{
    COLUMN_TITLES, Cell, CompareReport, CrossMatrix, MatrixMetric, OfflineReport,
    REPORT_FORMAT_VERSION, TableRow, latex_table, markdown_table,
};
pub use sample::{ModelInput, PromptPrior, SAMPLE_FORMAT_VERSION, ScreenRef, TestSample, Truth};
pub use teacher::{Checks, Teacher, TeacherContext, TemplateTeacher};
pub use tool::{CoordSystem, ToolAction};
