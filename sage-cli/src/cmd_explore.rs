//! `sage explore`: explore an app into a UI transition graph, compare policies, and
//! measure fault tolerance.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, bail};
use rayon::prelude::*;
use sage_explore::{
    Archetype, ArchetypeChoice, Budgets, Device, FaultConfig, FaultKind, Mark, Policy, SimApp,
    SimRunReport, SimRunSettings, StepPurpose, StepsByPurpose, explore_sim, load_run,
    recorded_settings,
};
use serde_json::json;

use crate::util::{Outcome, print_json, progress};

const ABOUT: &str = "Explore an app (simulated or on a device) into a UI transition graph.";

const LONG_ABOUT: &str = "\
Explore an app under a step budget and write a deduplicated UI transition graph whose \
every edge was executed and verified.

Every device action is a step: taps, swipes, BACKs, replays along the graph and app \
restarts. Every observation is deduplicated with sage-graph's rule (XML control-path \
Jaccard plus the visual judge when screenshots are on), whatever the policy, so the \
policies are measured with one yardstick.

Policies:
  sage        region budgets (navigation >= functional >> homogeneous >= distraction = 0),
              candidate queues per screen, recovery-aware backtracking
  dfs-greedy  DroidBot's depth-first greedy search (BACK last)
  bfs-greedy  DroidBot's breadth-first greedy search (BACK first)
  random      Monkey-like random events
  oracle      the limit: walks to the nearest unvisited screen with the simulator's
              model (simulated apps only; for measurement, never for priors)

Apps:
  sim:gen:SEED  a generated simulated app (deterministic per seed)
  sim:gen:ARCHETYPE:SEED  one of another structure: tabs, drawer, onboarding,
                login-first, utility, webview, or mixed (by seed)
  sim:PATH      a simulated app model (app.json, see `sage sim generate`)

Outputs in --out DIR: graph.json, curve.csv (one row per step), events.jsonl (every \
action, observation, retry and recovery; for dfs-greedy and bfs-greedy also DroidBot's \
state before each step), checkpoint.json (for --resume) and, with \
--screenshots, screens/. See docs/explorer.md and docs/formats.md.";

const EXAMPLES: &str = "\
Examples:
  sage explore --app sim:gen:7 --policy sage --steps 600 --seed 1 --out runs/sage7 --json
  sage explore --app sim:gen:7 --policy dfs-greedy --steps 600 --seed 1 --out runs/dfs7
  sage explore --app sim:gen:7 --steps 600 --seed 1 --out runs/f7 --faults all=0.1 --checkpoint-every 50
  sage explore --resume runs/f7 --steps 1200
  sage explore --app sim:gen:7 --screenshots --judge vlm --annotator vlm --vlm-url http://localhost:8000/v1 --vlm-model qwen2.5-vl --out runs/v7
  sage explore compare --apps 10 --steps 600
  sage explore faults --apps 5 --steps 600 --rate 0.1
  sage explore precision --apps 10 --steps 600 --judge xml,phash,layout";

/// Arguments of `sage explore`.
#[derive(Debug, clap::Args)]
#[command(
    about = ABOUT,
    long_about = LONG_ABOUT,
    after_help = EXAMPLES,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct ExploreArgs {
    #[command(subcommand)]
    command: Option<ExploreCommand>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Debug, clap::Subcommand)]
enum ExploreCommand {
    /// Compare the policies on generated apps: truth screens and unique screens at
    /// 100/300/600 steps, with timing.
    Compare(CompareArgs),
    /// Run the SAGE explorer with each fault kind at a rate and with all together,
    /// against the fault-free run.
    Faults(FaultsArgs),
    /// Churn of DroidBot output folders (states/ and events/): the share of
    /// consecutive observations of one screen whose DroidBot state string changed
    /// without the action causing it, and the share of events after which the state
    /// string was the same (no effect DroidBot could see); compare prints the
    /// simulator's.
    Churn(ChurnArgs),
    /// How far DroidBot runs got: per output folder, its events, the app's states,
    /// screens as DroidBot tells them apart without texts and activities, after
    /// 50/100/200/300/600 events and at the end.
    #[command(long_about = REACH_LONG_ABOUT)]
    Reach(ReachArgs),
    /// What DroidBot's `get_possible_input` yields per screen and per list item, on
    /// DroidBot runs (states/), uiautomator dumps and `sage explore` run folders
    /// (graph.json): to hold simulated screens against real ones.
    Inputs(InputsArgs),
    /// Dedup precision and recall of SAGE runs per visual judge (xml, phash, layout).
    #[command(long_about = crate::cmd_precision::LONG_ABOUT)]
    Precision(crate::cmd_precision::PrecisionArgs),
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// The app: `sim:gen:SEED`, `sim:gen:ARCHETYPE:SEED` (tabs, drawer, onboarding,
    /// login-first, utility, webview, mixed) or `sim:PATH` (an app.json); on `--device adb:SERIAL`
    /// an installed `PKG[/ACTIVITY]`, repeatable (one per --device, or one for all).
    #[arg(long, value_name = "SPEC", required_unless_present = "resume")]
    app: Vec<String>,
    /// Exploration policy.
    #[arg(long, value_name = "POLICY", value_parser = parse_policy)]
    policy: Option<Policy>,
    /// Step budget (with --resume: the new total).
    #[arg(long, value_name = "N")]
    steps: Option<u64>,
    /// Run seed (policy randomness and the simulated device). For dfs-greedy and
    /// bfs-greedy it is also DroidBot's PYTHONHASHSEED (modulo 2^32): the run is the one
    /// DroidBot makes under PYTHONHASHSEED=S.
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Output folder.
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Print a one-object JSON summary on stdout.
    #[arg(long)]
    json: bool,
    /// Faults to inject: `KIND=RATE[,KIND=RATE...]`, KIND one of dump-fail,
    /// stale-dump, timeout, disconnect, crash, anr, back-elsewhere, no-screenshot, all.
    #[arg(long, value_name = "SPEC")]
    faults: Option<String>,
    /// Checkpoint graph, frontier and log atomically every N steps.
    #[arg(long, value_name = "N")]
    checkpoint_every: Option<u64>,
    /// Continue the run in DIR with its recorded settings (`--steps` is the new total).
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Device to explore on (repeatable): `sim` (the simulator, default) or
    /// `adb:SERIAL`.
    #[arg(long = "device", value_name = "SPEC")]
    devices: Vec<String>,
    /// Take screenshots (written to DIR/screens/; the visual judge compares them).
    #[arg(long)]
    screenshots: bool,
    /// Visual judge (with --screenshots): `layout` (default), `phash`, `always-same`, or
    /// `vlm` (a model through the --vlm-* flags; the layout judge answers when the model
    /// cannot).
    #[arg(long, value_name = "NAME", value_parser = parse_judge, requires = "screenshots")]
    judge: Option<String>,
    /// Who splits each screen into regions for the SAGE policy's budgets: `heuristic`
    /// (default; rules on the XML) or `vlm` (a model through the --vlm-* flags groups the
    /// interactive elements; the heuristic answers for every screen the model cannot
    /// annotate). Recorded in the checkpoint, so --resume keeps it.
    #[arg(long, value_name = "NAME", value_parser = ["heuristic", "vlm"])]
    annotator: Option<String>,
    #[command(flatten)]
    vlm: crate::vlm::VlmArgs,
    /// SAGE region budgets `nav,func,homog,distract` (default 40,30,2,0).
    #[arg(long, value_name = "N,N,N,N", value_parser = parse_budgets)]
    budgets: Option<Budgets>,
    /// DroidBot's `-random` for dfs-greedy/bfs-greedy: shuffle each state's events
    /// (seeded by --seed). Off by default, as in DroidBot.
    #[arg(long)]
    droidbot_random: bool,
}

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  sage explore compare\n  sage explore compare --apps 10 --screens 400 --steps 600 --json\n  sage explore compare --apps 6 --archetype login-first --policies sage,bfs-greedy,oracle\n  sage explore compare --apps 3 --screens 120 --policies sage,dfs-greedy"
)]
struct CompareArgs {
    /// Number of generated apps (seeds 1..=N).
    #[arg(long, default_value_t = 10)]
    apps: u64,
    /// Steps per run.
    #[arg(long, default_value_t = 600)]
    steps: u64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Functional screens per generated app.
    #[arg(long, default_value_t = 400)]
    screens: usize,
    /// The apps' structure: `mixed` (app N gets the archetype seed N picks: apps 1-6
    /// are tabs, drawer, onboarding, login-first, utility, webview, then again) or one
    /// archetype for all (see `sage sim generate --help`).
    #[arg(long, value_name = "NAME", default_value = "mixed", value_parser = parse_archetype)]
    archetype: ArchetypeChoice,
    /// Policies to compare (comma-separated); `dfs-greedy-random` and
    /// `bfs-greedy-random` are the greedy baselines with DroidBot's `-random`.
    #[arg(long, value_delimiter = ',', value_parser = parse_variant, default_value = "sage,dfs-greedy,bfs-greedy,dfs-greedy-random,bfs-greedy-random,random,oracle")]
    policies: Vec<Variant>,
    /// DroidBot's `-random` for every greedy baseline listed.
    #[arg(long)]
    droidbot_random: bool,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
    /// Also write the curves (mean truth screens at 50, 100, 200, 300 and the last
    /// step, per policy) as an SVG plot to FILE.
    #[arg(long, value_name = "FILE")]
    svg: Option<PathBuf>,
}

