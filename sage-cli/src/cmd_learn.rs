//! `sage learn`: train the learned agent on dataset folders, and the regime comparison
//! (data, three trainings, offline and online evaluation) in the paper's Table 2 layout.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context as _;
use sage_eval::{
    BootstrapConfig, CoordSystem, DatasetBuilder, DatasetConfig, ExportFormat, MatcherPreset,
    OfflineReport, OnlineConfig, OnlineReport, PromptVariant, Resample, Scored, SplitBy,
    TemplateTeacher, read_test_samples, run_agent, score, write_dataset,
};
use sage_learn::{
    AppData, CompareConfig, ComparisonTable, LearnedAgent, Model, ModelConfig, Regime,
    RegimeResult, SplitData, TableLine, TrainConfig, build_app_data, comparison_table,
    macro_f1_interval, mixed_scores, prepare, read_training_records, train, trusted_score,
};

use crate::util::{Outcome, print_json, progress};

/// Arguments of `sage learn`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Train a small agent on sage's datasets, on the CPU, and compare the paper's regimes.\n\n\
The learned agent reads what a model reads in a dataset (goal, previous actions, the prior's steps, the \
screen's element list as text) and answers in the dataset's response format, so `sage eval offline` and \
`sage eval online` score it like any agent (`--agent learned --model DIR`). It is a cross-encoder-like \
scorer over the step's candidate actions with a three-way reliability head (candle, CPU).\n\n\
Regimes: `no-prior` (the prior removed from every input), `sft-clean` (only clean priors, the action as \
target: the paper's SFT), `sage` (the D_Pi mixture with the reliability decisions as targets).\n\n\
`sage learn compare` builds the data from generated apps (train apps A, other test apps B), trains the \
three regimes, scores them offline and online on the drifted apps B, and prints the Table 2 layout with \
its own timing and peak memory.",
    after_help = "Examples:\n  \
sage dataset build ... --out data/mix\n  \
sage learn train --dataset data/mix --regime sage --seed 1 --out models/sage\n  \
sage eval agent --agent learned --model models/sage --test data/mix/test_samples.jsonl --out preds/sage.jsonl\n  \
sage eval offline --test data/mix/test_samples.jsonl --pred preds/sage.jsonl\n  \
sage eval online --app app_v2.json --graph graph_v1.json --agent learned --model models/sage\n  \
sage learn compare --out learn-out\n  \
sage learn compare --train-apps 6 --test-apps 2 --steps 300 --epochs 4 --json"
)]
pub struct LearnArgs {
    #[command(subcommand)]
    command: LearnCommand,
}

#[derive(Debug, clap::Subcommand)]
enum LearnCommand {
    /// Train a model on the training files of one or more dataset folders.
    Train(TrainArgs),
    /// Build data from generated apps, train the three regimes, evaluate offline and
    /// online, and print the Table 2 layout.
    Compare(CompareArgs),
}

/// The training flags shared by `train` and `compare`.
#[derive(Debug, Clone, clap::Args)]
struct TrainFlags {
    /// Passes over the training steps.
    #[arg(long, default_value_t = TrainConfig::default().epochs)]
    epochs: usize,
    /// Steps per batch.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    batch: usize,
    /// AdamW learning rate.
    #[arg(long, default_value_t = TrainConfig::default().lr)]
    lr: f64,
    /// Hidden width of the candidate scorer.
    #[arg(long, default_value_t = TrainConfig::default().hidden)]
    hidden: usize,
    /// Threads of each training's matrix products (the weights do not depend on it).
    #[arg(long, default_value_t = TrainConfig::default().threads)]
    threads: usize,
}

