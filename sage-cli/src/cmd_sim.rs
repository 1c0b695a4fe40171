//! `sage sim`: generate, drift, inspect, exercise and serve simulated apps.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context as _, bail};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_explore::{
    DEFAULT_SCREENS, Device, DriftSettings, FaultConfig, ScreenKind, ScreenRole, Section, SimApp,
    SimDevice, SimTruth, drift,
};
use sage_graph::{Action, Screen, Target};
use serde_json::json;

use crate::util::{Outcome, print_json, progress};

const LONG_ABOUT: &str = "\
Simulated apps: apps as data (a versioned app.json: screens with widget trees that render \
to uiautomator XML, activities, transitions on controls, the Android back stack) run by a \
simulated phone that explorers drive exactly like a device. The simulator is hard in the \
ways real apps are hard: dynamic feeds, long homogeneous lists, ads and promo overlays, \
tabs and drawers, BACK quirks, login walls, a first-run permission dialog, crashes and slow \
screens; and it injects device faults on demand (--faults).

Apps are given as `sim:gen:SEED` or `sim:gen:ARCHETYPE:SEED` (generated on the fly with \
the default size) or \
`sim:PATH` / `PATH` (an app.json). See docs/simulator.md.";

const EXAMPLES: &str = "\
Examples:
  sage sim generate --seed 7 --out app.json
  sage sim generate --seed 7 --screens 250 --out big.json --json
  sage sim generate --seed 7 --archetype login-first --out login.json
  sage sim info sim:gen:utility:7
  sage sim generate --seed 7 --out calm.json --realism dynamic_content=off,crashes=off
  sage sim drift app.json --seed 1 --out app_v2.json          # also writes app_v2.drift.json
  sage sim info sim:gen:7
  sage sim run --app app.json --steps 10000 --seed 1 --json   # throughput and peak memory
  sage sim run --app sim:gen:7 --steps 2000 --faults all=0.1 --screenshots shots/";

/// Arguments of `sage sim`.
#[derive(Debug, clap::Args)]
#[command(long_about = LONG_ABOUT, after_help = EXAMPLES)]
pub struct SimArgs {
    #[command(subcommand)]
    command: SimCommand,
}

#[derive(Debug, clap::Subcommand)]
enum SimCommand {
    #[command(about = "Generate an app of realistic size and shape, deterministically from a seed")]
    Generate(GenerateArgs),
    #[command(
        about = "Make version 2 of an app (renamed controls, moved entry points, added and removed steps, detours, re-obfuscated resource-ids) and log what changed"
    )]
    Drift(DriftArgs),
    /// Print the size and shape of an app as JSON.
    Info(InfoArgs),
    #[command(
        about = "Drive an app with a random monkey and print throughput, coverage, faults and peak memory"
    )]
    Run(RunArgs),
    /// Serve a simulated app as an Android device over the ADB protocol.
    ServeAdb(crate::adb::serve::ServeAdbArgs),
}

const GENERATE_ABOUT: &str = "\
Generate an app: bottom tabs and a navigation drawer, a feed whose cards open one detail \
template, search with results, a settings tree 3-5 levels deep, feature areas with lists, \
detail pages, forms and dialogs, a sign-in wall with screens behind it, promo overlays, ad \
cards and banners, and the quirks (slow, crashy, BACK-to-home screens). About N functional \
screens (default 120) in 10-40 activities. --archetype picks another structure (no \
bottom navigation, onboarding, login-first, utility, webview; docs/simulator.md). The same \
seed, N and archetype give byte-identical files.";

