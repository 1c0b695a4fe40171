//! `sage priors`: build (goal, trajectory) priors from a graph, retrieve them by goal,
//! and measure retrieval under rephrasing. Glue only: the algorithms live in
//! `sage-prior` (and the rephraser in `sage-perturb`).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use sage_explore::{Policy, SimRunSettings, explore_sim_in_memory};
use sage_graph::UiGraph;
use sage_perturb::{RetrievalReport, RuleRephraser, measure_retrieval};
use sage_prior::synth::{SynthConfig, synthetic_app};
use sage_prior::{
    BuildConfig, EnumerateConfig, Retriever, RetrieverConfig, XmlDescriber, build_priors,
};
use serde_json::json;

use crate::util::{Outcome, print_json};

/// Arguments of `sage priors`.
#[derive(Debug, Args)]
#[command(
    long_about = "Build (goal, trajectory) priors from a UI transition graph and retrieve them by goal.\n\n\
A prior is a path of the graph from the app's entry screen to a functional endpoint, each step \
described in words (pre-state, action, post-state), with a goal synthesised from where the path \
ends. Priors are written as priors.jsonl (see docs/formats.md) and retrieved with BM25 over the \
goal and step texts, UI synonyms folded together.",
    after_help = "Examples:\n  sage priors build graph.json --out priors.jsonl\n  \
sage priors build graph.json --out priors.jsonl --max-len 6\n  \
sage priors build ../shared/fixtures/datasets/colorbench/data/graph.json --format colorbench --out cb.jsonl\n  \
sage priors retrieve priors.jsonl --goal \"turn on dark mode\" -k 3\n  \
sage priors measure --apps 20"
)]
pub struct PriorsArgs {
    #[command(subcommand)]
    command: PriorsCommand,
}

#[derive(Debug, Subcommand)]
enum PriorsCommand {
    #[command(about = "Enumerate paths to functional endpoints of GRAPH and write them as priors")]
    Build(BuildArgs),
    #[command(about = "Print the top-k priors for a goal, with BM25 scores")]
    Retrieve(RetrieveArgs),
    #[command(
        about = "Measure how often a rephrased goal retrieves its own prior first, on generated apps"
    )]
    Measure(MeasureArgs),
}

/// The format of a graph file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum GraphFormat {
    /// sage's graph.json.
    Graph,
    /// ColorBench's data/graph.json ({src: {dst: [actions]}}), imported on the fly.
    Colorbench,
}

/// `sage priors build`.
#[derive(Debug, Args)]
#[command(
    long_about = "Enumerate paths from the entry screen of GRAPH to its functional endpoints and write one \
prior per path.\n\n\
Paths are bounded (--max-len steps), cycle-free, never pass through ads, other apps or crash \
screens, and never use Back/Home; each endpoint keeps its --per-endpoint shortest distinct paths. \
The strategy is explained in docs/priors.md.",
    after_help = "Examples:\n  sage priors build graph.json --out priors.jsonl\n  \
sage priors build graph.json --out priors.jsonl --max-len 5 --per-endpoint 2 --json\n  \
sage priors build graph.json --out priors.jsonl --describer vlm --vlm-url http://localhost:8000/v1 --vlm-model qwen2.5-vl"
)]
pub struct BuildArgs {
    /// The graph file.
    graph: PathBuf,
    /// Where to write priors.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// Longest path, in steps.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=64))]
    max_len: u32,
    /// Most distinct paths kept per endpoint.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    per_endpoint: u32,
    /// The format of GRAPH.
    #[arg(long, value_enum, default_value_t = GraphFormat::Graph)]
    format: GraphFormat,
    /// Who writes each prior's goal: `xml` (from the dump's texts, see docs/priors.md)
    /// or `vlm` (a model through the --vlm-* flags, given the app, the steps and the
    /// final screen's name; the xml describer answers whenever the model cannot). Step texts
    /// always come from the dump. The model's answers are cached next to OUT, so a
    /// rerun gives the same goals; fallbacks are logged in vlm_log.jsonl there. The
    /// --vlm-* flags are read only with `vlm`.
    #[arg(long, value_enum, default_value_t = DescriberKind::Xml)]
    describer: DescriberKind,
    #[command(flatten)]
    vlm: crate::vlm::VlmArgs,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// The describers `sage priors build` can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum DescriberKind {
    /// Goals from the dump's texts.
    Xml,
    /// Goals written by a model, the xml describer as fallback.
    Vlm,
}