impl TrainFlags {
    fn config(&self, regime: Regime, seed: u64) -> TrainConfig {
        TrainConfig {
            regime,
            seed,
            epochs: self.epochs,
            batch: self.batch,
            lr: self.lr,
            hidden: self.hidden,
            threads: self.threads,
            ..TrainConfig::default()
        }
    }
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    /// A dataset folder written by `sage dataset build` (its train.json or train.jsonl);
    /// repeat to train on several.
    #[arg(long, required = true, value_name = "DIR")]
    dataset: Vec<PathBuf>,
    /// no-prior, sft-clean or sage.
    #[arg(long, value_parser = parse_regime)]
    regime: Regime,
    /// Seed of the initial weights and the batch order.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The model folder to write (model.safetensors, model.json).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    train: TrainFlags,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
struct CompareArgs {
    /// Output folder: datasets, models, predictions, reports, table.md, table.json.
    #[arg(long, default_value = "sage-learn-out")]
    out: PathBuf,
    /// Generated apps the models are trained on (A).
    #[arg(long, default_value_t = 20)]
    train_apps: usize,
    /// Other generated apps they are tested on (B); no package of A.
    #[arg(long, default_value_t = 5)]
    test_apps: usize,
    /// SAGE exploration steps per app.
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Functional screens per generated app.
    #[arg(long, default_value_t = sage_explore::DEFAULT_SCREENS)]
    screens: usize,
    /// Run seed: exploration, drift, perturbation, splits, training, bootstrap.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bootstrap replicates for the intervals.
    #[arg(long, default_value_t = 1000)]
    bootstrap: usize,
    /// Online tasks per test app (0: no online evaluation).
    #[arg(long, default_value_t = 20)]
    tasks: usize,
    #[command(flatten)]
    train: TrainFlags,
    /// Print the comparison as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// The `--model` flag of `--agent learned`.
#[derive(Debug, Clone, clap::Args)]
pub struct LearnedModelArgs {
    /// The model folder of `--agent learned` (written by `sage learn train`).
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
}

impl LearnedModelArgs {
    /// Loads the learned agent named by `--model`.
    pub fn agent(&self) -> anyhow::Result<LearnedAgent> {
        let dir = self.model.as_deref().context(
            "--agent learned needs --model DIR (a folder written by `sage learn train`)",
        )?;
        let model =
            Model::load(dir).with_context(|| format!("loading the model in {}", dir.display()))?;
        Ok(LearnedAgent::new(Arc::new(model)))
    }
}

fn parse_regime(s: &str) -> Result<Regime, String> {
    s.parse()
}

/// Runs `sage learn`.
pub fn run(args: LearnArgs) -> anyhow::Result<Outcome> {
    // The output folder's rule (crate::owned): stale files of an earlier run removed.
    let (out, owner) = match &args.command {
        LearnCommand::Train(a) => (&a.out, "learn train"),
        LearnCommand::Compare(a) => (&a.out, "learn compare"),
    };
    let owned = crate::owned::OwnedDir::open(out, owner, "--out")?;
    let outcome = match args.command {
        LearnCommand::Train(a) => run_train(&a),
        LearnCommand::Compare(a) => run_compare(&a),
    }?;
    owned.finish()?;
    Ok(outcome)
}

fn train_bar(total: u64, what: &str) -> indicatif::ProgressBar {
    let bar = progress(total, what);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>10} [{bar:40}] {pos}/{len} batches, {msg} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

fn run_train(a: &TrainArgs) -> anyhow::Result<Outcome> {
    let start = Instant::now();
    let mut records = Vec::new();
    for d in &a.dataset {
        records.extend(read_training_records(d)?);
    }
    let (examples, prepared) = prepare(&records, a.regime);
    let cfg = a.train.config(a.regime, a.seed);
    let bar = train_bar(0, a.regime.as_str());
    let (model, report) = train(&examples, &cfg, |p| {
        bar.set_length(p.batches_total as u64);
        bar.set_position(p.batches_done as u64);
        bar.set_message(format!("epoch {} loss {:.4}", p.epoch, p.loss));
    })?;
    bar.finish_and_clear();
    model.save(&a.out)?;
    let seconds = start.elapsed().as_secs_f64();
    if a.json {
        print_json(&serde_json::json!({
            "regime": a.regime.as_str(),
            "prepared": prepared,
            "epoch_loss": report.epoch_loss,
            "model": a.out,
            "seconds": seconds,
        }))?;
    } else {
        println!(
            "{}: {} of {} training steps kept ({} not in the regime, {} without a matching candidate); \
             loss {} over {} epochs; model written to {} in {seconds:.1} s",
            a.regime,
            prepared.kept,
            prepared.records,
            prepared.not_in_regime,
            prepared.no_candidate,
            report
                .epoch_loss
                .iter()
                .map(|l| format!("{l:.4}"))
                .collect::<Vec<_>>()
                .join(" -> "),
            cfg.epochs,
            a.out.display()
        );
    }
    Ok(Outcome::Ok)
}

/// Peak resident memory of this process (VmHWM), in MiB, where Linux reports it.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// CPU time of this process so far (user + system, all threads), in seconds, where
/// Linux reports it (`/proc/self/stat`, in clock ticks of 1/100 s).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces):
    // state is field 3, utime 14 and stime 15.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Wall and CPU time of the phases of a run.
struct Phases {
    rows: Vec<(String, f64, Option<f64>)>,
    wall: Instant,
    cpu: Option<f64>,
}

impl Phases {
    fn new() -> Phases {
        Phases {
            rows: Vec::new(),
            wall: Instant::now(),
            cpu: cpu_seconds(),
        }
    }

