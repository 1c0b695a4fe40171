//! `sage demo`: the whole pipeline on built-in simulated apps, with no phone and no model.

use std::path::PathBuf;

use crate::demo::sweep::{SweepConfig, TABLE_HEADER, run_sweep};
use crate::demo::{DemoConfig, run_demo};
use crate::util::{Outcome, print_json};

/// Arguments of `sage demo`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Runs the whole SAGE pipeline on built-in simulated apps, with no phone and no model:\n\
\n\
\x20 1. generates an app (v1) and a drifted new version of it (v2);\n\
\x20 2. explores both with SAGE and the baselines (dfs-greedy, bfs-greedy, random);\n\
\x20 3. builds (goal, trajectory) priors from SAGE's graph of v1 and perturbs them with T0-T5;\n\
\x20 4. exports step-level datasets in the LLaMA-Factory ShareGPT and ms-swift formats;\n\
\x20 5. runs the reference agents (no-prior, blind-follow, gated, oracle) and scores them\n\
\x20    offline (per prior condition, with paired bootstrap intervals) and online on v2.\n\
\n\
It writes everything under --out and ends with DIR/report.md and SVG plots. The same seed\n\
gives the same files. `sage demo sweep` runs it, with small budgets, over many apps.",
    after_help = "Examples:\n  sage demo\n  sage demo --out /tmp/sage-demo --seed 7\n  sage demo --steps 300 --bootstrap 1000 --json\n  sage demo sweep --apps 50",
    args_conflicts_with_subcommands = true
)]
pub struct DemoArgs {
    /// A sweep over many apps instead of one demo.
    #[command(subcommand)]
    pub command: Option<DemoCommand>,
    /// Output folder (created; existing files in it are overwritten).
    #[arg(long, default_value = "sage-out")]
    pub out: PathBuf,
    /// Run seed: the app, the exploration, the perturbations, the splits and the bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Exploration budget per policy and app, in device actions.
    #[arg(long, default_value_t = 600)]
    pub steps: u64,
    /// Functional screens of the generated app.
    #[arg(long, default_value_t = sage_explore::DEFAULT_SCREENS)]
    pub screens: usize,
    /// Bootstrap resamples for the intervals.
    #[arg(long, default_value_t = sage_eval::DEFAULT_B)]
    pub bootstrap: usize,
    /// Online tasks on the drifted app.
    #[arg(long, default_value_t = 40)]
    pub tasks: usize,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Subcommands of `sage demo`.
#[derive(Debug, clap::Subcommand)]
pub enum DemoCommand {
    #[command(about = "The whole demo pipeline, with small budgets, over many generated apps")]
    Sweep(SweepArgs),
}

/// Arguments of `sage demo sweep`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Runs the whole `sage demo` pipeline (generate, drift, explore, priors, perturb, \
dataset, offline and online evaluation) with small budgets over many generated apps: app i of \
N has seed FIRST_SEED+i and MIN+(MAX-MIN)*i/(N-1) functional screens, so sizes run from the \
smallest to the largest and each seed is another app; app i has archetype i mod 6 of tabs, \
drawer, onboarding, login-first, utility, webview (see `sage sim generate --help`), so every \
six consecutive apps cover every archetype.\n\
\n\
Prints one line per app as it finishes: the stage reached (`done` when it went through every \
stage), the screens of SAGE's graph, the launch overlays in front of its entry screen, and the \
priors, perturbed priors, dataset samples and online tasks; then the total time. Exits 1 when \
any app did not finish (its run folder is kept under --out; finished ones are removed unless \
--keep). Build with --release: a 50-app sweep is minutes there and far longer in debug.",
    after_help = "Examples:\n  sage demo sweep --apps 50\n  sage demo sweep --apps 8 --max-screens 120 --steps 100 --json\n  sage demo sweep --apps 1 --first-seed 9000 --min-screens 60 --keep --out /tmp/sweep"
)]
pub struct SweepArgs {
    /// Number of apps.
    #[arg(long, default_value_t = 50)]
    pub apps: usize,
    /// Seed of the first app.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Functional screens of the first (smallest) app.
    #[arg(long, default_value_t = sage_explore::MIN_SCREENS)]
    pub min_screens: usize,
    /// Functional screens of the last (largest) app.
    #[arg(long, default_value_t = 400)]
    pub max_screens: usize,
    /// Exploration budget per policy and app, in device actions.
    #[arg(long, default_value_t = 150)]
    pub steps: u64,
    /// Online tasks per app.
    #[arg(long, default_value_t = 5)]
    pub tasks: usize,
    /// Bootstrap resamples for the intervals.
    #[arg(long, default_value_t = 100)]
    pub bootstrap: usize,
    /// Folder of the apps' run folders.
    #[arg(long, default_value = "sage-sweep")]
    pub out: PathBuf,
    /// Keep the run folders of apps that finished.
    #[arg(long)]
    pub keep: bool,
    /// Print the rows and totals as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `sage demo` or `sage demo sweep`.
pub fn run(args: DemoArgs) -> anyhow::Result<Outcome> {
    if let Some(DemoCommand::Sweep(a)) = args.command {
        return sweep(&a);
    }
    let cfg = DemoConfig {
        out: args.out,
        seed: args.seed,
        steps: args.steps,
        screens: args.screens,
        bootstrap: args.bootstrap,
        tasks: args.tasks,
        archetype: sage_explore::Archetype::Tabs,
    };
    // The output folder's rule (crate::owned): stale files of an earlier run removed.
    let owned = crate::owned::OwnedDir::open(&cfg.out, "demo", "--out")?;
    let summary = run_demo(&cfg)?;
    owned.finish()?;
    if args.json {
        print_json(&summary.to_json())?;
    } else {
        print!("{}", summary.to_text());
    }
    Ok(Outcome::Ok)
}

fn sweep(a: &SweepArgs) -> anyhow::Result<Outcome> {
    anyhow::ensure!(a.apps >= 1, "--apps must be at least 1");
    for (name, n) in [
        ("--min-screens", a.min_screens),
        ("--max-screens", a.max_screens),
    ] {
        anyhow::ensure!(
            (sage_explore::MIN_SCREENS..=sage_explore::MAX_SCREENS).contains(&n),
            "{name} {n} is outside {}..={}",
            sage_explore::MIN_SCREENS,
            sage_explore::MAX_SCREENS
        );
    }
    anyhow::ensure!(
        a.min_screens <= a.max_screens,
        "--min-screens {} is above --max-screens {}",
        a.min_screens,
        a.max_screens
    );
    let cfg = SweepConfig {
        apps: a.apps,
        first_seed: a.first_seed,
        min_screens: a.min_screens,
        max_screens: a.max_screens,
        steps: a.steps,
        tasks: a.tasks,
        bootstrap: a.bootstrap,
        out: a.out.clone(),
        keep: a.keep,
    };
    let start = std::time::Instant::now();
    if !a.json {
        println!("{TABLE_HEADER}");
    }
    let rows = run_sweep(&cfg, |row| {
        if !a.json {
            println!("{}", row.to_line());
        }
    });
    let seconds = start.elapsed().as_secs_f64();
    let failed: Vec<u64> = rows
        .iter()
        .filter(|r| !r.finished())
        .map(|r| r.seed)
        .collect();
    if a.json {
        print_json(&serde_json::json!({
            "apps": rows.len(),
            "finished": rows.len() - failed.len(),
            "failed_seeds": failed,
            "seconds": seconds,
            "rows": rows.iter().map(crate::demo::sweep::SweepRow::to_json).collect::<Vec<_>>(),
        }))?;
    } else {
        println!(
            "{} of {} apps went through every stage in {seconds:.1} s",
            rows.len() - failed.len(),
            rows.len()
        );
    }
    if failed.is_empty() {
        Ok(Outcome::Ok)
    } else {
        eprintln!(
            "sage: {} apps did not finish (seeds {failed:?}); their run folders are under {}",
            failed.len(),
            a.out.display()
        );
        Ok(Outcome::Failed)
    }
}
