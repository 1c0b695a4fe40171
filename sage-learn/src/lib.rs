//! # sage-learn
//!
//! A small agent that *learns* from sage's step datasets, trained on the CPU with
//! candle, so that the paper's central comparison (a backbone fine-tuned on clean priors
//! against the same backbone trained on the reliability-gated mixture D_Pi) can be made
//! without a GPU. It reads what a model reads in the exported files: the goal, the
//! previous actions, the prior's steps and the screen's element list as text (no
//! screenshot), and answers in the dataset's response form (`Decision:`, `Action:`,
//! `<tool_call>`), so `sage eval offline` and `sage eval online` score it like any agent.
//!
//! Start from:
//! - [`read_training_records`]: the records of a dataset folder's `train.json(l)`;
//! - [`prepare`] and [`train`] under a [`Regime`] (`no-prior`, `sft-clean`, `sage`);
//! - [`Model::save`] / [`Model::load`] (safetensors and a JSON config);
//! - [`LearnedAgent`], an [`sage_eval::Agent`].
//!
//! The model is a cross-encoder-like scorer: every candidate action of a step (tap or
//! long-press an element, type a quoted text into a field, swipe, Back, stop) gets
//! features of its element against the goal, the history and the prior
//! ([`featurize`]); an MLP scores each candidate, a softmax over the step's candidates
//! gives the action, and a second head over the step's context gives FOLLOW / PARTIAL /
//! IGNORE.
//!
//! ```
//! use sage_eval::{CoordSystem, PromptPrior, ToolAction};
//! use sage_learn::{Answer, Element, Example, Record, Regime, TrainConfig, prepare, train};
//!
//! let el = |label: &str, y: i32| Element { class: "Button".into(), label: label.into(),
//!     x: 100, y, clickable: true, long_clickable: false, scrollable: false,
//!     editable: false, checked: false, selected: false };
//! let ex = Example { goal: "Open \"Display\" in Settings".into(), history: vec![],
//!     prior: Some(PromptPrior { goal: "Open Display".into(),
//!         steps: vec!["tap \"Display\"".into()] }),
//!     elements: vec![el("Wi-Fi", 100), el("Display", 300)],
//!     coords: CoordSystem::Abs, width: 1080, height: 2400 };
//! let rec = Record { example: ex, answer: Answer {
//!     tool: ToolAction::Click { coordinate: [100, 300] },
//!     decision: None, trusted: vec![] } };
//! let (examples, _) = prepare(&[rec], Regime::Sage);
//! let cfg = TrainConfig { epochs: 30, ..TrainConfig::default() };
//! let (model, report) = train(&examples, &cfg, |_| {}).unwrap();
//! assert!(report.epoch_loss.last() < report.epoch_loss.first());
//! let (best, _) = model.predict(&examples[0].features).unwrap();
//! assert!(examples[0].positives.contains(&best));
//! ```
#![deny(missing_docs)]

mod agent;
mod compare;
mod error;
mod example;
mod features;
mod model;
mod train;

pub use agent::LearnedAgent;
pub use compare::{
    AppData, CompareConfig, ComparisonTable, RegimeResult, SplitData, TableLine, TrustedScore,
    build_app_data, comparison_table, macro_f1_interval, mixed_scores, trusted_score,
};
pub use error::{LearnError, Result};
pub use example::{Answer, Element, Example, Record, read_training_records};
pub use features::{CAND_DIM, CTX_DIM, Candidate, Dir, Featurized, STEP_DIM, featurize, positives};
pub use model::{CONFIG_FILE, MODEL_FORMAT_VERSION, Model, ModelConfig, Prediction, WEIGHTS_FILE};
pub use train::{
    Prepared, Progress, Regime, TrainConfig, TrainExample, TrainReport, mean_loss, prepare, train,
};
