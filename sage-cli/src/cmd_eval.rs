//! `sage eval`: run reference agents, score predictions offline, compare two systems,
//! assemble a cross-dataset matrix, and evaluate agents online on the simulator.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context as _;
use sage_eval::{
    Agent, BootstrapConfig, CompareReport, CrossMatrix, DEFAULT_B, MatcherPreset, MatrixMetric,
    OfflineReport, ReferenceAgent, Resample, ScreenElements, TestSample, read_predictions,
    read_test_samples, run_agent, score_with_elements,
};

use crate::util::{Outcome, print_json, progress};

mod suite;

/// Arguments of `sage eval`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Score agents under imperfect priors.\n\n\
`sage eval agent` runs a reference agent (no model needed) on a test set and writes one response per \
sample; `sage eval offline` scores a predictions file (step accuracy per prior condition, the gain Delta \
over no prior, harm rate, reliability Macro-F1, paired bootstrap intervals); `sage eval compare` scores two \
predictions files on the same test set and bounds the difference of their Deltas; `sage eval matrix` \
assembles train -> test report JSONs into one table; `sage eval online` lets an agent act on a simulated \
app version with priors from a graph explored on an older version.",
    after_help = "Examples:\n  \
sage eval agent --agent gated --test data/test/test_samples.jsonl --out gated.jsonl\n  \
sage eval offline --test data/test/test_samples.jsonl --pred gated.jsonl --out reports/gated\n  \
sage eval compare --test data/test/test_samples.jsonl --pred gated.jsonl --pred blind.jsonl --json\n  \
sage eval online --app app_v2.json --graph graph_v1.json --agent gated --tasks 50 --seed 1\n  \
sage eval online --app app_v2.json --graph graph_v1.json --agent vlm --vlm-url http://localhost:8000/v1 --vlm-model qwen2.5-vl --out online-qwen\n  \
sage eval online-suite --apps 10 --steps 600 --tasks 50 --seed 1"
)]
pub struct EvalArgs {
    #[command(subcommand)]
    command: EvalCommand,
}

#[derive(Debug, clap::Subcommand)]
enum EvalCommand {
    /// Run an agent on every test sample and write `preds.jsonl` (`{"id", "response"}` per line).
    Agent(AgentArgs),
    /// Score a predictions file against a test set.
    Offline(OfflineArgs),
    /// Score two predictions files on the same test set and bound the difference of their Deltas.
    Compare(CompareArgs),
    /// Assemble a train -> test matrix from several report JSON files.
    Matrix(MatrixArgs),
    /// Evaluate an agent online on a simulated app v2 with priors from a graph explored
    /// on v1: success rate per prior condition and the gain over no prior.
    Online(OnlineArgs),
    /// The online table on many generated apps: explore each v1, drift it into v2, run
    /// the agents under every condition, and pool the tasks of all apps with intervals.
    OnlineSuite(suite::OnlineSuiteArgs),
}

/// An agent named on the command line. All `--agent` values are parsed here, in one
/// place, so that other agents (a model behind an endpoint) are added as one more arm.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AgentChoice {
    /// One of the reference agents of `sage-eval`.
    Reference(ReferenceAgent),
    /// `vlm`: a model behind an OpenAI-compatible endpoint (`--vlm-url`, `--vlm-model`).
    Vlm,
    /// `learned`: a model trained by `sage learn train` (`--model DIR`).
    Learned,
}

impl AgentChoice {
    /// The agent's name in reports.
    pub fn name(&self) -> String {
        match self {
            AgentChoice::Reference(r) => r.as_str().to_string(),
            AgentChoice::Vlm => "vlm".to_string(),
            AgentChoice::Learned => "learned".to_string(),
        }
    }

    /// Builds the agent for one online episode (no targets exist there); the model
    /// agent needs `model`, built once for the run (see
    /// [`crate::vlm::AgentVlmArgs::online_model`]).
    pub fn build_online(
        &self,
        model: Option<&Arc<crate::vlm::Vlm>>,
        vlm: &crate::vlm::AgentVlmArgs,
    ) -> anyhow::Result<Box<dyn Agent>> {
        match self {
            AgentChoice::Reference(ReferenceAgent::Oracle) => anyhow::bail!(
                "--agent oracle answers from the targets of a test set; online, use no-prior, blind-follow, gated or vlm"
            ),
            AgentChoice::Reference(r) => Ok(r.build(&[])),
            AgentChoice::Vlm => {
                let model = model.context("--agent vlm: no model was set up")?;
                vlm.online_agent(model)
            }
            AgentChoice::Learned => anyhow::bail!(
                "--agent learned is built from --model by `sage eval agent`, `sage eval online` and `sage eval online-suite`"
            ),
        }
    }