/// `sage priors retrieve`.
#[derive(Debug, Args)]
#[command(
    long_about = "Print the top-k priors of a priors.jsonl file for a goal, best first, with BM25 scores.",
    after_help = "Examples:\n  sage priors retrieve priors.jsonl --goal \"open notification settings\"\n  \
sage priors retrieve priors.jsonl --goal \"打开设置\" -k 10 --json"
)]
pub struct RetrieveArgs {
    /// The priors file.
    priors: PathBuf,
    /// The goal to look up.
    #[arg(long)]
    goal: String,
    /// How many priors to return.
    #[arg(short = 'k', default_value_t = 5)]
    k: usize,
    /// Do not fold UI synonyms (plain BM25).
    #[arg(long)]
    no_synonyms: bool,
    /// Print JSON (hits with id, score, goal and the prior) on stdout.
    #[arg(long)]
    json: bool,
}

/// `sage priors measure`.
#[derive(Debug, Args)]
#[command(
    long_about = "Measure retrieval under rephrasing on generated apps.\n\n\
For each of --apps synthetic apps (sage_prior::synth, deterministic in the seed), or each of \
--explore generated simulator apps explored by SAGE (sim:gen:1..=N, 600 steps, seed 1), or each \
--graph file, priors are built and indexed; each prior's goal is reworded by the rule-based \
rephraser (the T1 stream of --seed) and looked up among the priors of its app.\n\n\
Several paths to one endpoint share its goal text, so three figures are reported, per app, \
pooled over all queries and as the mean over apps:\n  \
strict      the first hit is the very prior the query came from\n  \
tie-aware   no prior scores higher than it (competition ranking; priors with identical goals \
score identically)\n  \
goal-level  the first hit has the prior's goal\n\
plus the top-k goal-level rate and the MRR, for BM25 with synonym folding (the default \
retriever) and plain BM25.",
    after_help = "Examples:\n  sage priors measure --apps 20\n  \
sage priors measure --apps 20 --seed 7 --json\n  \
sage priors measure --explore 20\n  \
sage priors measure --graph runs/sage7/graph.json --graph runs/sage8/graph.json"
)]
pub struct MeasureArgs {
    /// Number of generated synthetic apps.
    #[arg(long, default_value_t = 20)]
    apps: u64,
    /// Explore this many generated simulator apps (sim:gen:1..=N, SAGE policy, 600 steps,
    /// seed 1) and measure on their graphs instead of synthetic apps.
    #[arg(long, value_name = "N", conflicts_with = "graphs")]
    explore: Option<u64>,
    /// Run seed (synthetic apps use seeds 0..apps; rephrasing uses this).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Measure on these graph.json files (e.g. explored simulated apps) instead of
    /// synthetic apps; repeatable.
    #[arg(long = "graph")]
    graphs: Vec<PathBuf>,
    /// k for the top-k figure.
    #[arg(short = 'k', default_value_t = 5)]
    k: usize,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Loads a graph in `format`.
pub fn load_graph(path: &Path, format: GraphFormat) -> anyhow::Result<UiGraph> {
    match format {
        GraphFormat::Graph => {
            UiGraph::load(path).with_context(|| format!("cannot load graph {}", path.display()))
        }
        GraphFormat::Colorbench => Ok(sage_prior::read_colorbench(path)
            .with_context(|| format!("cannot import ColorBench graph {}", path.display()))?
            .0),
    }
}

/// Runs `sage priors`.
pub fn run(args: PriorsArgs) -> anyhow::Result<Outcome> {
    match args.command {
        PriorsCommand::Build(a) => build(&a),
        PriorsCommand::Retrieve(a) => retrieve(&a),
        PriorsCommand::Measure(a) => measure(&a),
    }
}

fn build(a: &BuildArgs) -> anyhow::Result<Outcome> {
    crate::outputs::refuse_input_as_output("--out", &a.out, &[&a.graph], &[])?;
    let started = Instant::now();
    // The model behind `--describer vlm` (built first: a missing endpoint is an error
    // before any work); its cache and run log go next to OUT.
    let model = match a.describer {
        DescriberKind::Xml => None,
        DescriberKind::Vlm => Some(Arc::new(a.vlm.build_next_to(&a.out, "--describer vlm")?)),
    };
    let graph = load_graph(&a.graph, a.format)?;
    let config = BuildConfig {
        enumerate: EnumerateConfig {
            max_len: a.max_len as usize,
            paths_per_endpoint: a.per_endpoint as usize,
            ..EnumerateConfig::default()
        },
        graph_name: a
            .graph
            .file_name()
            .map_or_else(String::new, |f| f.to_string_lossy().into_owned()),
    };
    let priors = if let Some(vlm) = &model {
        let describer = crate::vlm::VlmDescriber::new(
            Arc::clone(vlm),
            &graph.app,
            a.vlm.vlm_prompts.as_deref(),
        )?;
        build_priors(&graph, &describer, &config)
    } else {
        build_priors(&graph, &XmlDescriber, &config)
    }
    .with_context(|| format!("cannot build priors from {}", a.graph.display()))?;
    sage_prior::write_priors(&a.out, &priors)?;
    let endpoints: std::collections::HashSet<_> = priors
        .iter()
        .filter_map(sage_prior::Prior::endpoint)
        .collect();
    let steps: usize = priors.iter().map(|p| p.steps.len()).sum();
    let secs = started.elapsed().as_secs_f64();
    let entry = sage_explore::entry_of(&graph).ok();
    if a.json {
        print_json(&json!({
            "graph": a.graph.display().to_string(),
            "entry": entry.as_ref().map(|e| json!({
                "screen": e.screen,
                "recorded": graph.entry.is_some(),
                "overlays": e.overlays.iter().map(|o| json!({
                    "screen": o.screen, "kind": o.kind.as_str(), "dismissed_by": o.action.kind(),
                })).collect::<Vec<_>>(),
            })),
            "out": a.out.display().to_string(),
            "screens": graph.screen_count(),
            "transitions": graph.transition_count(),
            "priors": priors.len(),
            "endpoints": endpoints.len(),
            "mean_steps": if priors.is_empty() { 0.0 } else { steps as f64 / priors.len() as f64 },
            "seconds": secs,
            "describer": model.as_ref().map(|m| m.summary()),
        }))?;
    } else {
        eprintln!(
            "{} priors to {} endpoints ({} screens, {} transitions, mean {:.2} steps) -> {} in {:.2}s",
            priors.len(),
            endpoints.len(),
            graph.screen_count(),
            graph.transition_count(),
            if priors.is_empty() {
                0.0
            } else {
                steps as f64 / priors.len() as f64
            },
            a.out.display(),
            secs
        );
        if let Some(e) = entry.as_ref().filter(|e| !e.overlays.is_empty()) {
            let list: Vec<String> = e
                .overlays
                .iter()
                .map(|o| format!("{} {} (dismissed by {})", o.screen, o.kind, o.action.kind()))
                .collect();
            eprintln!(
                "entry screen {} after launch overlays {}",
                e.screen,
                list.join(", ")
            );
        }
        if let Some(m) = &model {
            eprintln!("{}", m.summary_line("describer", "the xml describer"));
        }
    }
    if priors.is_empty() {
        eprintln!(
            "sage: no prior from {}: {}",
            a.graph.display(),
            sage_prior::why_no_priors(&graph)
        );
        return Ok(Outcome::Failed);
    }
    Ok(Outcome::Ok)
}

fn retrieve(a: &RetrieveArgs) -> anyhow::Result<Outcome> {
    let priors = sage_prior::read_priors(&a.priors)?;
    let config = RetrieverConfig {
        synonyms: !a.no_synonyms,
        ..RetrieverConfig::default()
    };
    let retriever = Retriever::with_config(&priors, config);
    let hits = retriever.search(&a.goal, a.k);
    if a.json {
        let hits: Vec<_> = hits
            .iter()
            .map(|h| json!({"score": h.score, "id": h.id, "goal": priors[h.index].goal, "prior": priors[h.index]}))
            .collect();
        print_json(&json!({"goal": a.goal, "k": a.k, "hits": hits}))?;
    } else if hits.is_empty() {
        println!("no prior shares a word with {:?}", a.goal);
    } else {
        for (rank, h) in hits.iter().enumerate() {
            let p = &priors[h.index];
            println!("{:>2}. {:>7.3}  {}  {}", rank + 1, h.score, h.id, p.goal);
            for line in p.text.lines() {
                println!("             {line}");
            }
        }
    }
    Ok(Outcome::Ok)
}

/// Where `sage priors measure` takes its graphs from.
enum Source<'a> {
    Synthetic(u64),
    Explored(u64),
    File(&'a PathBuf),
}

impl Source<'_> {
    fn name(&self) -> String {
        match self {
            Source::Synthetic(seed) => format!("synth:{seed}"),
            Source::Explored(seed) => format!("sim:gen:{seed}"),
            Source::File(p) => p.display().to_string(),
        }
    }