const REACH_LONG_ABOUT: &str =
    "How far DroidBot runs got, read from their output folders, to hold a real run \
against the simulated baselines event for event.

Per folder: the input events (event_*.json in file-name order; empty files, which DroidBot \
leaves for events it could not log, are not counted), the run's seconds and the app's \
activities (from utg.js), and, over the start and stop states of the events that belong to \
the app: distinct state strings, distinct content-free state strings (DroidBot's \
structure_str: the activity and the set of class + resource-id, no texts) and distinct \
activities, after each --at count of events and at the end. There is no truth model behind a \
real run: the content-free strings are how DroidBot tells screens apart without texts, and \
they over-count screens (a dialog over a screen, a list scrolled to other view types), so a \
run's structures bound its screens from above. `sage explore compare` prints the same count \
for the simulated runs.

What a state is comes from utg.js (its nodes) or from states/state_*.json \
(state_str_content_free, foreground_activity); a folder with only a subset of its states \
saved counts the events whose states are missing as `unknown`. The app is utg.js's \
app_package, else --package, else the package with the most states. A folder that holds \
several runs is counted as one, with a warning that names its kill_app events (DroidBot \
starts every run with one; its memory-guided policy also sends one to restart the app).";

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  sage explore reach ../shared/fixtures/droidbot/habitica ../shared/fixtures/droidbot/wikipedia/Wikipedia/droidbot\n  sage explore reach --at 100,600,1000 --json path/to/droidbot-output"
)]
struct ReachArgs {
    /// DroidBot output folders (each with events/ and utg.js or states/).
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Event counts to report the reach at.
    #[arg(long, value_delimiter = ',', default_values_t = sage_explore::REACH_MARKS, value_name = "N,...", value_parser = clap::value_parser!(u64).range(1..))]
    at: Vec<u64>,
    /// The app's package, for folders without utg.js.
    #[arg(long, value_name = "PACKAGE")]
    package: Option<String>,
    /// Print the counts as JSON.
    #[arg(long)]
    json: bool,
}

fn reach(a: &ReachArgs) -> anyhow::Result<Outcome> {
    let mut rows = Vec::new();
    for d in &a.dirs {
        let r = sage_explore::droidbot_run_reach(d, &a.at, a.package.as_deref())
            .with_context(|| format!("reading the DroidBot run {}", d.display()))?;
        if r.run_starts.len() > 1 {
            let at: Vec<String> = r.run_starts.iter().map(u64::to_string).collect();
            eprintln!(
                "sage: warning: {} has {} kill_app events (at events {}): DroidBot starts every run with one (its memory-guided policy also sends one to restart the app), so the folder likely holds several runs, and the counts run on across them",
                d.display(),
                r.run_starts.len(),
                at.join(", ")
            );
        }
        rows.push((d.display().to_string(), r));
    }
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(d, r)| json!({"dir": d, "reach": r}))
            .collect();
        print_json(&json!({ "at": a.at, "runs": v }))?;
        return Ok(Outcome::Ok);
    }
    let mut at = a.at.clone();
    at.sort_unstable();
    at.dedup();
    let heads: Vec<String> = at.iter().map(|m| format!("@{m}")).collect();
    println!(
        "| run | app | events | unknown | seconds | states | structures | activities | {} |",
        heads.join(" | ")
    );
    println!("|{}", "---|".repeat(8 + at.len()));
    for (d, r) in &rows {
        let cells: Vec<String> = at
            .iter()
            .map(|m| {
                r.curve.iter().find(|p| p.events == *m).map_or_else(
                    || "-".to_string(),
                    |p| format!("{} ({})", p.structures, p.activities),
                )
            })
            .collect();
        let acts = match r.total_activities {
            Some(t) => format!("{} of {t}", r.activities),
            None => r.activities.to_string(),
        };
        println!(
            "| {d} | {} | {} | {} | {} | {} | {} | {acts} | {} |",
            r.package,
            r.events,
            r.unknown_states,
            r.seconds
                .map_or_else(|| "-".to_string(), |s| format!("{s:.0}")),
            r.states,
            r.structures,
            cells.join(" | ")
        );
    }
    println!();
    println!("@N: structures (activities) after the first N events; - : the run has fewer events.");
    Ok(Outcome::Ok)
}

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Example:\n  sage explore churn ../shared/fixtures/droidbot/habitica ../shared/fixtures/droidbot/qqmusic/output"
)]
struct ChurnArgs {
    /// DroidBot output folders (each with states/ and events/).
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Print the counts as JSON.
    #[arg(long)]
    json: bool,
}