    /// Ends the current phase under `name` and starts the next.
    fn end(&mut self, name: &str) {
        let cpu = cpu_seconds();
        let used = match (cpu, self.cpu) {
            (Some(now), Some(then)) => Some(now - then),
            _ => None,
        };
        self.rows
            .push((name.to_string(), self.wall.elapsed().as_secs_f64(), used));
        self.wall = Instant::now();
        self.cpu = cpu;
    }
}

/// `f` over `items` on two threads, results in item order: the same results as one
/// thread would give, since every item is computed alone.
fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Slots<R> = std::sync::Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    if let Ok(mut v) = slots.lock() {
                        v[i] = Some(r);
                    }
                }
            });
        }
    });
    slots
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}

/// Results of parallel jobs, one slot per job in job order.
type Slots<T> = std::sync::Mutex<Vec<Option<T>>>;

/// Picks app seeds from 1 upward, skipping a seed whose package was already taken, and
/// builds the data of each (two at a time).
fn build_apps(cfg: &CompareConfig) -> anyhow::Result<Vec<AppData>> {
    let want = cfg.train_apps + cfg.test_apps;
    let mut seeds = Vec::with_capacity(want);
    let mut packages = std::collections::BTreeSet::new();
    let mut s = 0u64;
    while seeds.len() < want {
        s += 1;
        anyhow::ensure!(
            s < 10_000,
            "fewer than {want} distinct packages among the generated apps"
        );
        let app = sage_explore::generate(s, cfg.screens)
            .with_context(|| format!("generating sim:gen:{s}"))?;
        if packages.insert(app.package.clone()) {
            seeds.push(s);
        }
    }
    let bar = progress(seeds.len() as u64, "apps");
    let next = AtomicUsize::new(0);
    let results: Slots<anyhow::Result<Option<AppData>>> =
        std::sync::Mutex::new((0..seeds.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&seed) = seeds.get(i) else { break };
                    let r = build_app_data(seed, cfg).map_err(anyhow::Error::from);
                    bar.inc(1);
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut out = Vec::with_capacity(seeds.len());
    for r in results.into_inner().unwrap_or_default() {
        match r {
            Some(Ok(Some(app))) => out.push(app),
            Some(Ok(None)) => {}
            Some(Err(e)) => return Err(e),
            None => anyhow::bail!("an app worker stopped early"),
        }
    }
    anyhow::ensure!(
        out.len() > cfg.test_apps,
        "only {} of the generated apps gave priors",
        out.len()
    );
    Ok(out)
}

/// Writes one dataset folder from `apps` (Full-CoT, ShareGPT, absolute coordinates).
fn write_apps_dataset(
    apps: &[&AppData],
    dir: &Path,
    weights: [f64; 6],
    test_fraction: f64,
    seed: u64,
) -> anyhow::Result<usize> {
    let config = DatasetConfig {
        variant: PromptVariant::FullCot,
        format: ExportFormat::Sharegpt,
        coords: CoordSystem::Abs,
        test_fraction,
        seed,
        split_by: SplitBy::Task,
        weights,
        // The learned agent reads the element list as text, never the images: keep the
        // screens' own coordinates, the ones the online episodes act in.
        max_pixels: None,
        tool_format: sage_eval::ToolFormat::Text,
    };
    let mut builder = DatasetBuilder::new(config);
    for app in apps {
        builder.add_graph(&app.graph, dir.to_path_buf());
    }
    for app in apps {
        builder.add_perturbed(app.perturbed.iter().cloned())?;
    }
    let ds = builder.build()?;
    let n = ds.train.len();
    write_dataset(&ds, dir, &TemplateTeacher)
        .with_context(|| format!("writing the dataset into {}", dir.display()))?;
    Ok(n)
}

/// Who acts in an online run of the comparison.
enum Actor {
    /// A trained model.
    Learned(Arc<Model>),
    /// A hand-written reference agent.
    Reference(sage_eval::ReferenceAgent),
    /// A trained model's agent, ready to act (with its name and episode log).
    Agent(LearnedAgent),
}

/// A model of the comparison.
struct Trained {
    name: String,
    model: Arc<Model>,
}

fn write_preds(path: &Path, preds: &[sage_eval::Prediction]) -> anyhow::Result<()> {
    let mut text = String::with_capacity(preds.len() * 300);
    for p in preds {
        text.push_str(&serde_json::to_string(p)?);
        text.push('\n');
    }
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    sage_graph::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

fn run_compare(a: &CompareArgs) -> anyhow::Result<Outcome> {
    anyhow::ensure!(a.train_apps >= 1, "--train-apps must be at least 1");
    anyhow::ensure!(a.test_apps >= 1, "--test-apps must be at least 1");
    let start = Instant::now();
    let cpu_start = cpu_seconds();
    let mut phases = Phases::new();
    let cfg = CompareConfig {
        train_apps: a.train_apps,
        test_apps: a.test_apps,
        screens: a.screens,
        steps: a.steps,
        seed: a.seed,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    // 1. Apps: generate, drift, explore, priors, perturbations.
    let apps = build_apps(&cfg)?;
    let n_test = a.test_apps.min(apps.len() - 1);
    let (train_apps, test_apps) = apps.split_at(apps.len() - n_test);
    phases.end("apps (generate, explore, priors, perturb)");

    // 2. Datasets: the mixture and the clean set over A (same split), all of B as test.
    let data = a.out.join("data");
    let a_refs: Vec<&AppData> = train_apps.iter().collect();
    let b_refs: Vec<&AppData> = test_apps.iter().collect();
    let mix_dir = data.join("mix");
    let clean_dir = data.join("clean");
    let unseen_dir = data.join("unseen");
    write_apps_dataset(&a_refs, &mix_dir, [1.0; 6], 0.2, a.seed)?;
    write_apps_dataset(
        &a_refs,
        &clean_dir,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        0.2,
        a.seed,
    )?;
    write_apps_dataset(&b_refs, &unseen_dir, [1.0; 6], 1.0, a.seed)?;
    phases.end("datasets");

    // 3. Training: the three regimes, two at a time (each on one thread: the same weights
    // as alone).
    let mix = read_training_records(&mix_dir)?;
    let clean = read_training_records(&clean_dir)?;
    let jobs: [(Regime, &[sage_learn::Record]); 3] = [
        (Regime::NoPrior, &clean),
        (Regime::SftClean, &clean),
        (Regime::Sage, &mix),
    ];
    let prepared: Vec<_> = jobs
        .iter()
        .map(|(r, recs)| (*r, prepare(recs, *r)))
        .collect();
    let total: u64 = prepared
        .iter()
        .map(|(_, (ex, _))| (ex.len().div_ceil(a.train.batch.max(1)) * a.train.epochs) as u64)
        .sum();
    let bar = train_bar(total, "training");
    let done = AtomicUsize::new(0);
    let losses: std::sync::Mutex<Vec<String>> =
        std::sync::Mutex::new(vec![String::new(); prepared.len()]);
    let next = AtomicUsize::new(0);
    let results: Slots<sage_learn::Result<(Model, sage_learn::TrainReport)>> =
        std::sync::Mutex::new((0..prepared.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some((regime, (examples, _))) = prepared.get(i) else {
                        break;
                    };
                    let mut last = 0usize;
                    let r = train(examples, &a.train.config(*regime, a.seed), |p| {
                        let d = done.fetch_add(p.batches_done - last, Ordering::Relaxed)
                            + p.batches_done
                            - last;
                        last = p.batches_done;
                        if let Ok(mut l) = losses.lock() {
                            l[i] = format!("{regime} {:.3}", p.loss);
                            bar.set_message(
                                l.iter()
                                    .filter(|s| !s.is_empty())
                                    .cloned()
                                    .collect::<Vec<_>>()
                                    .join(", "),
                            );
                        }
                        bar.set_position(d as u64);
                    });
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let models_dir = a.out.join("models");
    let mut trained: Vec<Trained> = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    for ((regime, (_, st)), r) in prepared
        .iter()
        .zip(results.into_inner().unwrap_or_default())
    {
        let (model, report) = r.context("a training worker stopped early")??;
        model.save(&models_dir.join(regime.as_str()))?;
        notes.push(format!(
            "- {regime}: {} of {} training steps ({} not in the regime, {} without a matching candidate); loss {:.3} -> {:.3} over {} epochs.",
            st.kept,
            st.records,
            st.not_in_regime,
            st.no_candidate,
            report.epoch_loss.first().copied().unwrap_or(f32::NAN),
            report.epoch_loss.last().copied().unwrap_or(f32::NAN),
            report.epoch_loss.len()
        ));
        trained.push(Trained {
            name: regime.as_str().to_string(),
            model: Arc::new(model),
        });
    }
    // The untrained network of the sage regime: what the training adds.
    let fresh = Model::new(ModelConfig {
        trained_on: 0,
        epochs: 0,
        final_loss: f32::NAN,
        ..trained[2].model.config.clone()
    })?;
    trained.insert(
        0,
        Trained {
            name: "untrained".into(),
            model: Arc::new(fresh),
        },
    );
    phases.end("training (three regimes)");

    // 4. Offline: every model on the held-out tasks of A and on all of B.
    let boot = BootstrapConfig {
        b: a.bootstrap,
        seed: a.seed,
        resample: Resample::Steps,
    };
    let mut splits = Vec::new();
    for (title, dir, n_apps, key) in [
        (
            "Seen apps (A), held-out tasks",
            &mix_dir,
            train_apps.len(),
            "seen",
        ),
        ("Unseen apps (B)", &unseen_dir, test_apps.len(), "unseen"),
    ] {
        let test = dir.join("test_samples.jsonl");
        let samples = read_test_samples(&test)?;
        let bar = progress((samples.len() * trained.len()) as u64, key);
        // Two models at a time; each model's answers do not depend on the others'.
        let done = AtomicUsize::new(0);
        let evaluated = par_map(&trained, |m| -> anyhow::Result<_> {
            let mut agent = LearnedAgent::new(Arc::clone(&m.model)).with_name(m.name.clone());
            let mut last = 0usize;
            let preds = run_agent(&mut agent, &samples, dir, |j| {
                let d = done.fetch_add(j - last, Ordering::Relaxed) + j - last;
                last = j;
                bar.set_position(d as u64);
            })?;
            write_preds(
                &a.out
                    .join("eval")
                    .join(key)
                    .join(format!("{}.jsonl", m.name)),
                &preds,
            )?;
            let scored = score(&samples, &preds, MatcherPreset::AndroidControl)?;
            Ok((scored, trusted_score(&samples, &preds)))
        });
        bar.finish_and_clear();
        let mut scored: Vec<Scored> = Vec::new();
        let mut trusted = Vec::new();
        for r in evaluated {
            let (s, t) = r?;
            scored.push(s);
            trusted.push(t);
        }
        anyhow::ensure!(
            scored.len() == trained.len(),
            "an evaluation worker stopped early"
        );
        let no_prior = &scored[1];
        let jobs: Vec<_> = trained.iter().zip(&scored).zip(trusted).collect();
        let rows = par_map(&jobs, |((m, s), t)| {
            let mixed = mixed_scores(s, no_prior);
            let decides = m.model.config.regime.states_decision();
            RegimeResult {
                name: m.name.clone(),
                offline: OfflineReport::new(&m.name, &mixed, &boot),
                macro_f1: macro_f1_interval(&s.steps, &boot).filter(|_| decides),
                trusted: t.clone().filter(|_| decides),
            }
        });
        splits.push(SplitData {
            title: title.to_string(),
            samples: samples.len(),
            apps: n_apps,
            rows,
        });
    }
    phases.end("offline evaluation");

    // 5. Online: the trained models act on the drifted apps B, and beside them the
    // hand-written reference agents on the same tasks (what the tasks allow).
    let mut online = Vec::new();
    let mut online_no_prior = None;
    if a.tasks > 0 {
        let ocfg = OnlineConfig {
            tasks: a.tasks,
            seed: a.seed,
            bootstrap: BootstrapConfig { b: 0, ..boot },
            ..OnlineConfig::default()
        };
        let actors: Vec<(String, Actor)> = trained
            .iter()
            .skip(1)
            .map(|m| (m.name.clone(), Actor::Learned(Arc::clone(&m.model))))
            .chain(
                [
                    sage_eval::ReferenceAgent::NoPrior,
                    sage_eval::ReferenceAgent::BlindFollow,
                    sage_eval::ReferenceAgent::Gated,
                ]
                .into_iter()
                .map(|r| (format!("{r} (hand-written)"), Actor::Reference(r))),
            )
            .collect();
        let bar = progress((test_apps.len() * actors.len()) as u64, "online");
        // Every (agent, app) run alone, two at a time.
        let jobs: Vec<(&(String, Actor), &AppData)> = actors
            .iter()
            .flat_map(|m| test_apps.iter().map(move |app| (m, app)))
            .collect();
        let results = par_map(&jobs, |((name, actor), app)| -> anyhow::Result<_> {
            let perturber = sage_perturb::Perturber::new(
                &app.graph,
                &app.priors,
                sage_perturb::PerturbConfig::default(),
            )?;
            let trace = Arc::new(std::sync::Mutex::new(Vec::new()));
            // A fresh agent per episode: a clone of the learned one (sharing its trace),
            // or a new reference agent.
            let proto = match actor {
                Actor::Learned(model) => Actor::Agent(
                    LearnedAgent::new(Arc::clone(model))
                        .with_name(name.clone())
                        .with_trace(Arc::clone(&trace)),
                ),
                Actor::Reference(r) => Actor::Reference(*r),
                Actor::Agent(agent) => Actor::Agent(agent.clone()),
            };
            let mut make = || -> Box<dyn sage_eval::Agent> {
                match &proto {
                    Actor::Agent(agent) => Box::new(agent.clone()),
                    Actor::Reference(r) => r.build(&[]),
                    Actor::Learned(model) => Box::new(LearnedAgent::new(Arc::clone(model))),
                }
            };
            let r = match sage_eval::evaluate_online(
                &sage_eval::OnlineSetup {
                    app_v2: &app.v2,
                    graph_v1: &app.graph,
                    priors: &app.priors,
                    perturber: &perturber,
                    describer: &sage_prior::XmlDescriber,
                },
                &mut make,
                &ocfg,
                |_, _| {},
            ) {
                Ok(r) => Some(r),
                Err(sage_eval::EvalError::NoOnlineTask) => None,
                Err(e) => return Err(e).with_context(|| format!("online on {}", app.package)),
            };
            bar.inc(1);
            let steps = trace
                .lock()
                .map(|mut v| std::mem::take(&mut *v))
                .unwrap_or_default();
            Ok(r.map(|r| (r, steps)))
        });
        anyhow::ensure!(
            results.len() == jobs.len(),
            "an online worker stopped early"
        );
        let mut results = results.into_iter();
        let mut reference_none = None;
        for (name, actor) in &actors {
            let mut runs: Vec<(String, OnlineReport)> = Vec::new();
            // The episode log: every step each episode answered, in episode order.
            let mut log = String::new();
            for app in test_apps {
                if let Some((r, steps)) = results.next().transpose()?.flatten() {
                    for mut s in steps {
                        s["app"] = serde_json::json!(app.package);
                        log.push_str(&serde_json::to_string(&s)?);
                        log.push('\n');
                    }
                    runs.push((app.package.clone(), r));
                }
            }
            let file = match actor {
                Actor::Reference(r) => format!("reference_{r}"),
                Actor::Learned(_) | Actor::Agent(_) => name.clone(),
            };
            if !matches!(actor, Actor::Reference(_)) {
                let path = a
                    .out
                    .join("eval")
                    .join(format!("online_{file}_steps.jsonl"));
                std::fs::write(&path, log)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            if runs.is_empty() {
                continue;
            }
            let pooled = OnlineReport::pool(&runs, BootstrapConfig { b: 0, ..boot })?;
            let path = a.out.join("eval").join(format!("online_{file}.json"));
            sage_graph::write_atomic(
                &path,
                (serde_json::to_string_pretty(&pooled.to_json())? + "\n").as_bytes(),
            )
            .with_context(|| format!("writing {}", path.display()))?;
            let none = pooled.success.get(sage_eval::NO_PRIOR).copied();
            let baseline = match actor {
                Actor::Reference(r) => {
                    if *r == sage_eval::ReferenceAgent::NoPrior {
                        reference_none = none;
                    }
                    reference_none
                }
                Actor::Learned(m) => {
                    if m.config.regime == Regime::NoPrior {
                        online_no_prior = none;
                    }
                    online_no_prior
                }
                Actor::Agent(_) => online_no_prior,
            };
            online.push(TableLine {
                name: name.clone(),
                online: pooled,
                baseline,
            });
        }
        bar.finish_and_clear();
    }
    phases.end("online evaluation");

    let seconds = start.elapsed().as_secs_f64();
    let cpu_total = cpu_seconds().zip(cpu_start).map(|(a, b)| a - b);
    let rss = peak_rss_mib();
    let cpu_text = |c: Option<f64>| c.map_or_else(|| "unknown".into(), |c| format!("{c:.1} s"));
    notes.insert(0, "Training steps per regime:\n".into());
    notes.push(String::new());
    notes.push(
        "Timing (this run; CPU is user + system time of all threads, so CPU / 2 is the \
         wall time on two otherwise idle cores):\n"
            .into(),
    );
    for (what, wall, cpu) in &phases.rows {
        notes.push(format!(
            "- {what}: {wall:.1} s wall, {} CPU",
            cpu_text(*cpu)
        ));
    }
    notes.push(format!(
        "- total: {seconds:.1} s wall, {} CPU; peak resident memory {}",
        cpu_text(cpu_total),
        rss.map_or_else(|| "unknown".into(), |m| format!("{m:.0} MiB"))
    ));
    let timing: Vec<serde_json::Value> = phases
        .rows
        .iter()
        .map(|(what, wall, cpu)| serde_json::json!({"phase": what, "wall_s": wall, "cpu_s": cpu}))
        .collect();
    let table = ComparisonTable {
        config: cfg,
        splits,
        online,
        online_no_prior,
        notes,
    };
    let md = comparison_table(&table);
    sage_graph::write_atomic(&a.out.join("table.md"), md.as_bytes())
        .with_context(|| format!("writing {}", a.out.join("table.md").display()))?;
    let json = serde_json::json!({
        "table": table,
        "timing": timing,
        "seconds": seconds,
        "cpu_seconds": cpu_total,
        "peak_rss_mib": rss,
        "apps": apps.iter().map(|x| serde_json::json!({"seed": x.app_seed, "package": x.package,
            "priors": x.priors.len()})).collect::<Vec<_>>(),
        "train_apps": train_apps.len(),
    });
    sage_graph::write_atomic(
        &a.out.join("table.json"),
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )
    .with_context(|| format!("writing {}", a.out.join("table.json").display()))?;
    if a.json {
        print_json(&json)?;
    } else {
        print!("{md}");
    }
    Ok(Outcome::Ok)
}
