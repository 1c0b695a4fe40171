//! `sage perturb`: apply the drift operators T0-T5 to priors. Glue only: the operators
//! live in `sage-perturb`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use rayon::prelude::*;
use sage_perturb::{
    DriftOperator, PerturbConfig, PerturbError, PerturbedPrior, Perturber, Rephraser, Weights,
};
use serde_json::json;

use crate::cmd_priors::{GraphFormat, load_graph};
use crate::util::{Outcome, print_json, progress};

/// Arguments of `sage perturb`.
#[derive(Debug, Args)]
#[command(
    long_about = "Apply the six seeded drift operators T0-T5 to priors and write labelled perturbed priors.\n\n\
T0 identity (FOLLOW), T1 surface rephrasing (FOLLOW), T2 sub-path deletion (PARTIAL), T3 suffix \
branch replacement (PARTIAL), T4 irrelevant-operation insertion (PARTIAL), T5 other-goal path \
substitution (IGNORE). By default each prior gets one draw from the mixture \
D_Pi = sum_k w_k * delta(T_k(prior)) (equal weights unless --weights); with --all every prior \
gets all six (for test sets; operators that do not apply to a prior, such as T2 on a one-step \
prior, are reported and skipped). Every random choice comes from ChaCha8 seeded with \
(--seed, prior id, k): the output does not depend on the number of threads.",
    after_help = "Examples:\n  sage perturb priors.jsonl --graph graph.json --seed 7 --out perturbed.jsonl\n  \
sage perturb priors.jsonl --graph graph.json --seed 7 --weights 2,1,1,1,1,1 --out train.jsonl\n  \
sage perturb priors.jsonl --graph graph.json --seed 7 --all --out test.jsonl\n  \
sage perturb priors.jsonl --graph graph.json --seed 7 --rephraser vlm --vlm-url http://localhost:8000/v1 --vlm-model qwen2.5-vl --out perturbed.jsonl"
)]
pub struct PerturbArgs {
    /// The priors file (priors.jsonl) built from GRAPH.
    priors: PathBuf,
    /// The graph the priors were built from (donor paths and inserted steps come from it).
    #[arg(long)]
    graph: PathBuf,
    /// Run seed.
    #[arg(long)]
    seed: u64,
    /// Mixture weights w0,w1,w2,w3,w4,w5 (non-negative, not all zero).
    #[arg(long, value_parser = parse_weights)]
    weights: Option<Weights>,
    /// Every prior under all six operators instead of one mixture draw.
    #[arg(long)]
    all: bool,
    /// Where to write perturbed.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// How hard T3/T5 negatives are, 0..=1: the probability of the closest donor.
    #[arg(long, default_value_t = 0.8)]
    hardness: f64,
    /// The format of GRAPH.
    #[arg(long, value_enum, default_value_t = GraphFormat::Graph)]
    format: GraphFormat,
    /// Who rewords goals and step descriptions for T1: `rule` (the deterministic lexicon
    /// rules) or `vlm` (a model through the --vlm-* flags; the rules answer whenever the
    /// model cannot, and its answers are cached next to OUT, so a rerun gives the same
    /// words; fallbacks are logged in vlm_log.jsonl there). The --vlm-* flags are read
    /// only with `vlm`.
    #[arg(long, value_enum, default_value_t = RephraserKind::Rule)]
    rephraser: RephraserKind,
    #[command(flatten)]
    vlm: crate::vlm::VlmArgs,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// The T1 rephrasers `sage perturb` can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum RephraserKind {
    /// The deterministic lexicon rules.
    Rule,
    /// A model, with the rules as fallback.
    Vlm,
}

/// Every prior perturbed (all six operators with --all, else one mixture draw), in file
/// order; per-item seeds make the parallel map independent of the thread count.
fn perturb_each<R: Rephraser + Sync>(
    perturber: &Perturber<'_, R>,
    priors: &[sage_prior::Prior],
    args: &PerturbArgs,
    weights: &Weights,
    bar: &indicatif::ProgressBar,
) -> Vec<Vec<Result<PerturbedPrior, PerturbError>>> {
    priors
        .par_iter()
        .map(|p| {
            let r = if args.all {
                perturber.apply_all(p, args.seed)
            } else {
                vec![perturber.sample(p, args.seed, weights)]
            };
            bar.inc(1);
            r
        })
        .collect()
}

fn parse_weights(s: &str) -> Result<Weights, String> {
    s.parse::<Weights>().map_err(|e| e.to_string())
}

