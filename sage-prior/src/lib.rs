//! # sage-prior
//!
//! Turns an explored `sage_graph::UiGraph` into task-aligned (goal, trajectory)
//! [`Prior`]s: path enumeration to functional endpoints, a describer that puts each
//! edge into words, and a retriever that finds priors for a goal.
//!
//! Start from:
//! - [`build_priors`]: graph to priors, through a [`Describer`] (default [`XmlDescriber`]);
//! - [`enumerate_paths`]: the bounded, cycle-free path enumeration behind it;
//! - [`read_priors`] / [`write_priors`]: the versioned `priors.jsonl` format;
//! - [`Retriever`]: BM25 over goals and step texts, top-k with scores.
//!
//! ```
//! use sage_graph::{Action, Bounds, Screen, ScreenNode, Target, Transition, UiGraph};
//! use sage_prior::{BuildConfig, Retriever, XmlDescriber, build_priors};
//!
//! let screen = |title: &str, button: &str| {
//!     let xml = format!(r#"<hierarchy><node class="android.widget.FrameLayout" package="com.ex" bounds="[0,0][1080,1920]">
//!       <node class="android.widget.TextView" resource-id="com.ex:id/title" text="{title}" package="com.ex" bounds="[0,0][1080,100]"/>
//!       <node class="android.widget.Button" text="{button}" clickable="true" package="com.ex" bounds="[0,200][1080,300]"/>
//!       </node></hierarchy>"#);
//!     Screen::parse(&xml, "<memory>").unwrap()
//! };
//! let mut g = UiGraph::new("com.ex");
//! let home = g.add_screen(ScreenNode::new(screen("Home", "Settings"), None, None));
//! let settings = g.add_screen(ScreenNode::new(screen("Settings", "Notifications"), None, None));
//! let s = g.screen(home).unwrap().screen.clone();
//! let target = Target::of(&s, &s.nodes[2]);
//! g.add_transition(home, settings, Transition { action: Action::Tap { target }, region: None, seen: 1, executed: true, verified: true });
//!
//! let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).unwrap();
//! assert_eq!(priors[0].goal, "Open Settings in Home");
//! assert_eq!(priors[0].text, "1. On the Home screen, tap \"Settings\"; the Settings screen opens.");
//! let hits = Retriever::new(&priors).search("go to preferences", 5);
//! assert_eq!(hits[0].id, priors[0].id);
//! ```
#![deny(missing_docs)]

mod colorbench;
mod describe;
mod enumerate;
mod error;
pub mod jsonl;
pub mod lexicon;
mod prior;
mod retrieve;
pub mod synth;

pub use colorbench::{ColorBenchStats, import_colorbench, read_colorbench};
pub use describe::{Describer, StepText, XmlDescriber, humanise_activity};
pub use enumerate::{
    BuildConfig, EnumerateConfig, GraphPath, StepCache, build_priors, describe_step,
    describe_step_through, entry_screen, enumerate_paths, is_dead_end, is_distraction_screen,
    is_foreign, is_forward_edge, looks_like_ad, why_no_priors,
};
pub use error::{PriorError, Result};
pub use jsonl::{
    JsonlLimits, JsonlLines, LineError, MAX_JSONL_FILE_BYTES, MAX_JSONL_LINE_BYTES, read_priors,
    read_priors_from, read_priors_with_limits, write_priors,
};
pub use prior::{PRIOR_FORMAT_VERSION, Prior, PriorStep};
pub use retrieve::{Hit, Retriever, RetrieverConfig, tokenize};
