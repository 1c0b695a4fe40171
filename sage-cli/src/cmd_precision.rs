//! `sage explore precision`: dedup precision and recall of SAGE runs on generated apps,
//! per visual judge, against the simulator's truth.

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, bail};
use rayon::prelude::*;
use sage_explore::{Policy, SimRunReport, SimRunSettings, explore_sim, generate_as};
use serde_json::json;

use crate::util::{Outcome, print_json, progress};

/// The long help of `sage explore precision`.
pub const LONG_ABOUT: &str = "\
Run the SAGE explorer on the generated apps sim:gen:1..N and measure, for each visual \
judge, the pairwise dedup precision and recall over all in-app observations against \
the simulator's truth (docs/explorer.md, \"The yardstick\").

Judges: `xml` (no screenshots: structure alone), `phash` (screenshots, the 256-bit \
perceptual hash), `layout` (screenshots, the layout signature: the default with \
screenshots). See docs/graph.md, \"The visual judge\".";

/// Arguments of `sage explore precision`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  sage explore precision --apps 10 --steps 600 --judge xml,phash,layout\n  sage explore precision --apps 10 --screens 400 --archetype mixed --judge xml,layout"
)]
pub struct PrecisionArgs {
    /// Number of generated apps (seeds 1..=N).
    #[arg(long, default_value_t = 10)]
    apps: u64,
    /// Steps per run.
    #[arg(long, default_value_t = 600)]
    steps: u64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    shape: crate::cmd_explore::AppShape,
    /// Judges to measure (comma-separated): xml, phash, layout.
    #[arg(long, value_delimiter = ',', value_parser = parse_judge, default_value = "xml,phash,layout")]
    judge: Vec<String>,
    /// tau_xml of the dedup (the structural threshold; docs/graph.md).
    #[arg(long, default_value_t = sage_graph::DEFAULT_TAU_XML)]
    tau: f64,
    /// Also list each run's worst false merges: graph screens that hold observations
    /// of several truth screens, with the truth screens and their observation counts.
    #[arg(long)]
    false_merges: bool,
    /// Print the rows as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_judge(s: &str) -> Result<String, String> {
    match s {
        "xml" | "phash" | "layout" => Ok(s.to_string()),
        _ => Err(format!(
            "unknown judge {s:?}: expected xml, phash or layout"
        )),
    }
}

/// The figures of one judge over all apps (a row of the summary table and of `--json`).
#[derive(serde::Serialize)]
struct JudgeSummary {
    judge: String,
    apps: usize,
    mean_precision: f64,
    min_precision: f64,
    mean_recall: f64,
    min_recall: f64,
    mean_unique_screens: f64,
    mean_truth_screens_visited: f64,
}

/// The run settings of one judge: `xml` runs without screenshots.
fn settings(judge: &str, seed: u64, steps: u64, tau: f64) -> SimRunSettings {
    let mut s = SimRunSettings::new(Policy::Sage, seed, steps);
    s.tau_xml = tau;
    if judge != "xml" {
        s.screenshots = true;
        s.judge = Some(judge.to_string());
    }
    s
}