    fn graph(&self) -> anyhow::Result<UiGraph> {
        match self {
            Source::Synthetic(seed) => Ok(synthetic_app(*seed, &SynthConfig::default())),
            Source::Explored(seed) => {
                let app = sage_explore::generate(*seed, sage_explore::DEFAULT_SCREENS)
                    .with_context(|| format!("cannot generate sim:gen:{seed}"))?;
                let settings = SimRunSettings::new(Policy::Sage, 1, 600);
                let (explorer, _) = explore_sim_in_memory(Arc::new(app), &settings)
                    .with_context(|| format!("cannot explore sim:gen:{seed}"))?;
                Ok(explorer.session().graph.clone())
            }
            Source::File(path) => load_graph(path, GraphFormat::Graph),
        }
    }
}

/// The mean over apps of each rate (apps without queries left out).
fn mean_rates(reports: &[&RetrievalReport]) -> serde_json::Value {
    let with: Vec<_> = reports.iter().filter(|r| r.queries > 0).collect();
    let n = with.len().max(1) as f64;
    let mean = |f: &dyn Fn(&RetrievalReport) -> f64| with.iter().map(|r| f(r)).sum::<f64>() / n;
    json!({
        "apps": with.len(),
        "strict": mean(&RetrievalReport::top1_exact_rate),
        "strict_ceiling": mean(&RetrievalReport::strict_ceiling),
        "tie_aware": mean(&RetrievalReport::top1_tied_rate),
        "goal_level": mean(&RetrievalReport::top1_rate),
        "top_k": mean(&RetrievalReport::topk_rate),
        "mrr": mean(&|r| r.mrr),
    })
}