/// Runs `sage perturb`.
#[allow(clippy::needless_pass_by_value)] // every subcommand's `run` takes its args by value
pub fn run(args: PerturbArgs) -> anyhow::Result<Outcome> {
    crate::outputs::refuse_input_as_output("--out", &args.out, &[&args.priors, &args.graph], &[])?;
    let started = Instant::now();
    let priors = sage_prior::read_priors(&args.priors)?;
    let graph = load_graph(&args.graph, args.format)?;
    let config = PerturbConfig {
        hardness: args.hardness,
        ..PerturbConfig::default()
    };
    let weights = args.weights.unwrap_or_default();
    // The model behind `--rephraser vlm`; its cache and run log go next to OUT.
    let model = match args.rephraser {
        RephraserKind::Rule => None,
        RephraserKind::Vlm => Some(Arc::new(
            args.vlm.build_next_to(&args.out, "--rephraser vlm")?,
        )),
    };
    let bar = progress(priors.len() as u64, "perturb");
    let perturb_started = Instant::now();
    let results = if let Some(vlm) = &model {
        let rephraser =
            crate::vlm::VlmRephraser::new(Arc::clone(vlm), args.vlm.vlm_prompts.as_deref())?;
        let perturber = Perturber::with_parts(
            &graph,
            &priors,
            config,
            &sage_prior::XmlDescriber,
            rephraser,
        )
        .context("invalid settings")?;
        perturb_each(&perturber, &priors, &args, &weights, &bar)
    } else {
        let perturber = Perturber::new(&graph, &priors, config).context("invalid settings")?;
        perturb_each(&perturber, &priors, &args, &weights, &bar)
    };
    bar.finish_and_clear();
    let mut records = Vec::with_capacity(results.len() * if args.all { 6 } else { 1 });
    let mut skipped: BTreeMap<String, usize> = BTreeMap::new();
    // The first reason per operator, for an operator that applies to no prior at all.
    let mut reasons: BTreeMap<String, String> = BTreeMap::new();
    for r in results.into_iter().flatten() {
        match r {
            Ok(rec) => records.push(rec),
            Err(PerturbError::NotApplicable {
                operator, reason, ..
            }) => {
                let key = format!("t{}", operator.k());
                *skipped.entry(key.clone()).or_default() += 1;
                reasons.entry(key).or_insert(reason);
            }
            Err(e) => return Err(e.into()),
        }
    }
    let perturb_secs = perturb_started.elapsed().as_secs_f64();
    sage_perturb::write_perturbed(&args.out, &records)?;
    let mut per_op: BTreeMap<String, usize> = BTreeMap::new();
    for op in DriftOperator::ALL {
        per_op.insert(format!("t{}", op.k()), 0);
    }
    for r in &records {
        *per_op.entry(format!("t{}", r.k)).or_default() += 1;
    }
    // What the model did, when there was one.
    let model_summary = model.as_ref().map(|m| m.summary());
    if args.json {
        print_json(&json!({
            "priors": priors.len(),
            "records": records.len(),
            "per_operator": per_op,
            "skipped_not_applicable": skipped,
            "not_applicable_reasons": reasons,
            "seed": args.seed,
            "weights": weights.as_array(),
            "out": args.out.display().to_string(),
            "seconds": started.elapsed().as_secs_f64(),
            "rephraser": model_summary,
        }))?;
    } else {
        let ops: Vec<String> = per_op.iter().map(|(k, n)| format!("{k}={n}")).collect();
        eprintln!(
            "{} perturbed priors from {} priors ({}) -> {} in {:.2}s ({:.0} perturbed priors/s on {} threads)",
            records.len(),
            priors.len(),
            ops.join(" "),
            args.out.display(),
            started.elapsed().as_secs_f64(),
            records.len() as f64 / perturb_secs.max(1e-9),
            rayon::current_num_threads()
        );
        if !skipped.is_empty() {
            let s: Vec<String> = skipped.iter().map(|(k, n)| format!("{k}={n}")).collect();
            eprintln!("not applicable (skipped): {}", s.join(" "));
        }
        for (k, n) in &skipped {
            if *n == priors.len() {
                eprintln!(
                    "{k} applies to none of the {} priors: {}",
                    priors.len(),
                    reasons.get(k).map_or("", String::as_str)
                );
            }
        }
        if let Some(m) = &model {
            eprintln!("{}", m.summary_line("rephraser", "the rules"));
        }
    }
    Ok(Outcome::Ok)
}
