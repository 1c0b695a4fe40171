//! `sage eval online-suite`: the online table measured on many generated apps at once.
//!
//! Per app `sim:gen:SEED` (seeds `1..=apps`): explore v1 with SAGE (XML-only dedup),
//! drift it into v2 (`sage sim drift` with the run seed), build priors from the v1 graph
//! and evaluate every agent online on v2 under every condition; then pool the episodes
//! of all apps per agent, so the gains and their paired bootstrap intervals rest on all
//! tasks together.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use sage_eval::{OnlineConfig, OnlineReport, ReferenceAgent, evaluate_online};
use sage_explore::{DEFAULT_SCREENS, DriftSettings, Policy, SimRunSettings, explore_sim};

use super::{AgentChoice, bootstrap_config, parse_agent};
use crate::util::{Outcome, print_json, progress};

/// Arguments of `sage eval online-suite`.
#[derive(Debug, clap::Args)]
pub(super) struct OnlineSuiteArgs {
    /// Number of generated apps (`sim:gen:1` ... `sim:gen:N`).
    #[arg(long, default_value_t = 10)]
    apps: u64,
    /// SAGE exploration steps on each v1.
    #[arg(long, default_value_t = 600)]
    steps: u64,
    /// Most tasks per app.
    #[arg(long, default_value_t = 50)]
    tasks: usize,
    /// Run seed (exploration, drift, task draw, perturbation, devices, bootstrap).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Agents, comma-separated (no-prior, blind-follow, gated, vlm: a model through the
    /// --vlm-* flags, which needs --out; learned: a model of `sage learn train`, see
    /// --model).
    #[arg(long, value_delimiter = ',', default_value = "blind-follow,gated")]
    agents: Vec<String>,
    #[command(flatten)]
    vlm: crate::vlm::AgentVlmArgs,
    #[command(flatten)]
    learned: crate::cmd_learn::LearnedModelArgs,
    /// The model's response cache and vlm_log.jsonl (needed with the vlm agent).
    #[arg(long, value_name = "DIR")]
    out: Option<std::path::PathBuf>,
    /// Most actions per episode.
    #[arg(long, default_value_t = 15)]
    max_steps: usize,
    /// Bootstrap replicates for the pooled gains' intervals (0: none).
    #[arg(long, default_value_t = sage_eval::DEFAULT_B)]
    bootstrap: usize,
    /// Print one JSON object (per-app and pooled reports, without episodes) on stdout.
    #[arg(long)]
    json: bool,
}

/// Condition columns of the table after `None`.
const COLUMNS: [(&str, &str); 7] = [
    ("correct", "Correct"),
    ("local", "Local"),
    ("noise", "Noise"),
    ("omit", "Omit"),
    ("rewrite", "Rewrite"),
    ("other", "Other"),
    ("retrieved", "Retrieved"),
];

fn agents(names: &[String]) -> anyhow::Result<Vec<AgentChoice>> {
    let mut out = Vec::new();
    for n in names {
        let a = parse_agent(n).map_err(|e| anyhow::anyhow!("--agents: {e}"))?;
        anyhow::ensure!(
            a != AgentChoice::Reference(ReferenceAgent::Oracle),
            "--agents: oracle answers from the targets of a test set and cannot act online"
        );
        if !out.contains(&a) {
            out.push(a);
        }
    }
    anyhow::ensure!(!out.is_empty(), "--agents: name at least one agent");
    Ok(out)
}

fn row(label: &str, r: &OnlineReport, intervals: bool) -> String {
    let none = r
        .success
        .get("none")
        .map_or_else(|| "-".to_string(), |v| format!("{:.1}", v * 100.0));
    let cells: Vec<String> = COLUMNS
        .iter()
        .map(|(c, _)| {
            let iv = intervals
                .then(|| r.intervals.as_ref().and_then(|i| i.per_condition.get(*c)))
                .flatten();
            match (r.gain.get(*c), iv) {
                (None, _) => "-".to_string(),
                (Some(v), None) => format!("{:+.1}", v * 100.0),
                (Some(v), Some(i)) => format!(
                    "{:+.1} [{:+.1}, {:+.1}]",
                    v * 100.0,
                    i.lo * 100.0,
                    i.hi * 100.0
                ),
            }
        })
        .collect();
    format!(
        "| {label} ({}) | {} | {none} | {} |\n",
        r.tasks.len(),
        r.agent,
        cells.join(" | ")
    )
}