fn pct(v: &serde_json::Value, key: &str) -> f64 {
    100.0 * v[key].as_f64().unwrap_or(0.0)
}

fn measure(a: &MeasureArgs) -> anyhow::Result<Outcome> {
    let started = Instant::now();
    let rephraser = RuleRephraser::default();
    let sources: Vec<Source> = if let Some(n) = a.explore {
        (1..=n).map(Source::Explored).collect()
    } else if a.graphs.is_empty() {
        (0..a.apps).map(Source::Synthetic).collect()
    } else {
        a.graphs.iter().map(Source::File).collect()
    };
    let mut with = RetrievalReport::default();
    let mut without = RetrievalReport::default();
    let mut per_app: Vec<(String, RetrievalReport, RetrievalReport)> = Vec::new();
    for source in &sources {
        let graph = source.graph()?;
        let priors = build_priors(&graph, &XmlDescriber, &BuildConfig::default())?;
        let r = Retriever::new(&priors);
        let w = measure_retrieval(&priors, &r, &rephraser, a.seed, a.k);
        let plain = Retriever::with_config(
            &priors,
            RetrieverConfig {
                synonyms: false,
                ..RetrieverConfig::default()
            },
        );
        let p = measure_retrieval(&priors, &plain, &rephraser, a.seed, a.k);
        with.merge(&w);
        without.merge(&p);
        per_app.push((source.name(), w, p));
    }
    let mean_with = mean_rates(&per_app.iter().map(|(_, w, _)| w).collect::<Vec<_>>());
    let mean_without = mean_rates(&per_app.iter().map(|(_, _, p)| p).collect::<Vec<_>>());
    let secs = started.elapsed().as_secs_f64();
    if a.json {
        let apps: Vec<_> = per_app
            .iter()
            .map(|(name, w, p)| json!({"app": name, "synonyms": w, "plain_bm25": p}))
            .collect();
        print_json(&json!({
            "apps": sources.len(),
            "seed": a.seed,
            "per_app": apps,
            "synonyms": with,
            "synonyms_mean": mean_with,
            "plain_bm25": without,
            "plain_bm25_mean": mean_without,
            "top1_rate": with.top1_rate(),
            "top1_tied_rate": with.top1_tied_rate(),
            "top1_exact_rate": with.top1_exact_rate(),
            "seconds": secs,
        }))?;
    } else {
        println!(
            "retrieval under rephrasing, BM25 + synonyms (top-1: strict = the same prior, \
tie-aware = none scores higher, goal-level = a prior of its goal; goals = distinct goal texts)"
        );
        println!(
            "{:<28} {:>7} {:>7} {:>7} {:>9} {:>10} {:>6} {:>6}",
            "app",
            "queries",
            "goals",
            "strict",
            "tie-aware",
            "goal-level",
            format!("top-{}", a.k),
            "MRR"
        );
        let row = |name: &str, r: &RetrievalReport| {
            println!(
                "{name:<28} {:>7} {:>7} {:>6.1}% {:>8.1}% {:>9.1}% {:>5.1}% {:>6.3}",
                r.queries,
                r.goals,
                100.0 * r.top1_exact_rate(),
                100.0 * r.top1_tied_rate(),
                100.0 * r.top1_rate(),
                100.0 * r.topk_rate(),
                r.mrr
            );
        };
        for (name, w, _) in &per_app {
            row(name, w);
        }
        row(&format!("pooled ({} apps)", sources.len()), &with);
        for (label, m) in [
            ("BM25 + synonyms", &mean_with),
            ("plain BM25", &mean_without),
        ] {
            println!(
                "{label:<16} mean over {} apps: strict {:.1}% (at most {:.1}%), tie-aware {:.1}%, goal-level {:.1}%, top-{} {:.1}%, MRR {:.3}",
                m["apps"],
                pct(m, "strict"),
                pct(m, "strict_ceiling"),
                pct(m, "tie_aware"),
                pct(m, "goal_level"),
                a.k,
                pct(m, "top_k"),
                m["mrr"].as_f64().unwrap_or(0.0)
            );
        }
        println!(
            "plain BM25       pooled: strict {:.1}%, tie-aware {:.1}%, goal-level {:.1}%",
            100.0 * without.top1_exact_rate(),
            100.0 * without.top1_tied_rate(),
            100.0 * without.top1_rate()
        );
        println!("({secs:.2}s)");
    }
    Ok(Outcome::Ok)
}