/// Runs `sage explore precision`.
pub fn run(p: &PrecisionArgs) -> anyhow::Result<Outcome> {
    if p.apps == 0 || p.steps == 0 || p.judge.is_empty() {
        bail!("--apps and --steps must be at least 1, --judge must name a judge");
    }
    if !(0.0..=1.0).contains(&p.tau) {
        bail!("--tau must be between 0 and 1, got {}", p.tau);
    }
    let jobs: Vec<(u64, &str)> = (1..=p.apps)
        .flat_map(|a| p.judge.iter().map(move |j| (a, j.as_str())))
        .collect();
    let bar = progress(jobs.len() as u64, "runs");
    let started = Instant::now();
    let rows: Vec<(u64, &str, SimRunReport)> = jobs
        .par_iter()
        .map(|&(a, j)| {
            let kind = p.shape.archetype.of(a);
            let app = generate_as(a, p.shape.screens, kind)
                .with_context(|| format!("generating app {a} ({kind})"))?;
            let (_, report) = explore_sim(
                Arc::new(app),
                &settings(j, p.seed, p.steps, p.tau),
                None,
                None,
                &json!(null),
                &mut |_| {},
            )
            .with_context(|| format!("app {a}, judge {j}"))?;
            bar.inc(1);
            Ok((a, j, report))
        })
        .collect::<anyhow::Result<_>>()?;
    bar.finish_and_clear();
    let summary: Vec<JudgeSummary> = p
        .judge
        .iter()
        .map(|j| {
            let mine: Vec<&SimRunReport> = rows
                .iter()
                .filter(|(_, x, _)| x == j)
                .map(|(_, _, r)| r)
                .collect();
            let n = mine.len().max(1) as f64;
            let mean = |f: fn(&SimRunReport) -> f64| mine.iter().map(|r| f(r)).sum::<f64>() / n;
            let min = |f: fn(&SimRunReport) -> f64| mine.iter().map(|r| f(r)).fold(1.0, f64::min);
            JudgeSummary {
                judge: j.clone(),
                apps: mine.len(),
                mean_precision: mean(|r| r.dedup.precision),
                min_precision: min(|r| r.dedup.precision),
                mean_recall: mean(|r| r.dedup.recall),
                min_recall: min(|r| r.dedup.recall),
                mean_unique_screens: mean(|r| r.unique_screens as f64),
                mean_truth_screens_visited: mean(|r| r.truth_screens_visited as f64),
            }
        })
        .collect();
    if p.json {
        let runs: Vec<_> = rows
            .iter()
            .map(|(a, j, r)| {
                json!({
                    "app": a,
                    "judge": j,
                    "observations": r.dedup.observations,
                    "unique_screens": r.unique_screens,
                    "truth_screens_visited": r.truth_screens_visited,
                    "dedup_precision": r.dedup.precision,
                    "dedup_recall": r.dedup.recall,
                    "false_merges": if p.false_merges { json!(r.false_merges) } else { json!(null) },
                })
            })
            .collect();
        print_json(&json!({
            "steps": p.steps,
            "seed": p.seed,
            "tau": p.tau,
            "runs": runs,
            "summary": summary,
        }))?;
        return Ok(Outcome::Ok);
    }
    println!("| app | judge | observations | truth visited | unique screens | dedup P | dedup R |");
    println!("|---|---|---|---|---|---|---|");
    for (a, j, r) in &rows {
        println!(
            "| {a} | {j} | {} | {} | {} | {:.3} | {:.3} |",
            r.dedup.observations,
            r.truth_screens_visited,
            r.unique_screens,
            r.dedup.precision,
            r.dedup.recall
        );
    }
    if p.false_merges {
        for (a, j, r) in &rows {
            if r.false_merges.is_empty() {
                continue;
            }
            println!();
            println!(
                "False merges, app {a}, judge {j} (screen: wrong pairs: truth screen x observations):"
            );
            for f in &r.false_merges {
                let truths: Vec<String> =
                    f.truth.iter().map(|(t, c)| format!("{t} x{c}")).collect();
                println!(
                    "  s{}: {}: {}",
                    f.screen.0,
                    f.wrong_pairs,
                    truths.join(", ")
                );
            }
        }
    }
    println!();
    println!(
        "| judge | apps | dedup P (mean / min) | dedup R (mean / min) | mean unique screens | mean truth visited |"
    );
    println!("|---|---|---|---|---|---|");
    for s in &summary {
        println!(
            "| {} | {} | {:.3} / {:.3} | {:.3} / {:.3} | {:.1} | {:.1} |",
            s.judge,
            s.apps,
            s.mean_precision,
            s.min_precision,
            s.mean_recall,
            s.min_recall,
            s.mean_unique_screens,
            s.mean_truth_screens_visited,
        );
    }
    println!();
    println!(
        "{} runs of {} steps ({} screens, archetype {}, seed {}) in {:.1}s",
        rows.len(),
        p.steps,
        p.shape.screens,
        p.shape.archetype.name(),
        p.seed,
        started.elapsed().as_secs_f64()
    );
    Ok(Outcome::Ok)
}