pub(super) fn run(a: &OnlineSuiteArgs) -> anyhow::Result<Outcome> {
    anyhow::ensure!(a.apps >= 1, "--apps must be at least 1");
    anyhow::ensure!(a.steps >= 1, "--steps must be at least 1");
    let agents = agents(&a.agents)?;
    // The model behind the vlm agent: one for every app and episode.
    let model = a.vlm.online_model(
        agents.contains(&AgentChoice::Vlm),
        a.out.as_deref(),
        "--agents vlm",
    )?;
    // The learned agent: one model for every app and episode.
    let learned = if agents.contains(&AgentChoice::Learned) {
        Some(a.learned.agent()?)
    } else {
        None
    };
    for agent in agents.iter().filter(|x| **x != AgentChoice::Learned) {
        // Fail on an agent that cannot be built before any work.
        drop(agent.build_online(model.as_ref(), &a.vlm)?);
    }
    let start = Instant::now();
    let cfg = OnlineConfig {
        tasks: a.tasks,
        step_limit: a.max_steps,
        seed: a.seed,
        // Per-app reports carry no intervals: the pooled ones are the result.
        bootstrap: bootstrap_config(0, a.seed, false),
    };
    let bar = progress(a.apps, "apps");
    let mut per_app: Vec<Vec<(String, OnlineReport)>> = vec![Vec::new(); agents.len()];
    let mut table = String::new();
    for app_seed in 1..=a.apps {
        let name = format!("gen:{app_seed}");
        let v1 = sage_explore::generate(app_seed, DEFAULT_SCREENS)
            .with_context(|| format!("generating sim:{name}"))?;
        let (v2, _) = sage_explore::drift(&v1, a.seed, &DriftSettings::default())
            .with_context(|| format!("drifting sim:{name}"))?;
        let v2 = Arc::new(v2);
        let settings = SimRunSettings::new(Policy::Sage, a.seed, a.steps);
        let cli = serde_json::json!({"command": "sage eval online-suite", "app": name});
        let (ex, _) = explore_sim(Arc::new(v1), &settings, None, None, &cli, &mut |_| {})
            .with_context(|| format!("exploring sim:{name}"))?;
        let graph = &ex.session().graph;
        let priors = sage_prior::build_priors(
            graph,
            &sage_prior::XmlDescriber,
            &sage_prior::BuildConfig::default(),
        )
        .with_context(|| format!("priors of sim:{name}"))?;
        if priors.is_empty() {
            eprintln!("sim:{name}: no priors from its v1 graph; skipped");
            bar.inc(1);
            continue;
        }
        let perturber =
            sage_perturb::Perturber::new(graph, &priors, sage_perturb::PerturbConfig::default())?;
        for (k, agent) in agents.iter().enumerate() {
            // Built once above, so building again succeeds.
            let mut make = || -> Box<dyn sage_eval::Agent> {
                if let (AgentChoice::Learned, Some(l)) = (agent, &learned) {
                    return Box::new(l.clone());
                }
                agent
                    .build_online(model.as_ref(), &a.vlm)
                    .unwrap_or_else(|_| ReferenceAgent::NoPrior.build(&[]))
            };
            let report = match evaluate_online(
                &sage_eval::OnlineSetup {
                    app_v2: &v2,
                    graph_v1: graph,
                    priors: &priors,
                    perturber: &perturber,
                    describer: &sage_prior::XmlDescriber,
                },
                &mut make,
                &cfg,
                |_, _| {},
            ) {
                Ok(r) => r,
                Err(why @ sage_eval::EvalError::NoOnlineTask) => {
                    eprintln!("sim:{name}: {why}; skipped");
                    break;
                }
                Err(e) => {
                    return Err(e).with_context(|| format!("online evaluation on sim:{name}"));
                }
            };
            table.push_str(&row(&name, &report, false));
            per_app[k].push((name.clone(), report));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let boot = bootstrap_config(a.bootstrap, a.seed, false);
    let mut pooled = Vec::new();
    for runs in &per_app {
        if runs.is_empty() {
            continue;
        }
        pooled.push(OnlineReport::pool(runs, boot)?);
    }
    anyhow::ensure!(!pooled.is_empty(), "no app gave an online task");
    let seconds = start.elapsed().as_secs_f64();
    eprintln!(
        "{} apps, {} agents, {} tasks pooled in {seconds:.1} s",
        a.apps,
        pooled.len(),
        pooled[0].tasks.len()
    );
    if let Some(m) = &model {
        eprintln!("{}", m.summary_line("vlm agent", "no-prior"));
    }
    if a.json {
        let strip = |r: &OnlineReport| {
            let mut v = r.to_json();
            if let Some(o) = v.as_object_mut() {
                o.remove("episodes");
            }
            v
        };
        let apps: Vec<serde_json::Value> = per_app
            .iter()
            .flatten()
            .map(|(n, r)| serde_json::json!({"app": n, "report": strip(r)}))
            .collect();
        let pooled: Vec<serde_json::Value> = pooled.iter().map(strip).collect();
        print_json(&serde_json::json!({
            "apps": apps,
            "pooled": pooled,
            "seconds": seconds,
            "model": model.as_ref().map(|m| m.summary()),
        }))?;
    } else {
        let titles: Vec<&str> = COLUMNS.iter().map(|(_, t)| *t).collect();
        let header = format!(
            "| App (tasks) | Agent | None | {} |\n|---|---|---:|{}\n",
            titles.join(" | "),
            "---:|".repeat(titles.len())
        );
        println!(
            "# Online suite: {} generated apps, {} v1 steps, seed {}\n\nSuccess without a prior (%), then the gain of each condition over it (points).\n\n## Per app\n\n{header}{table}\n## Pooled over all tasks (95 % paired bootstrap intervals, B = {}, tasks resampled)\n\n{header}{}",
            a.apps,
            a.steps,
            a.seed,
            a.bootstrap,
            pooled
                .iter()
                .map(|r| row("all", r, true))
                .collect::<String>()
        );
    }
    Ok(Outcome::Ok)
}