fn churn(a: &ChurnArgs) -> anyhow::Result<Outcome> {
    let mut rows = Vec::new();
    for d in &a.dirs {
        let c = sage_explore::droidbot_run_churn(d)
            .with_context(|| format!("reading the DroidBot run {}", d.display()))?;
        rows.push((d.display().to_string(), c));
    }
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(d, c)| {
                json!({"dir": d, "counts": c, "spontaneous_churn": c.churn(), "unchanged_events": c.unchanged(), "unchanged_share": c.unchanged_share()})
            })
            .collect();
        print_json(&json!({ "runs": v }))?;
        return Ok(Outcome::Ok);
    }
    println!(
        "| run | event pairs | same screen | changed | caused by the action | spontaneous | churn | unchanged events |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (d, c) in &rows {
        println!(
            "| {d} | {} | {} | {} | {} | {} | {:.2}% | {:.1}% ({} of {}) |",
            c.pairs,
            c.same_screen,
            c.changed,
            c.caused,
            c.spontaneous,
            c.churn() * 100.0,
            c.unchanged_share() * 100.0,
            c.unchanged(),
            c.pairs
        );
    }
    Ok(Outcome::Ok)
}

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Each PATH is a DroidBot output folder (with states/), a `sage explore` run \
folder (with graph.json: every screen of its graph) or a uiautomator dump or folder of dumps \
(every .xml below it; files that do not parse are listed and passed over).

Per path: screens, screens with a list (a RecyclerView, ListView or GridView with at least \
three visible children), the median number of distinct DroidBot events per screen (all, list \
screens, others; BACK not counted; identical views are one event), the median leaf touches \
per screen, and per list item the mean leaves, the median and mean plain leaves (not \
clickable, checkable or editable: DroidBot's touch on one lands on the item), the mean \
clickable views inside an item and the shares of long-clickable items and of items with a \
content-desc.

Example:
  sage explore inputs ../shared/fixtures/droidbot/habitica ../shared/fixtures/dumps
  sage explore --app sim:gen:2 --policy oracle --steps 600 --seed 1 --out runs/o2 && sage explore inputs runs/o2"
)]
struct InputsArgs {
    /// DroidBot folders, run folders, dumps or folders of dumps.
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<PathBuf>,
    /// Print the per-path summaries (and every screen's counts) as JSON.
    #[arg(long)]
    json: bool,
}

fn inputs(a: &InputsArgs) -> anyhow::Result<Outcome> {
    let mut rows = Vec::new();
    for p in &a.paths {
        let src = sage_explore::collect_inputs(p)
            .with_context(|| format!("reading screens from {}", p.display()))?;
        for s in &src.skipped {
            eprintln!("passed over {s}");
        }
        let sum = sage_explore::summarise_inputs(&src.screens);
        rows.push((src, sum));
    }
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(src, sum)| json!({"path": src.path, "kind": src.kind, "summary": sum, "screens": src.screens, "skipped": src.skipped}))
            .collect();
        print_json(&json!({ "sources": v }))?;
        return Ok(Outcome::Ok);
    }
    println!(
        "| source | kind | screens | list screens | distinct events / screen (median) | on list screens | on others | leaf touches / screen (median) | list items | leaves / item (mean) | plain leaves / item (median, mean) | clickables inside / item (mean) | long-clickable items | items with content-desc |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (src, s) in &rows {
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {:.2} | {:.1}, {:.2} | {:.2} | {:.0}% | {:.0}% |",
            src.path,
            src.kind,
            s.screens,
            s.list_screens,
            s.distinct_median,
            s.list_distinct_median,
            s.other_distinct_median,
            s.leaf_median,
            s.items,
            s.item_leaves_mean,
            s.item_plain_leaves_median,
            s.item_plain_leaves_mean,
            s.item_inner_clickable_mean,
            s.item_long_clickable_share * 100.0,
            s.item_desc_share * 100.0,
        );
    }
    Ok(Outcome::Ok)
}

#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  sage explore faults --apps 5 --steps 600 --rate 0.1\n  sage explore faults --apps 10 --screens 400 --archetype mixed"
)]
struct FaultsArgs {
    /// Number of generated apps (seeds 1..=N).
    #[arg(long, default_value_t = 5)]
    apps: u64,
    /// Steps per run.
    #[arg(long, default_value_t = 600)]
    steps: u64,
    /// Rate of each fault.
    #[arg(long, default_value_t = 0.1)]
    rate: f64,
    /// Run seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    shape: AppShape,
    /// Print the table as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_judge(s: &str) -> Result<String, String> {
    if s == "vlm" || sage_graph::JUDGE_NAMES.contains(&s) {
        Ok(s.to_string())
    } else {
        Err(format!(
            "unknown judge {s:?}: expected vlm, {}",
            sage_graph::JUDGE_NAMES.join(", ")
        ))
    }
}

/// Whether the settings use the model's judge.
fn uses_model_judge(settings: &SimRunSettings) -> bool {
    settings.screenshots && settings.judge.as_deref() == Some("vlm")
}

/// Whether the settings use the model's annotator.
fn uses_model_annotator(settings: &SimRunSettings) -> bool {
    settings.annotator.as_deref() == Some("vlm")
}

/// The model behind `--judge vlm` and `--annotator vlm`, when the settings name either:
/// one for the whole run (every device and both seams share its response cache and its
/// run log, both under `out`).
fn run_model(
    settings: &SimRunSettings,
    vlm: &crate::vlm::VlmArgs,
    out: &Path,
) -> anyhow::Result<Option<Arc<crate::vlm::Vlm>>> {
    let flag = match (uses_model_judge(settings), uses_model_annotator(settings)) {
        (false, false) => return Ok(None),
        (true, false) => "--judge vlm",
        (false, true) => "--annotator vlm",
        (true, true) => "--judge vlm / --annotator vlm",
    };
    Ok(Some(Arc::new(vlm.build_in(out, flag)?)))
}

