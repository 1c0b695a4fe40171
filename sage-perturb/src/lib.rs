//! # sage-perturb
//!
//! The six seeded drift operators T0..T5 that turn a clean [`sage_prior::Prior`] into
//! realistic noisy priors, each with a deterministic reliability label r*, and the
//! mixture D_Pi = sum_k w_k · delta(T_k(pi*)) that a dataset samples from.
//!
//! | k | [`DriftOperator`] | drift it simulates | r* |
//! |---|---|---|---|
//! | 0 | `Identity` | clean retrieval | FOLLOW |
//! | 1 | `Rephrase` (through a [`Rephraser`]) | control renaming | FOLLOW |
//! | 2 | `SubPathDeletion` | step removal | PARTIAL |
//! | 3 | `SuffixBranchReplacement` | entry point / path shift | PARTIAL |
//! | 4 | `IrrelevantInsertion` | ads, overlays | PARTIAL |
//! | 5 | `OtherGoal` | wrong-goal retrieval | IGNORE |
//!
//! Start from [`Perturber`]: built once per graph from the graph and its priors (the
//! donor pool), then [`Perturber::apply`] one operator or [`Perturber::sample`] the
//! mixture with [`Weights`]. All randomness comes from [`rng_for`]`(run seed, prior id,
//! k)`, so outputs do not depend on thread count or order.
//! [`read_perturbed`] / [`write_perturbed`] handle the versioned `perturbed.jsonl`.
//!
//! ```
//! use sage_perturb::{DriftOperator, PerturbConfig, Perturber, Reliability, Weights};
//! use sage_prior::synth::{SynthConfig, synthetic_app};
//! use sage_prior::{BuildConfig, XmlDescriber, build_priors};
//!
//! let graph = synthetic_app(7, &SynthConfig::default());
//! let priors = build_priors(&graph, &XmlDescriber, &BuildConfig::default()).unwrap();
//! let perturber = Perturber::new(&graph, &priors, PerturbConfig::default()).unwrap();
//!
//! let other = perturber.apply(&priors[0], DriftOperator::OtherGoal, 42).unwrap();
//! assert_eq!(other.label, Reliability::Ignore);
//! assert_ne!(other.prior.goal, priors[0].goal);
//!
//! // One draw from the mixture; the same (seed, prior, k) always gives the same record.
//! let a = perturber.sample(&priors[0], 42, &Weights::default()).unwrap();
//! let b = perturber.sample(&priors[0], 42, &Weights::default()).unwrap();
//! assert_eq!(a, b);
//! ```
#![deny(missing_docs)]

mod error;
mod measure;
mod ops;
mod perturbed;
mod rephrase;
mod weights;

pub use error::{PerturbError, Result};
pub use measure::{RetrievalReport, measure_retrieval};
pub use ops::{MIXTURE_SLOT, PerturbConfig, Perturber, rng_for};
pub use perturbed::{
    DriftOperator, PERTURBED_FORMAT_VERSION, PerturbedPrior, Reliability, check_perturbed,
    read_perturbed, read_perturbed_from, read_perturbed_with_limits, write_perturbed,
};
pub use rephrase::{Rephraser, RuleRephraser};
pub use weights::Weights;