    /// Builds the agent for an offline test set `test` (the oracle reads its targets;
    /// the model agent is configured by `vlm` and keeps its cache next to `out`).
    pub fn build_offline(
        &self,
        samples: &[TestSample],
        test: &Path,
        out: &Path,
        vlm: &crate::vlm::AgentVlmArgs,
    ) -> anyhow::Result<OfflineAgent> {
        match self {
            AgentChoice::Reference(r) => Ok((r.build(samples), None)),
            AgentChoice::Vlm => {
                let (agent, model) = vlm.offline_agent(test, out)?;
                Ok((agent, Some(model)))
            }
            AgentChoice::Learned => anyhow::bail!(
                "--agent learned is built from --model by `sage eval agent`, `sage eval online` and `sage eval online-suite`"
            ),
        }
    }
}

/// An agent for a test set, and the model behind it when it is `vlm` (for the run's
/// summary line).
pub type OfflineAgent = (Box<dyn Agent>, Option<Arc<crate::vlm::Vlm>>);

/// `--agent` value parser.
pub fn parse_agent(s: &str) -> Result<AgentChoice, String> {
    if s == "vlm" {
        return Ok(AgentChoice::Vlm);
    }
    if s == "learned" {
        return Ok(AgentChoice::Learned);
    }
    s.parse::<ReferenceAgent>().map(AgentChoice::Reference)
}

fn parse_matcher(s: &str) -> Result<MatcherPreset, String> {
    s.parse()
}

#[derive(Debug, clap::Args)]
struct AgentArgs {
    /// The agent: no-prior, blind-follow, gated, oracle, vlm (a model; see the
    /// --vlm-* flags), or learned (a model of `sage learn train`; see --model).
    #[arg(long, value_parser = parse_agent)]
    agent: AgentChoice,
    #[command(flatten)]
    vlm: crate::vlm::AgentVlmArgs,
    #[command(flatten)]
    learned: crate::cmd_learn::LearnedModelArgs,
    /// The test set, `DIR/test_samples.jsonl` (screens are read relative to DIR).
    #[arg(long)]
    test: PathBuf,
    /// Where to write the predictions (JSONL).
    #[arg(long)]
    out: PathBuf,
}

/// How predictions are scored: shared by `offline` and `compare`.
#[derive(Debug, clap::Args)]
struct ScoringArgs {
    /// Action matching protocol: androidcontrol (Qwen2.5-VL / InfiGUI-R1, the
    /// default), androidcontrol-strict (the same without its empty-text and
    /// zero-length-swipe quirks), androidcontrol-agentcpm (AgentCPM-GUI; reads each
    /// screen's XML for its elements), androidcontrol-14 (OS-Atlas / UI-TARS 14% rule)
    /// or aitw (google-research action_matching.py). See docs/evaluation.md.
    #[arg(long, default_value = "androidcontrol", value_parser = parse_matcher)]
    matcher: MatcherPreset,
    /// Bootstrap replicates for the intervals (0: none).
    #[arg(long, default_value_t = DEFAULT_B)]
    bootstrap: usize,
    /// Resample whole episodes instead of steps.
    #[arg(long)]
    episodes: bool,
    /// Bootstrap seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl ScoringArgs {
    fn bootstrap(&self) -> BootstrapConfig {
        bootstrap_config(self.bootstrap, self.seed, self.episodes)
    }
}