/// The model's judge and annotator for screens of `package`, where the settings use
/// them (the settings' own otherwise).
fn model_parts(
    model: Option<&Arc<crate::vlm::Vlm>>,
    settings: &SimRunSettings,
    vlm: &crate::vlm::VlmArgs,
    package: &str,
) -> anyhow::Result<sage_explore::RunParts> {
    let mut parts = sage_explore::RunParts::default();
    let Some(model) = model else {
        return Ok(parts);
    };
    let prompts = vlm.vlm_prompts.as_deref();
    if uses_model_judge(settings) {
        let judge = crate::vlm::VlmJudge::new(Arc::clone(model), package, prompts)?;
        parts.judge = Some(Box::new(judge));
    }
    if uses_model_annotator(settings) {
        let annotator = crate::vlm::VlmAnnotator::new(Arc::clone(model), package, prompts)?;
        parts.annotator = Some(Box::new(annotator));
    }
    Ok(parts)
}

/// A policy of `sage explore compare`, with DroidBot's `-random` or not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Variant {
    policy: Policy,
    random: bool,
}

impl Variant {
    fn name(self) -> String {
        if self.random {
            format!("{}-random", self.policy)
        } else {
            self.policy.name().to_string()
        }
    }
}

fn parse_variant(s: &str) -> Result<Variant, String> {
    if let Some(base) = s.strip_suffix("-random") {
        let policy = parse_policy(base)?;
        if matches!(policy, Policy::DfsGreedy | Policy::BfsGreedy) {
            return Ok(Variant {
                policy,
                random: true,
            });
        }
        return Err(format!(
            "{s:?}: only dfs-greedy and bfs-greedy have a -random variant"
        ));
    }
    Ok(Variant {
        policy: parse_policy(s)?,
        random: false,
    })
}

fn parse_policy(s: &str) -> Result<Policy, String> {
    s.parse::<Policy>().map_err(|e| e.to_string())
}