/// Arguments of `sage sim generate`.
#[derive(Debug, clap::Args)]
#[command(long_about = GENERATE_ABOUT)]
struct GenerateArgs {
    /// Generator seed.
    #[arg(long, value_name = "S")]
    seed: u64,
    /// Number of functional screens (40-2000), including those behind the login wall.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_SCREENS)]
    screens: usize,
    /// Where to write app.json.
    #[arg(long, value_name = "PATH")]
    out: PathBuf,
    /// Realism switches written into the app (`realism` in app.json; every one is on
    /// by default): `NAME=on|off[,NAME=on|off...]`, NAME one of dynamic_content,
    /// homogeneous_lists, distraction, selected_state, back_quirks, login_walls,
    /// permission_dialog, crashes, slow_screens (`-` for `_` also accepted).
    #[arg(long, value_name = "SPEC")]
    realism: Option<String>,
    /// Simulated seconds each device action takes (1-600; default 3).
    #[arg(long, value_name = "S")]
    seconds_per_action: Option<u32>,
    /// The app's structure: tabs (bottom navigation, the default), drawer (no bottom
    /// navigation), onboarding (pages before home on the first start), login-first (a
    /// welcome screen with sign-in and a guest path on every start), utility (tools,
    /// settings and forms; no feed), webview (articles in a web view), or mixed (the
    /// archetype the seed picks: seeds 1-6 are the six in this order, then again).
    #[arg(long, value_name = "NAME", default_value = "tabs")]
    archetype: String,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

const DRIFT_ABOUT: &str = "\
Apply the drift seen between real app versions to an app: controls renamed, entry points \
moved to another screen, a step added (an intermediate screen) or removed (a shortcut), a \
detour inserted (an interstitial dialog), every resource-id re-obfuscated. Writes the new \
app and a JSON log of every change (--log, default OUT with `.drift.json`). The same app \
and seed give byte-identical files. The log format is in docs/formats.md.";

/// Arguments of `sage sim drift`.
#[derive(Debug, clap::Args)]
#[command(long_about = DRIFT_ABOUT)]
struct DriftArgs {
    /// The app to drift (app.json, or sim:gen:SEED).
    app: String,
    /// Drift seed.
    #[arg(long, value_name = "S")]
    seed: u64,
    /// Where to write the new app.json.
    #[arg(long, value_name = "PATH")]
    out: PathBuf,
    /// Where to write the change log (default: OUT with extension `.drift.json`).
    #[arg(long, value_name = "PATH")]
    log: Option<PathBuf>,
    /// Controls to rename.
    #[arg(long, default_value_t = DriftSettings::default().renames)]
    renames: usize,
    /// Entry points to move.
    #[arg(long, default_value_t = DriftSettings::default().moves)]
    moves: usize,
    /// Steps to add.
    #[arg(long, default_value_t = DriftSettings::default().added_steps)]
    added_steps: usize,
    /// Steps to remove.
    #[arg(long, default_value_t = DriftSettings::default().removed_steps)]
    removed_steps: usize,
    /// Detours to insert.
    #[arg(long, default_value_t = DriftSettings::default().detours)]
    detours: usize,
    /// Keep the resource-ids as they are.
    #[arg(long)]
    keep_ids: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

/// Arguments of `sage sim info`.
#[derive(Debug, clap::Args)]
struct InfoArgs {
    /// The app (app.json, or sim:gen:SEED).
    app: String,
}

const RUN_ABOUT: &str = "\
Drive a simulated app with a seeded random monkey (taps on clickable nodes, BACK, \
relaunch when it left the app): every step observes (renders and parses the uiautomator \
XML) and acts. Prints steps per second, truth screens visited, faults injected and the \
peak resident memory of the process (VmHWM), e.g. to check that a 10,000-step run stays \
lean. With --screenshots DIR each observation's PNG is written to DIR as it is taken and \
dropped.";

/// Arguments of `sage sim run`.
#[derive(Debug, clap::Args)]
#[command(long_about = RUN_ABOUT)]
struct RunArgs {
    /// The app (app.json, or sim:gen:SEED).
    #[arg(long, value_name = "SPEC")]
    app: String,
    /// Steps (actions) to perform.
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    steps: u64,
    /// Seed of the device and of the monkey.
    #[arg(long, default_value_t = 0, value_name = "S")]
    seed: u64,
    /// Faults to inject: `KIND=RATE[,KIND=RATE...]`, KIND one of dump-fail, stale-dump,
    /// timeout, disconnect, crash, anr, back-elsewhere, no-screenshot, all.
    #[arg(long, value_name = "SPEC")]
    faults: Option<String>,
    /// Take a screenshot with every observation and write it to this folder.
    #[arg(long, value_name = "DIR")]
    screenshots: Option<PathBuf>,
    /// Print the result as JSON instead of a line of text.
    #[arg(long)]
    json: bool,
}

/// Runs `sage sim`.
pub fn run(args: SimArgs) -> anyhow::Result<Outcome> {
    match args.command {
        SimCommand::Generate(a) => run_generate(&a),
        SimCommand::Drift(a) => run_drift(&a),
        SimCommand::Info(a) => run_info(&a),
        SimCommand::Run(a) => run_monkey(&a),
        SimCommand::ServeAdb(a) => crate::adb::serve::run(&a),
    }
}

/// Loads `sim:gen:SEED`, `sim:PATH` or `PATH`.
fn load(spec: &str) -> anyhow::Result<SimApp> {
    let rest = spec.strip_prefix("sim:").unwrap_or(spec);
    if let Some(g) = rest.strip_prefix("gen:") {
        let (archetype, seed) =
            sage_explore::parse_gen_spec(g).with_context(|| format!("app {spec:?}"))?;
        return sage_explore::generate_as(seed, DEFAULT_SCREENS, archetype)
            .with_context(|| format!("app {spec:?}"));
    }
    SimApp::load(Path::new(rest)).with_context(|| format!("loading the app {spec:?}"))
}

fn summary(app: &SimApp) -> serde_json::Value {
    let reach = app.reachable(&app.realism);
    let count =
        |f: &dyn Fn(&sage_explore::SimScreen) -> bool| app.screens.iter().filter(|s| f(s)).count();
    let lists = app
        .screens
        .iter()
        .flat_map(|s| &s.sections)
        .filter(|x| matches!(x, Section::List { .. }))
        .count();
    let settings_depth = app
        .screens
        .iter()
        .filter(|s| s.id.starts_with("settings."))
        .map(|s| s.id.matches('.').count())
        .max()
        .unwrap_or(0);
    json!({
        "package": app.package,
        "label": app.label,
        "seed": app.seed,
        "archetype": app.archetype.name(),
        "screens": app.screens.len(),
        "functional_screens": app.functional_screens(),
        "reachable_without_credentials": reach.len(),
        "activities": app.activities.len(),
        "dialogs": count(&|s| s.kind == ScreenKind::Dialog && s.role == ScreenRole::Functional),
        "drawers": count(&|s| s.kind == ScreenKind::Drawer),
        "promos": count(&|s| s.role == ScreenRole::Distraction),
        "lists": lists,
        "settings_depth": settings_depth,
        "slow_screens": count(&|s| s.slow),
        "crashy_screens": count(&|s| s.crashy),
        "seconds_per_action": app.seconds_per_action,
        "realism": app.realism,
    })
}

fn run_generate(a: &GenerateArgs) -> anyhow::Result<Outcome> {
    let archetype = sage_explore::ArchetypeChoice::parse(&a.archetype)
        .context("--archetype")?
        .of(a.seed);
    let mut app = sage_explore::generate_as(a.seed, a.screens, archetype)?;
    if let Some(spec) = &a.realism {
        app.realism.apply_spec(spec).context("--realism")?;
    }
    if let Some(s) = a.seconds_per_action {
        app.seconds_per_action = s;
    }
    app.validate("--seconds-per-action")?;
    app.save(&a.out)?;
    if a.json {
        let mut s = summary(&app);
        s["out"] = json!(a.out.display().to_string());
        print_json(&s)?;
    } else {
        eprintln!(
            "wrote {} ({}: {} functional screens, {} reachable without credentials, {} activities)",
            a.out.display(),
            app.package,
            app.functional_screens(),
            app.reachable(&app.realism).len(),
            app.activities.len()
        );
    }
    Ok(Outcome::Ok)
}

fn run_drift(a: &DriftArgs) -> anyhow::Result<Outcome> {
    let app = load(&a.app)?;
    let settings = DriftSettings {
        renames: a.renames,
        moves: a.moves,
        added_steps: a.added_steps,
        removed_steps: a.removed_steps,
        detours: a.detours,
        reobfuscate: !a.keep_ids,
    };
    let (v2, log) = drift(&app, a.seed, &settings)?;
    let log_path = a
        .log
        .clone()
        .unwrap_or_else(|| a.out.with_extension("drift.json"));
    if log_path == a.out {
        bail!("--log {} is the same file as --out", log_path.display());
    }
    v2.save(&a.out)?;
    log.save(&log_path)?;
    if a.json {
        print_json(&json!({
            "out": a.out.display().to_string(),
            "log": log_path.display().to_string(),
            "changes": log.changes.len(),
            "screens_before": app.screens.len(),
            "screens_after": v2.screens.len(),
        }))?;
    } else {
        eprintln!(
            "wrote {} and {} ({} changes)",
            a.out.display(),
            log_path.display(),
            log.changes.len()
        );
    }
    Ok(Outcome::Ok)
}

fn run_info(a: &InfoArgs) -> anyhow::Result<Outcome> {
    let app = load(&a.app)?;
    print_json(&summary(&app))?;
    Ok(Outcome::Ok)
}

/// Peak resident set size of this process in MiB (Linux `VmHWM`), when known.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn run_monkey(a: &RunArgs) -> anyhow::Result<Outcome> {
    let app = Arc::new(load(&a.app)?);
    let faults = match &a.faults {
        Some(f) => FaultConfig::parse(f).context("--faults")?,
        None => FaultConfig::none(),
    };
    if let Some(dir) = &a.screenshots {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut dev = SimDevice::shared(Arc::clone(&app), a.seed)
        .with_faults(faults)
        .with_screenshots(a.screenshots.is_some());
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed ^ 0x00C0_FFEE);
    let total = dev.reachable_truth();
    let mut visited: BTreeSet<String> = BTreeSet::new();
    let (mut observes, mut errors) = (0u64, 0u64);
    let bar = progress(a.steps, "simulating");
    let start = Instant::now();
    if dev.restart_app().is_err() {
        errors += 1;
    }
    let package = app.package.clone();
    for step in 0..a.steps {
        let Ok(obs) = dev.observe() else {
            errors += 1;
            continue;
        };
        let action = {
            observes += 1;
            if let (Some(dir), Some(png)) = (&a.screenshots, &obs.screenshot) {
                let path = dir.join(format!("{observes:06}.png"));
                sage_graph::write_atomic(&path, png)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            if let Some(t) = dev.observed_truth() {
                if t.functional {
                    visited.insert(t.id.clone());
                }
            }
            let screen = Screen::parse(&obs.xml, "<sim>")?;
            let clickable: Vec<&sage_graph::Node> = screen
                .nodes
                .iter()
                .filter(|n| n.flags.clickable && n.bounds.area() > 0)
                .collect();
            if obs.package.as_deref() != Some(package.as_str()) && rng.random_bool(0.7) {
                Action::Launch {
                    package: package.clone(),
                    activity: None,
                }
            } else if clickable.is_empty() || rng.random_bool(0.12) {
                Action::Back
            } else {
                let n = clickable[rng.random_range(0..clickable.len())];
                Action::Tap {
                    target: Target::of(&screen, n),
                }
            }
        };
        if dev.perform(&action).is_err() {
            errors += 1;
        }
        if step % 256 == 0 {
            bar.set_position(step);
        }
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let counters = dev.fault_counters();
    let by_kind: serde_json::Map<String, serde_json::Value> = counters
        .iter()
        .map(|(k, n)| (k.name().to_string(), json!(n)))
        .collect();
    let out = json!({
        "app": app.package,
        "steps": a.steps,
        "observes": observes,
        "transient_errors": errors,
        "seconds": seconds,
        "steps_per_second": if seconds > 0.0 { a.steps as f64 / seconds } else { 0.0 },
        "truth_screens_visited": visited.intersection(&total).count(),
        "truth_screens_total": total.len(),
        "faults_injected": counters.total(),
        "faults_by_kind": by_kind,
        "peak_rss_mib": peak_rss_mib(),
    });
    if a.json {
        print_json(&out)?;
    } else {
        println!(
            "{} steps in {seconds:.2} s ({:.0} steps/s, observe+parse+act), {} of {} truth screens, {} faults, peak RSS {}",
            a.steps,
            a.steps as f64 / seconds.max(1e-9),
            visited.intersection(&total).count(),
            total.len(),
            counters.total(),
            peak_rss_mib().map_or_else(|| "unknown".to_string(), |m| format!("{m:.1} MiB"))
        );
    }
    Ok(Outcome::Ok)
}