#[derive(Debug, clap::Args)]
struct OfflineArgs {
    /// The test set, `DIR/test_samples.jsonl`.
    #[arg(long)]
    test: PathBuf,
    /// The predictions, `preds.jsonl`.
    #[arg(long)]
    pred: PathBuf,
    #[command(flatten)]
    scoring: ScoringArgs,
    /// Print the report as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Write report.{md,csv,json,tex} into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The system's name in tables (default: the predictions file's stem).
    #[arg(long)]
    name: Option<String>,
    /// Write one JSON line per sample to this file: id, condition, matched, scored,
    /// and why (kind_mismatch, distance, outside_box, text, direction, ...).
    #[arg(long, value_name = "FILE")]
    verdicts: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
struct CompareArgs {
    /// The test set, `DIR/test_samples.jsonl`.
    #[arg(long)]
    test: PathBuf,
    /// Predictions of system A, then of system B (exactly two).
    #[arg(long, num_args = 1, required = true)]
    pred: Vec<PathBuf>,
    #[command(flatten)]
    scoring: ScoringArgs,
    /// Print the comparison as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Write compare.{md,csv,json,tex} into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
struct MatrixArgs {
    /// One run as `TRAIN:TEST:REPORT.json` (a report written by `sage eval offline --out`); repeat.
    #[arg(long, required = true)]
    run: Vec<String>,
    /// The number shown: avg_accuracy, avg_delta or macro_f1.
    #[arg(long, default_value = "avg_accuracy")]
    metric: String,
    /// Print the matrix as JSON.
    #[arg(long)]
    json: bool,
    /// Write matrix.{md,csv,json,tex} into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
struct OnlineArgs {
    /// The app the agent acts on: version 2 (an app.json written by `sage sim drift`).
    #[arg(long)]
    app: PathBuf,
    /// The graph explored on version 1 (graph.json, or its run folder); priors are built
    /// from it and perturbed under each condition.
    #[arg(long)]
    graph: PathBuf,
    /// The agent: no-prior, blind-follow, gated, vlm (a model through the --vlm-*
    /// flags, shown the simulator's screenshot at every step; the no-prior agent
    /// answers the steps it cannot), or learned (a model of `sage learn train`; see
    /// --model).
    #[arg(long, value_parser = parse_agent)]
    agent: AgentChoice,
    #[command(flatten)]
    vlm: crate::vlm::AgentVlmArgs,
    #[command(flatten)]
    learned: crate::cmd_learn::LearnedModelArgs,
    /// Also write the report into DIR (online.json, online.md); with `--agent vlm` the
    /// model's response cache and vlm_log.jsonl go there too (required then).
    #[arg(long, value_name = "DIR", required_if_eq("agent", "vlm"))]
    out: Option<PathBuf>,
    /// Most tasks.
    #[arg(long, default_value_t = 50)]
    tasks: usize,
    /// Run seed (task draw, perturbation, simulated device, bootstrap).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most actions per episode.
    #[arg(long, default_value_t = 15)]
    max_steps: usize,
    /// Bootstrap replicates for the gains' intervals (0: none).
    #[arg(long, default_value_t = DEFAULT_B)]
    bootstrap: usize,
    /// Print the report (episodes included) as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

fn run_online(a: &OnlineArgs) -> anyhow::Result<Outcome> {
    // The model (one for all episodes), then an agent that cannot act online fails
    // before any work.
    let model = a
        .vlm
        .online_model(a.agent == AgentChoice::Vlm, a.out.as_deref(), "--agent vlm")?;
    let learned = if a.agent == AgentChoice::Learned {
        Some(a.learned.agent()?)
    } else {
        drop(a.agent.build_online(model.as_ref(), &a.vlm)?);
        None
    };
    let app = std::sync::Arc::new(sage_explore::SimApp::load(&a.app)?);
    let graph_path = if a.graph.is_dir() {
        a.graph.join("graph.json")
    } else {
        a.graph.clone()
    };
    let graph = sage_graph::UiGraph::load(&graph_path)?;
    let priors = sage_prior::build_priors(
        &graph,
        &sage_prior::XmlDescriber,
        &sage_prior::BuildConfig::default(),
    )?;
    anyhow::ensure!(
        !priors.is_empty(),
        "{}: no priors could be built from this graph",
        graph_path.display()
    );
    let perturber =
        sage_perturb::Perturber::new(&graph, &priors, sage_perturb::PerturbConfig::default())?;
    let cfg = sage_eval::OnlineConfig {
        tasks: a.tasks,
        step_limit: a.max_steps,
        seed: a.seed,
        bootstrap: bootstrap_config(a.bootstrap, a.seed, false),
    };
    let start = std::time::Instant::now();
    let bar = progress(0, "episodes");
    let agent = a.agent.clone();
    // `build_online` succeeded above and is deterministic in the choice.
    let mut make = || -> Box<dyn Agent> {
        if let Some(l) = &learned {
            return Box::new(l.clone());
        }
        agent
            .build_online(model.as_ref(), &a.vlm)
            .unwrap_or_else(|_| ReferenceAgent::NoPrior.build(&[]))
    };
    let report = sage_eval::evaluate_online(
        &sage_eval::OnlineSetup {
            app_v2: &app,
            graph_v1: &graph,
            priors: &priors,
            perturber: &perturber,
            describer: &sage_prior::XmlDescriber,
        },
        &mut make,
        &cfg,
        |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )?;
    bar.finish_and_clear();
    eprintln!(
        "{}: {} episodes on {} tasks in {:.2?}",
        a.agent.name(),
        report.episodes.len(),
        report.tasks.len(),
        start.elapsed()
    );
    if let Some(m) = &model {
        eprintln!("{}", m.summary_line(&report.agent, "no-prior"));
    }
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let json = serde_json::to_string_pretty(&report.to_json())? + "\n";
        sage_graph::write_atomic(&dir.join("online.json"), json.as_bytes())?;
        sage_graph::write_atomic(&dir.join("online.md"), report.to_markdown().as_bytes())?;
    }
    if a.json {
        let mut v = report.to_json();
        if let Some(m) = &model {
            v["model"] = m.summary();
        }
        print_json(&v)?;
    } else {
        print!("{}", report.to_markdown());
    }
    Ok(Outcome::Ok)
}

/// Runs `sage eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<Outcome> {
    match args.command {
        EvalCommand::Agent(a) => run_agent_cmd(&a),
        EvalCommand::Offline(a) => run_offline(&a),
        EvalCommand::Compare(a) => run_compare(&a),
        EvalCommand::Matrix(a) => run_matrix(&a),
        EvalCommand::Online(a) => run_online(&a),
        EvalCommand::OnlineSuite(a) => suite::run(&a),
    }
}

fn dataset_dir(test: &Path) -> PathBuf {
    test.parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

fn load_samples(test: &Path) -> anyhow::Result<Vec<TestSample>> {
    let samples = read_test_samples(test)?;
    anyhow::ensure!(
        !samples.is_empty(),
        "{}: the test set is empty",
        test.display()
    );
    Ok(samples)
}

fn run_agent_cmd(a: &AgentArgs) -> anyhow::Result<Outcome> {
    crate::outputs::refuse_input_as_output("--out", &a.out, &[&a.test], &[])?;
    let samples = load_samples(&a.test)?;
    let (mut agent, model): OfflineAgent = if a.agent == AgentChoice::Learned {
        (Box::new(a.learned.agent()?), None)
    } else {
        a.agent.build_offline(&samples, &a.test, &a.out, &a.vlm)?
    };
    let bar = progress(samples.len() as u64, agent.name());
    let start = std::time::Instant::now();
    let preds = run_agent(agent.as_mut(), &samples, &dataset_dir(&a.test), |i| {
        bar.set_position(i as u64);
    })?;
    bar.finish_and_clear();
    let mut out = String::with_capacity(preds.len() * 300);
    for p in &preds {
        out.push_str(&serde_json::to_string(p)?);
        out.push('\n');
    }
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    sage_graph::write_atomic(&a.out, out.as_bytes())
        .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "{}: {} responses written to {} in {:.2?}",
        a.agent.name(),
        preds.len(),
        a.out.display(),
        start.elapsed()
    );
    if let Some(m) = &model {
        eprintln!("{}", m.summary_line(agent.name(), "no-prior"));
    }
    Ok(Outcome::Ok)
}

fn bootstrap_config(b: usize, seed: u64, episodes: bool) -> BootstrapConfig {
    BootstrapConfig {
        b,
        seed,
        resample: if episodes {
            Resample::Episodes
        } else {
            Resample::Steps
        },
    }
}

fn system_name(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// The element bounds of every screen the samples name, for matchers that compare a
/// click with all of a screen's elements; screens that cannot be read are counted and
/// reported once (their samples fall back to the target's bounds).
fn screen_elements(samples: &[TestSample], test: &Path) -> ScreenElements {
    let dir = dataset_dir(test);
    let mut out = ScreenElements::new();
    let mut failed: Vec<String> = Vec::new();
    for s in samples {
        let xml = &s.input.screen.xml;
        if out.contains_key(xml) || failed.contains(xml) {
            continue;
        }
        let parsed = sage_eval::resolve_inside(&dir, xml)
            .map_err(|e| e.to_string())
            .and_then(|p| sage_graph::Screen::parse_file(&p).map_err(|e| e.to_string()));
        match parsed {
            Ok(screen) => {
                out.insert(xml.clone(), screen.nodes.iter().map(|n| n.bounds).collect());
            }
            Err(e) => {
                if failed.is_empty() {
                    eprintln!(
                        "warning: screen {xml}: {e}; its samples are matched against the \
                         target's bounds only"
                    );
                }
                failed.push(xml.clone());
            }
        }
    }
    if failed.len() > 1 {
        eprintln!(
            "warning: {} screens could not be read (first above)",
            failed.len()
        );
    }
    out
}

fn write_verdicts(path: &Path, scored: &sage_eval::Scored) -> anyhow::Result<()> {
    let mut out = String::with_capacity(scored.verdicts.len() * 160);
    for v in &scored.verdicts {
        out.push_str(&serde_json::to_string(&v.record(&scored.matcher))?);
        out.push('\n');
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    sage_graph::write_atomic(path, out.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn run_offline(a: &OfflineArgs) -> anyhow::Result<Outcome> {
    if let Some(dir) = &a.out {
        crate::outputs::refuse_input_as_output("--out", dir, &[&a.test, &a.pred], &[])?;
        crate::outputs::refuse_inputs_in_output_dir(
            "--out",
            dir,
            &["report.md", "report.csv", "report.json", "report.tex"],
            &[&a.test, &a.pred],
        )?;
    }
    let samples = load_samples(&a.test)?;
    let preds = read_predictions(&a.pred)?;
    let preset = a.scoring.matcher;
    let elements = preset
        .uses_screen_elements()
        .then(|| screen_elements(&samples, &a.test));
    let scored = score_with_elements(&samples, &preds, preset, elements.as_ref())?;
    if let Some(path) = &a.verdicts {
        write_verdicts(path, &scored)?;
        eprintln!("verdicts written to {}", path.display());
    }
    let cfg = a.scoring.bootstrap();
    let name = a.name.clone().unwrap_or_else(|| system_name(&a.pred));
    let report = OfflineReport::new(&name, &scored, &cfg);
    if let Some(dir) = &a.out {
        report.write_dir(dir)?;
        eprintln!("report written to {}", dir.display());
    }
    if a.json {
        print_json(&report.to_json())?;
    } else {
        print!("{}", report.to_markdown());
    }
    Ok(Outcome::Ok)
}

fn run_compare(a: &CompareArgs) -> anyhow::Result<Outcome> {
    anyhow::ensure!(
        a.pred.len() == 2,
        "`sage eval compare` takes exactly two --pred files (got {})",
        a.pred.len()
    );
    let samples = load_samples(&a.test)?;
    let preset = a.scoring.matcher;
    let elements = preset
        .uses_screen_elements()
        .then(|| screen_elements(&samples, &a.test));
    let sa = score_with_elements(
        &samples,
        &read_predictions(&a.pred[0])?,
        preset,
        elements.as_ref(),
    )?;
    let sb = score_with_elements(
        &samples,
        &read_predictions(&a.pred[1])?,
        preset,
        elements.as_ref(),
    )?;
    let cfg = a.scoring.bootstrap();
    let (na, nb) = (system_name(&a.pred[0]), system_name(&a.pred[1]));
    let report = CompareReport::new((&na, &sa), (&nb, &sb), &cfg)?;
    if let Some(dir) = &a.out {
        report.write_dir(dir)?;
        eprintln!("comparison written to {}", dir.display());
    }
    if a.json {
        print_json(&report.to_json())?;
    } else {
        print!("{}", report.to_markdown());
    }
    Ok(Outcome::Ok)
}

fn run_matrix(a: &MatrixArgs) -> anyhow::Result<Outcome> {
    let metric = match a.metric.as_str() {
        "avg_accuracy" => MatrixMetric::AvgAccuracy,
        "avg_delta" => MatrixMetric::AvgDelta,
        "macro_f1" => MatrixMetric::MacroF1,
        other => anyhow::bail!("--metric `{other}`: expected avg_accuracy, avg_delta or macro_f1"),
    };
    let mut runs = Vec::with_capacity(a.run.len());
    for r in &a.run {
        let mut parts = r.splitn(3, ':');
        let (Some(train), Some(test), Some(path)) = (parts.next(), parts.next(), parts.next())
        else {
            anyhow::bail!("--run `{r}`: expected TRAIN:TEST:REPORT.json");
        };
        let text = sage_graph::safe_io::read_text_capped(Path::new(path), 1 << 30, "report.json")?;
        let report: OfflineReport = serde_json::from_str(&text)
            .with_context(|| format!("{path}: not a report written by `sage eval offline`"))?;
        runs.push((train.to_string(), test.to_string(), report));
    }
    let m = CrossMatrix::new(metric, &runs);
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (name, body) in [
            ("matrix.md", m.to_markdown()),
            ("matrix.csv", m.to_csv()),
            ("matrix.json", serde_json::to_string_pretty(&m.to_json())?),
            ("matrix.tex", m.to_latex()),
        ] {
            let p = dir.join(name);
            sage_graph::write_atomic(&p, body.as_bytes())
                .with_context(|| format!("writing {}", p.display()))?;
        }
    }
    if a.json {
        print_json(&m.to_json())?;
    } else {
        print!("{}", m.to_markdown());
    }
    Ok(Outcome::Ok)
}