fn parse_budgets(s: &str) -> Result<Budgets, String> {
    let v: Vec<u32> = s
        .split(',')
        .map(|x| x.trim().parse::<u32>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let [navigation, functional, homogeneous, distraction] = v[..] else {
        return Err(format!(
            "expected 4 numbers nav,func,homog,distract, got {}",
            v.len()
        ));
    };
    let b = Budgets {
        navigation,
        functional,
        homogeneous,
        distraction,
    };
    b.validate().map_err(|e| e.to_string())?;
    Ok(b)
}

/// Runs `sage explore`.
pub fn run(args: ExploreArgs) -> anyhow::Result<Outcome> {
    match args.command {
        Some(ExploreCommand::Compare(c)) => compare(&c),
        Some(ExploreCommand::Faults(f)) => faults(&f),
        Some(ExploreCommand::Churn(a)) => churn(&a),
        Some(ExploreCommand::Reach(a)) => reach(&a),
        Some(ExploreCommand::Inputs(a)) => inputs(&a),
        Some(ExploreCommand::Precision(p)) => crate::cmd_precision::run(&p),
        None => explore(&args.run),
    }
}

/// A device to explore on, as [`open_device`] made it.
pub enum OpenedDevice {
    /// The simulator: it also knows the truth, so runs on it are measured.
    Sim(Arc<SimApp>),
    /// Any other device (no truth).
    Other(Box<dyn Device>),
}

/// Loads the app of `app_spec` (`sim:gen:SEED`, `sim:PATH`).
fn load_sim_app(spec: &str) -> anyhow::Result<Arc<SimApp>> {
    let Some(rest) = spec.strip_prefix("sim:") else {
        bail!("--app {spec:?}: expected sim:gen:SEED, sim:gen:ARCHETYPE:SEED or sim:PATH");
    };
    let app = if let Some(g) = rest.strip_prefix("gen:") {
        let (archetype, seed) =
            sage_explore::parse_gen_spec(g).with_context(|| format!("--app {spec:?}"))?;
        sage_explore::generate_as(seed, sage_explore::DEFAULT_SCREENS, archetype)
            .with_context(|| format!("--app {spec:?}"))?
    } else {
        SimApp::load(Path::new(rest)).with_context(|| format!("--app {spec:?}"))?
    };
    Ok(Arc::new(app))
}

/// Opens the device of the run: the one place that maps `--device` specs (and the
/// app spec) to a device. `devices` empty means the simulator.
pub fn open_device(app_spec: &str, devices: &[String]) -> anyhow::Result<OpenedDevice> {
    match devices {
        [] => Ok(OpenedDevice::Sim(load_sim_app(app_spec)?)),
        [one] if one == "sim" => Ok(OpenedDevice::Sim(load_sim_app(app_spec)?)),
        [one] if one.starts_with("adb:") => {
            let serial = &one["adb:".len()..];
            let dev = crate::adb::AdbDevice::open(
                crate::adb::AdbServer::from_env(),
                serial,
                app_spec,
                crate::adb::AdbOptions::default(),
            )
            .with_context(|| format!("--device {one}"))?;
            Ok(OpenedDevice::Other(Box::new(dev)))
        }
        [one] => bail!("--device {one:?}: expected `sim` or `adb:SERIAL`"),
        many => bail!(
            "--device given {} times: several devices at once are supported for adb:SERIAL devices only",
            many.len()
        ),
    }
}

fn summary_json(r: &SimRunReport, seconds: f64) -> serde_json::Value {
    json!({
        "policy": r.policy.name(),
        "steps": r.steps,
        "unique_screens": r.unique_screens,
        "activities": r.activities,
        "transitions": r.transitions,
        "truth_screens_visited": r.truth_screens_visited,
        "truth_screens_total": r.truth_screens_total,
        "restarts": r.restarts,
        "unexpected_backs": r.unexpected_backs,
        "seconds": (seconds * 1000.0).round() / 1000.0,
        "faults_injected": r.faults_injected,
        "faults_recovered": r.faults_recovered,
        "steps_by_purpose": r.steps_by_purpose,
    })
}

/// `sage explore --resume DIR` of a run on an ADB device: continues it on the device
/// it recorded, or on the one `--device adb:SERIAL` names (a device that came back
/// under another serial), with the recorded settings (`--steps` is the new total).
fn resume_adb(
    a: &RunArgs,
    dir: &Path,
    cp: &sage_explore::Checkpoint,
    adb: &crate::adb::AdbExtra,
    mut settings: SimRunSettings,
) -> anyhow::Result<Outcome> {
    let shown = dir.display();
    if let Some(given) = a.app.first() {
        if *given != adb.app {
            bail!(
                "--resume {shown}: the run explored {}, not {given}",
                adb.app
            );
        }
    }
    let devices = match a.devices.as_slice() {
        [] => vec![format!("adb:{}", adb.serial)],
        [one] if one.starts_with("adb:") => vec![one.clone()],
        _ => bail!(
            "--resume {shown}: the run explored adb:{} alone; give at most one --device adb:SERIAL to continue it on",
            adb.serial
        ),
    };
    if let Some(n) = a.steps {
        settings.steps = n;
    }
    if let Some(n) = a.checkpoint_every {
        settings.checkpoint_every = Some(n);
    }
    let done = cp.session.stats.steps;
    if settings.steps < done {
        bail!(
            "--steps {} is less than the {done} steps already done; --steps is the new total",
            settings.steps
        );
    }
    let out = a.out.clone().unwrap_or_else(|| dir.to_path_buf());
    let owned = owned_out(&out, true)?;
    let model = run_model(&settings, &a.vlm, &out)?;
    let parts = |package: &str| model_parts(model.as_ref(), &settings, &a.vlm, package);
    let r = crate::adb::explore_cli(
        &devices,
        std::slice::from_ref(&adb.app),
        &settings,
        &out,
        a.json,
        &parts,
        Some(cp),
    );
    owned.finish()?;
    r
}

/// The run folder under the output folders' rule (crate::owned): a new run into the
/// folder of an earlier one removes the earlier run's files it did not write again; a
/// resumed run (`continued`) keeps them all.
fn owned_out(out: &Path, continued: bool) -> anyhow::Result<crate::owned::OwnedDir> {
    if continued {
        crate::owned::OwnedDir::continue_in(out, "explore", "--out")
    } else {
        crate::owned::OwnedDir::open(out, "explore", "--out")
    }
}

fn explore(a: &RunArgs) -> anyhow::Result<Outcome> {
    let started = Instant::now();
    let (settings, app_spec, devices, out, cp, seconds_before) = if let Some(dir) = &a.resume {
        let cp = load_run(dir).with_context(|| format!("--resume {}", dir.display()))?;
        let adb =
            crate::adb::recorded_adb(&cp).with_context(|| format!("--resume {}", dir.display()))?;
        if let Some((adb, s)) = adb {
            return resume_adb(a, dir, &cp, &adb, s);
        }
        let mut s =
            recorded_settings(&cp).with_context(|| format!("--resume {}", dir.display()))?;
        let cli = cp.extra.get("cli").cloned().unwrap_or_default();
        let app_spec = cli
            .get("app")
            .and_then(|v| v.as_str())
            .map(str::to_string)
            .with_context(|| {
                format!("--resume {}: checkpoint has no recorded app", dir.display())
            })?;
        if let Some(given) = a.app.first() {
            if *given != app_spec {
                bail!(
                    "--resume {}: the run explored {app_spec}, not {given}",
                    dir.display()
                );
            }
        }
        let devices: Vec<String> = cli
            .get("devices")
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default();
        let before = cli
            .get("seconds")
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.0);
        if let Some(n) = a.steps {
            s.steps = n;
        }
        if let Some(n) = a.checkpoint_every {
            s.checkpoint_every = Some(n);
        }
        let out = a.out.clone().unwrap_or_else(|| dir.clone());
        (s, app_spec, devices, out, Some(cp), before)
    } else {
        let app_spec = a.app.first().cloned().unwrap_or_default();
        let mut s = SimRunSettings::new(
            a.policy.unwrap_or(Policy::Sage),
            a.seed.unwrap_or(0),
            a.steps.unwrap_or(600),
        );
        if let Some(spec) = &a.faults {
            s.faults = FaultConfig::parse(spec).context("--faults")?;
        }
        s.checkpoint_every = a.checkpoint_every;
        s.screenshots = a.screenshots;
        s.judge.clone_from(&a.judge);
        s.annotator.clone_from(&a.annotator);
        if let Some(b) = a.budgets {
            s.budgets = b;
        }
        s.droidbot_random = a.droidbot_random;
        let out = a.out.clone().unwrap_or_default();
        (s, app_spec, a.devices.clone(), out, None, 0.0)
    };
    if settings.steps == 0 {
        bail!("--steps must be at least 1");
    }
    if let Some(cp) = &cp {
        if settings.steps < cp.session.stats.steps {
            bail!(
                "--steps {} is less than the {} steps already done; --steps is the new total",
                settings.steps,
                cp.session.stats.steps
            );
        }
    }
    if devices.iter().any(|d| d.starts_with("adb:")) {
        if cp.is_some() {
            bail!(
                "--resume of a simulated run cannot go on on an ADB device; resume it without --device"
            );
        }
        let owned = owned_out(&out, false)?;
        let model = run_model(&settings, &a.vlm, &out)?;
        let parts = |package: &str| model_parts(model.as_ref(), &settings, &a.vlm, package);
        let r = crate::adb::explore_cli(&devices, &a.app, &settings, &out, a.json, &parts, None);
        owned.finish()?;
        return r;
    }
    let app = match open_device(&app_spec, &devices)? {
        OpenedDevice::Sim(app) => app,
        OpenedDevice::Other(dev) => bail!(
            "exploring {} on this device is not available here: non-simulated devices run through --device adb:SERIAL",
            dev.app_package()
        ),
    };
    let cli = json!({ "app": app_spec, "devices": devices, "seconds": seconds_before });
    let done_before = cp.as_ref().map_or(0, |c| c.session.stats.steps);
    let bar = progress(settings.steps, settings.policy.name());
    bar.set_position(done_before);
    let mut tick = |ex: &sage_explore::Explorer| bar.set_position(ex.session().steps());
    let owned = owned_out(&out, cp.is_some())?;
    let model = run_model(&settings, &a.vlm, &out)?;
    let parts = model_parts(model.as_ref(), &settings, &a.vlm, &app.package)?;
    let run = sage_explore::explore_sim_with(
        app,
        &settings,
        parts,
        Some(&out),
        cp.as_ref(),
        &cli,
        &mut tick,
    );
    bar.finish_and_clear();
    owned.finish()?;
    let (_, report) = run.with_context(|| format!("exploring {app_spec}"))?;
    let seconds = seconds_before + started.elapsed().as_secs_f64();
    // Record the total time for a later resume.
    if let Ok(mut cp) = load_run(&out) {
        if let Some(c) = cp.extra.get_mut("cli") {
            c["seconds"] = json!(seconds);
        }
        cp.save(&out.join(sage_explore::files::CHECKPOINT))
            .context("updating checkpoint.json")?;
    }
    if a.json {
        let mut v = summary_json(&report, seconds);
        if let Some(m) = &model {
            v["model"] = m.summary();
        }
        print_json(&v)?;
    } else {
        eprintln!(
            "{}: {} steps, {} screens ({} of {} truth screens), {} transitions, {} activities, {} restarts, {} unexpected BACKs, dedup precision {:.3} recall {:.3}, {:.2}s -> {}",
            report.policy,
            report.steps,
            report.unique_screens,
            report.truth_screens_visited,
            report.truth_screens_total,
            report.transitions,
            report.activities,
            report.restarts,
            report.unexpected_backs,
            report.dedup.precision,
            report.dedup.recall,
            seconds,
            out.display()
        );
        if let Some(m) = &model {
            eprintln!("{}", m.summary_line("model", "the defaults"));
        }
    }
    Ok(Outcome::Ok)
}

/// One cell of the comparison.
struct Cell {
    app: u64,
    variant: Option<Variant>,
    report: SimRunReport,
    seconds: f64,
}

fn run_cell(
    app_seed: u64,
    screens: Option<usize>,
    archetype: Archetype,
    settings: &SimRunSettings,
) -> anyhow::Result<Cell> {
    let app = sage_explore::generate_as(
        app_seed,
        screens.unwrap_or(sage_explore::DEFAULT_SCREENS),
        archetype,
    )
    .with_context(|| format!("generating app {app_seed} ({archetype})"))?;
    let t = Instant::now();
    let (_, report) = explore_sim(
        Arc::new(app),
        settings,
        None,
        None,
        &json!(null),
        &mut |_| {},
    )
    .with_context(|| format!("app {app_seed}, {}", settings.policy))?;
    Ok(Cell {
        app: app_seed,
        variant: None,
        report,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The run's coverage at `step` (its final figures when it ended before).
fn mark(r: &SimRunReport, step: u64) -> Mark {
    r.marks
        .iter()
        .find(|m| m.step == step)
        .copied()
        .unwrap_or(Mark {
            step,
            truth_visited: r.truth_screens_visited,
            unique_screens: r.unique_screens,
            droidbot_structures: r.droidbot_structures,
        })
}

/// The steps at which `sage explore compare` and the demo sample the truth-screen
/// curves (the last step of the run is added when it is not one of them).
pub const CURVE_MARKS: [u64; 5] = [50, 100, 200, 300, 600];

/// Mean of `field` of the runs' coverage ([`mark`]) at each of `marks`.
fn mean_at(rs: &[&SimRunReport], marks: &[u64], field: fn(&Mark) -> u64) -> Vec<(u64, f64)> {
    marks
        .iter()
        .map(|m| {
            let sum: u64 = rs.iter().map(|r| field(&mark(r, *m))).sum();
            (*m, sum as f64 / rs.len().max(1) as f64)
        })
        .collect()
}

/// Mean truth screens of `rs` at each of `marks`.
fn mean_curve(rs: &[&SimRunReport], marks: &[u64]) -> Vec<(u64, f64)> {
    mean_at(rs, marks, |k| k.truth_visited)
}

/// Mean DroidBot content-free state strings of `rs` at each of `marks`.
fn mean_structures(rs: &[&SimRunReport], marks: &[u64]) -> Vec<(u64, f64)> {
    mean_at(rs, marks, |k| k.droidbot_structures)
}

/// Mean steps per purpose of `rs`, in [`StepPurpose::ALL`] order.
fn mean_purposes(rs: &[&SimRunReport]) -> Vec<(StepPurpose, f64)> {
    let mut total = StepsByPurpose::default();
    for r in rs {
        total.merge(&r.steps_by_purpose);
    }
    StepPurpose::ALL
        .iter()
        .map(|p| (*p, total.get(*p) as f64 / rs.len().max(1) as f64))
        .collect()
}

/// The curves of `policies` (name, mean truth screens per mark) as an SVG line plot.
pub fn curves_svg(title: &str, policies: &[(String, Vec<(u64, f64)>)]) -> String {
    let series: Vec<sage_eval::Series> = policies
        .iter()
        .map(|(name, pts)| sage_eval::Series {
            name: name.clone(),
            points: pts.iter().map(|(x, y)| (*x as f64, *y)).collect(),
        })
        .collect();
    sage_eval::line_chart(title, "steps", "truth screens visited (mean)", &series)
}

pub(crate) fn parse_archetype(s: &str) -> Result<ArchetypeChoice, String> {
    ArchetypeChoice::parse(s).map_err(|e| e.to_string())
}

/// The generated apps of `sage explore faults` and `precision`: apps 1..=N of this
/// size and structure.
#[derive(Debug, clap::Args)]
pub(crate) struct AppShape {
    /// Functional screens per generated app.
    #[arg(long, default_value_t = sage_explore::DEFAULT_SCREENS)]
    pub(crate) screens: usize,
    /// The apps' structure: `tabs` (the default here), `mixed` (app N gets the
    /// archetype seed N picks, as `sage explore compare` does) or another archetype for
    /// all (see `sage sim generate --help`).
    #[arg(long, value_name = "NAME", default_value = "tabs", value_parser = parse_archetype)]
    pub(crate) archetype: ArchetypeChoice,
}

fn compare(c: &CompareArgs) -> anyhow::Result<Outcome> {
    if c.apps == 0 || c.steps == 0 {
        bail!("--apps and --steps must be at least 1");
    }
    let mut marks: Vec<u64> = CURVE_MARKS
        .into_iter()
        .filter(|m| *m <= c.steps)
        .chain([c.steps])
        .collect();
    marks.dedup();
    let mut variants: Vec<Variant> = Vec::new();
    for v in &c.policies {
        let mut v = *v;
        v.random |= c.droidbot_random && matches!(v.policy, Policy::DfsGreedy | Policy::BfsGreedy);
        if !variants.contains(&v) {
            variants.push(v);
        }
    }
    let jobs: Vec<(u64, Variant)> = (1..=c.apps)
        .flat_map(|a| variants.iter().map(move |v| (a, *v)))
        .collect();
    let bar = progress(jobs.len() as u64, "runs");
    let started = Instant::now();
    let cells: Vec<Cell> = jobs
        .par_iter()
        .map(|(a, v)| {
            let mut s = SimRunSettings::new(v.policy, c.seed, c.steps);
            s.marks.clone_from(&marks);
            s.droidbot_random = v.random;
            let r = run_cell(*a, Some(c.screens), c.archetype.of(*a), &s).map(|mut cell| {
                cell.variant = Some(*v);
                cell
            });
            bar.inc(1);
            r
        })
        .collect::<anyhow::Result<_>>()?;
    bar.finish_and_clear();
    let total_seconds = started.elapsed().as_secs_f64();
    let of = |v: Variant| -> Vec<&SimRunReport> {
        cells
            .iter()
            .filter(|x| x.variant == Some(v))
            .map(|x| &x.report)
            .collect()
    };
    let mean = |rs: &[&SimRunReport], f: &dyn Fn(&SimRunReport) -> f64| {
        rs.iter().map(|r| f(r)).sum::<f64>() / rs.len().max(1) as f64
    };
    let sage = variants
        .iter()
        .find(|v| v.policy == Policy::Sage)
        .map(|v| mean(&of(*v), &|r| r.truth_screens_visited as f64));
    let oracle = variants
        .iter()
        .find(|v| v.policy == Policy::Oracle)
        .map(|v| mean(&of(*v), &|r| r.truth_screens_visited as f64));
    let summary: Vec<serde_json::Value> = variants
        .iter()
        .map(|v| {
            let rs = of(*v);
            let truth = mean(&rs, &|r| r.truth_screens_visited as f64);
            let min = rs
                .iter()
                .map(|r| r.truth_screens_visited)
                .min()
                .unwrap_or(0);
            let cov = mean(&rs, &|r| {
                r.truth_screens_visited as f64 / r.truth_screens_total.max(1) as f64
            });
            let mut churn = sage_explore::ChurnCount::default();
            for r in &rs {
                churn.merge(&r.churn);
            }
            json!({
                "policy": v.name(),
                "mean_truth_screens_visited": truth,
                "min_truth_screens_visited": min,
                "mean_coverage_of_reachable": cov,
                "sage_ratio": sage.map(|s| if truth > 0.0 { s / truth } else { f64::INFINITY }),
                "share_of_oracle": oracle.map(|o| if o > 0.0 { truth / o } else { 0.0 }),
                "mean_dedup_precision": mean(&rs, &|r| r.dedup.precision),
                "mean_dedup_recall": mean(&rs, &|r| r.dedup.recall),
                "mean_droidbot_structures": mean(&rs, &|r| r.droidbot_structures as f64),
                "min_droidbot_structures": rs.iter().map(|r| r.droidbot_structures).min().unwrap_or(0),
                "mean_activities": mean(&rs, &|r| r.activities as f64),
                "droidbot_structures_curve": mean_structures(&rs, &marks).iter().map(|(m, t)| json!({"step": m, "mean_droidbot_structures": t})).collect::<Vec<_>>(),
                "churn": churn,
                "spontaneous_churn": churn.churn(),
                "unchanged_events": churn.unchanged(),
                "unchanged_share": churn.unchanged_share(),
                "curve": mean_curve(&rs, &marks).iter().map(|(m, t)| json!({"step": m, "mean_truth_screens_visited": t})).collect::<Vec<_>>(),
                "steps_by_purpose": mean_purposes(&rs).iter().map(|(p, n)| (p.name().to_string(), json!(n))).collect::<serde_json::Map<_, _>>(),
            })
        })
        .collect();
    if let Some(path) = &c.svg {
        let curves: Vec<(String, Vec<(u64, f64)>)> = variants
            .iter()
            .map(|v| (v.name(), mean_curve(&of(*v), &marks)))
            .collect();
        let svg = curves_svg(
            &format!(
                "Truth screens over steps ({} apps of {} screens, seed {})",
                c.apps, c.screens, c.seed
            ),
            &curves,
        );
        std::fs::write(path, svg).with_context(|| format!("--svg {}", path.display()))?;
    }
    if c.json {
        let rows: Vec<_> = cells
            .iter()
            .map(|cell| {
                let r = &cell.report;
                json!({
                    "app": cell.app,
                    "archetype": c.archetype.of(cell.app).name(),
                    "policy": cell.variant.map_or_else(|| r.policy.name().to_string(), Variant::name),
                    "truth_screens_total": r.truth_screens_total,
                    "at": marks.iter().map(|m| {
                        let k = mark(r, *m);
                        json!({"step": m, "truth_screens_visited": k.truth_visited, "unique_screens": k.unique_screens, "droidbot_structures": k.droidbot_structures})
                    }).collect::<Vec<_>>(),
                    "dedup_precision": r.dedup.precision,
                    "dedup_recall": r.dedup.recall,
                    "restarts": r.restarts,
                    "unexpected_backs": r.unexpected_backs,
                    "all_edges_executed": r.all_edges_executed,
                    "churn": r.churn,
                    "droidbot_structures": r.droidbot_structures,
                    "activities": r.activities,
                    "steps_by_purpose": r.steps_by_purpose,
                    "seconds": cell.seconds,
                })
            })
            .collect();
        print_json(&json!({
            "apps": c.apps,
            "screens": c.screens,
            "archetype": c.archetype.name(),
            "steps": c.steps,
            "seed": c.seed,
            "runs": rows,
            "policies": summary,
            "seconds": total_seconds,
        }))?;
        return Ok(Outcome::Ok);
    }
    let head: Vec<String> = marks.iter().map(|m| format!("truth@{m}")).collect();
    let uhead: Vec<String> = marks.iter().map(|m| format!("uniq@{m}")).collect();
    println!(
        "| app | archetype | policy | reachable | {} | {} | dedup P | dedup R | restarts | s |",
        head.join(" | "),
        uhead.join(" | ")
    );
    println!("|{}", "---|".repeat(8 + 2 * marks.len()));
    for cell in &cells {
        let r = &cell.report;
        let t: Vec<String> = marks
            .iter()
            .map(|m| mark(r, *m).truth_visited.to_string())
            .collect();
        let u: Vec<String> = marks
            .iter()
            .map(|m| mark(r, *m).unique_screens.to_string())
            .collect();
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {} | {:.2} |",
            cell.app,
            c.archetype.of(cell.app),
            cell.variant
                .map_or_else(|| r.policy.name().to_string(), Variant::name),
            r.truth_screens_total,
            t.join(" | "),
            u.join(" | "),
            r.dedup.precision,
            r.dedup.recall,
            r.restarts,
            cell.seconds
        );
    }
    println!();
    println!(
        "| policy | truth@{} mean | min | coverage of reachable | share of oracle | SAGE / policy | dedup P | dedup R | spontaneous churn | unchanged events |",
        c.steps
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for row in &summary {
        let f = |k: &str| row[k].as_f64().unwrap_or(0.0);
        let ratio = row["sage_ratio"]
            .as_f64()
            .map_or_else(|| "-".to_string(), |x| format!("{x:.2}x"));
        let share = row["share_of_oracle"]
            .as_f64()
            .map_or_else(|| "-".to_string(), |x| format!("{:.1}%", x * 100.0));
        let ch = &row["churn"];
        println!(
            "| {} | {:.1} | {} | {:.1}% | {share} | {ratio} | {:.3} | {:.3} | {:.2}% ({} of {}) | {:.1}% ({} of {}) |",
            row["policy"].as_str().unwrap_or(""),
            f("mean_truth_screens_visited"),
            row["min_truth_screens_visited"],
            f("mean_coverage_of_reachable") * 100.0,
            f("mean_dedup_precision"),
            f("mean_dedup_recall"),
            f("spontaneous_churn") * 100.0,
            ch["spontaneous"],
            ch["same_screen"],
            f("unchanged_share") * 100.0,
            row["unchanged_events"],
            ch["pairs"],
        );
    }
    println!();
    println!(
        "Screens as DroidBot tells them apart without texts (content-free state strings of the app's observations; `sage explore reach` counts the same on DroidBot's own runs):"
    );
    println!();
    let shead: Vec<String> = marks.iter().map(|m| format!("@{m}")).collect();
    println!(
        "| policy | {} | min@{} | activities mean |",
        shead.join(" | "),
        c.steps
    );
    println!("|---|{}", "---|".repeat(marks.len() + 2));
    for (v, row) in variants.iter().zip(&summary) {
        let pts: Vec<String> = mean_structures(&of(*v), &marks)
            .iter()
            .map(|(_, t)| format!("{t:.1}"))
            .collect();
        println!(
            "| {} | {} | {} | {:.1} |",
            row["policy"].as_str().unwrap_or(""),
            pts.join(" | "),
            row["min_droidbot_structures"],
            row["mean_activities"].as_f64().unwrap_or(0.0),
        );
    }
    println!();
    println!("Truth screens visited (mean over apps) at each step:");
    println!();
    let mhead: Vec<String> = marks.iter().map(|m| format!("@{m}")).collect();
    println!("| policy | {} |", mhead.join(" | "));
    println!("|---|{}", "---|".repeat(marks.len()));
    for v in &variants {
        let pts: Vec<String> = mean_curve(&of(*v), &marks)
            .iter()
            .map(|(_, t)| format!("{t:.1}"))
            .collect();
        println!("| {} | {} |", v.name(), pts.join(" | "));
    }
    println!();
    println!("Where the steps went (mean steps per run, by purpose):");
    println!();
    let phead: Vec<&str> = StepPurpose::ALL.iter().map(|p| p.name()).collect();
    println!("| policy | {} |", phead.join(" | "));
    println!("|---|{}", "---|".repeat(phead.len()));
    for v in &variants {
        let cells: Vec<String> = mean_purposes(&of(*v))
            .iter()
            .map(|(_, n)| format!("{n:.1}"))
            .collect();
        println!("| {} | {} |", v.name(), cells.join(" | "));
    }
    if let Some(path) = &c.svg {
        println!();
        println!("curves plotted to {}", path.display());
    }
    println!();
    println!(
        "{} runs ({} apps of {} screens, archetype {}, {} steps, seed {}) in {total_seconds:.1}s",
        cells.len(),
        c.apps,
        c.screens,
        c.archetype.name(),
        c.steps,
        c.seed
    );
    Ok(Outcome::Ok)
}

fn faults(f: &FaultsArgs) -> anyhow::Result<Outcome> {
    if f.apps == 0 || f.steps == 0 || !(0.0..=1.0).contains(&f.rate) {
        bail!("--apps and --steps must be at least 1 and --rate in [0, 1]");
    }
    let mut configs: Vec<(String, FaultConfig)> = vec![("none".into(), FaultConfig::none())];
    for k in FaultKind::ALL {
        configs.push((k.name().into(), FaultConfig::none().with(k, f.rate)));
    }
    configs.push(("all".into(), FaultConfig::all(f.rate)));
    let jobs: Vec<(u64, usize)> = (1..=f.apps)
        .flat_map(|a| (0..configs.len()).map(move |c| (a, c)))
        .collect();
    let bar = progress(jobs.len() as u64, "runs");
    let cells: Vec<(u64, usize, Cell)> = jobs
        .par_iter()
        .map(|(a, ci)| {
            let mut s = SimRunSettings::new(Policy::Sage, f.seed, f.steps);
            s.faults = configs[*ci].1;
            let r = run_cell(*a, Some(f.shape.screens), f.shape.archetype.of(*a), &s)
                .map(|cell| (*a, *ci, cell));
            bar.inc(1);
            r
        })
        .collect::<anyhow::Result<_>>()?;
    bar.finish_and_clear();
    let base = |a: u64| {
        cells
            .iter()
            .find(|(x, ci, _)| *x == a && *ci == 0)
            .map_or(1, |(_, _, c)| c.report.truth_screens_visited.max(1))
    };
    let mut rows = Vec::new();
    for (ci, (name, _)) in configs.iter().enumerate() {
        let mine: Vec<&(u64, usize, Cell)> = cells.iter().filter(|(_, c, _)| *c == ci).collect();
        let n = mine.len().max(1) as f64;
        let finished = mine.iter().filter(|(_, _, c)| c.report.steps > 0).count();
        let edges_ok = mine.iter().all(|(_, _, c)| c.report.all_edges_executed);
        let ratio = mine
            .iter()
            .map(|(a, _, c)| c.report.truth_screens_visited as f64 / base(*a) as f64)
            .sum::<f64>()
            / n;
        let worst = mine
            .iter()
            .map(|(a, _, c)| c.report.truth_screens_visited as f64 / base(*a) as f64)
            .fold(f64::INFINITY, f64::min);
        let injected: u64 = mine.iter().map(|(_, _, c)| c.report.faults_injected).sum();
        let recovered: u64 = mine.iter().map(|(_, _, c)| c.report.faults_recovered).sum();
        let truth = mine
            .iter()
            .map(|(_, _, c)| c.report.truth_screens_visited as f64)
            .sum::<f64>()
            / n;
        rows.push(json!({
            "faults": name,
            "runs": mine.len(),
            "finished": finished,
            "all_edges_executed": edges_ok,
            "mean_truth_screens_visited": truth,
            "mean_coverage_vs_fault_free": ratio,
            "worst_coverage_vs_fault_free": worst,
            "faults_injected": injected,
            "faults_recovered": recovered,
        }));
    }
    if f.json {
        print_json(&json!({ "steps": f.steps, "rate": f.rate, "rows": rows }))?;
        return Ok(Outcome::Ok);
    }
    println!(
        "| faults | runs finished | all edges executed | mean truth | coverage vs fault-free (mean / worst) | injected | recovered |"
    );
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {}/{} | {} | {:.1} | {:.1}% / {:.1}% | {} | {} |",
            r["faults"].as_str().unwrap_or(""),
            r["finished"],
            r["runs"],
            if r["all_edges_executed"].as_bool().unwrap_or(false) {
                "yes"
            } else {
                "no"
            },
            r["mean_truth_screens_visited"].as_f64().unwrap_or(0.0),
            r["mean_coverage_vs_fault_free"].as_f64().unwrap_or(0.0) * 100.0,
            r["worst_coverage_vs_fault_free"].as_f64().unwrap_or(0.0) * 100.0,
            r["faults_injected"],
            r["faults_recovered"],
        );
    }
    Ok(Outcome::Ok)
}
