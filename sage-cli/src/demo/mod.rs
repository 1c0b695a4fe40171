//! The pipeline behind `sage demo`: glue that calls each stage's library in order and
//! collects what the report shows. Every number in the report comes from this run.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context as _;
use sage_eval::{
    BarSeries, BootstrapConfig, COLUMN_TITLES, CoordSystem, DatasetBuilder, DatasetConfig,
    DatasetStats, ExportFormat, OfflineReport, PromptVariant, ReferenceAgent, Resample, Series,
    SplitBy, TemplateTeacher, bar_chart, line_chart, read_test_samples, run_agent, score,
    write_dataset,
};
use sage_explore::{Policy, SimApp, SimRunReport, SimRunSettings, explore_sim};
use sage_graph::UiGraph;
use sage_perturb::{PerturbConfig, Perturber, write_perturbed};
use sage_prior::{BuildConfig, XmlDescriber, build_priors, write_priors};

use crate::util::progress;

mod report;
pub mod sweep;

pub use report::Summary;

/// How far a demo run got, and its counts so far: what `sage demo sweep` prints for an
/// app whether or not the run finished.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reached {
    /// The last stage begun: `generate`, `drift`, `explore`, `priors`, `perturb`,
    /// `dataset`, `offline`, `online`; `done` when the run finished.
    pub stage: &'static str,
    /// Screens of SAGE's graph of v1.
    pub screens: usize,
    /// Clean priors built from it.
    pub priors: usize,
    /// Perturbed priors.
    pub perturbed: usize,
    /// Step samples of the dataset (train and test).
    pub samples: usize,
    /// Launch overlays in front of the entry screen of the graph.
    pub overlays: usize,
    /// Online tasks run (0 when no prior's endpoint names one v2 screen).
    pub online_tasks: usize,
}

/// Settings of one demo run.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Output folder.
    pub out: PathBuf,
    /// Run seed.
    pub seed: u64,
    /// Exploration budget per policy and app.
    pub steps: u64,
    /// Functional screens of the generated app.
    pub screens: usize,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Online tasks.
    pub tasks: usize,
    /// The generated app's structure.
    pub archetype: sage_explore::Archetype,
}

/// One exploration run of the table: policy x app.
#[derive(Debug, Clone)]
pub struct ExploreRow {
    /// `v1` or `v2`.
    pub app: String,
    /// The policy.
    pub policy: Policy,
    /// The policy's name in tables: `dfs-greedy -random` for DroidBot's shuffle.
    pub name: String,
    /// The run's report (marks at 100/300/600 included).
    pub report: SimRunReport,
    /// `(step, unique screens, activities)` at each mark step.
    pub at_marks: Vec<(u64, u64, u64, u64)>,
    /// The unique-screens curve, one point per step.
    pub curve: Vec<(f64, f64)>,
    /// Wall time of the run.
    pub seconds: f64,
}

impl ExploreRow {
    /// Truth screens visited at each of [`crate::cmd_explore::CURVE_MARKS`] within the
    /// demo's budget (the curve of the demo report).
    pub fn truth_curve(&self) -> Vec<(u64, f64)> {
        self.report
            .marks
            .iter()
            .filter(|x| crate::cmd_explore::CURVE_MARKS.contains(&x.step))
            .map(|x| (x.step, x.truth_visited as f64))
            .collect()
    }
}

/// Marks of the exploration table.
pub const MARKS: [u64; 3] = [100, 300, 600];

/// Runs the whole pipeline and writes everything under `cfg.out`.
pub fn run_demo(cfg: &DemoConfig) -> anyhow::Result<Summary> {
    run_demo_tracked(cfg, &mut Reached::default(), true)
}

/// [`run_demo`], recording in `reached` how far it got; progress bars only with `bars`.
pub fn run_demo_tracked(
    cfg: &DemoConfig,
    reached: &mut Reached,
    bars: bool,
) -> anyhow::Result<Summary> {
    let progress = |len: u64, what: &str| {
        let bar = progress(len, what);
        if !bars {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        bar
    };
    let start = Instant::now();
    reached.stage = "generate";
    let out = &cfg.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut summary = Summary::new(cfg);

    // 1. The apps: v1 and a drifted v2.
    let t = Instant::now();
    let v1 =
        sage_explore::generate_as(cfg.seed, cfg.screens, cfg.archetype).with_context(|| {
            format!(
                "generating an app from seed {} ({})",
                cfg.seed, cfg.archetype
            )
        })?;
    reached.stage = "drift";
    let (v2, drift_log) =
        sage_explore::drift(&v1, cfg.seed, &sage_explore::DriftSettings::default())
            .context("drifting the generated app")?;
    let apps_dir = out.join("apps");
    std::fs::create_dir_all(&apps_dir)?;
    write_json(&apps_dir.join("app_v1.json"), &v1)?;
    write_json(&apps_dir.join("app_v2.json"), &v2)?;
    write_json(&apps_dir.join("app_v2.drift.json"), &drift_log)?;
    summary.app.clone_from(&v1.package);
    summary.drift_changes = drift_log.changes.len();
    summary
        .timing
        .push(("apps".into(), t.elapsed().as_secs_f64()));

    // 2. Exploration: every policy on both versions, XML-only so that every policy is
    // measured with the same dedup; plus one SAGE run of v1 with screenshots, the graph
    // the priors and the dataset's images come from. Runs are independent: two at a time.
    let t = Instant::now();
    reached.stage = "explore";
    let apps: [(&str, Arc<SimApp>); 2] = [("v1", Arc::new(v1)), ("v2", Arc::new(v2))];
    let mut jobs: Vec<ExploreJob> = Vec::new();
    for (name, app) in &apps {
        // The oracle (it reads the simulator's truth; measurement only) is the limit the
        // curves are held against; it feeds no prior or dataset.
        for policy in Policy::ALL {
            jobs.push(ExploreJob {
                app_name: (*name).to_string(),
                app: Arc::clone(app),
                policy,
                droidbot_random: false,
                screenshots: false,
                dir: out.join("explore").join(name).join(policy.name()),
            });
        }
        // DroidBot's greedy searches also run with its `-random` event shuffle, which
        // escapes the loops that dynamic content causes in its text-based state key.
        for policy in [Policy::DfsGreedy, Policy::BfsGreedy] {
            jobs.push(ExploreJob {
                app_name: (*name).to_string(),
                app: Arc::clone(app),
                policy,
                droidbot_random: true,
                screenshots: false,
                dir: out
                    .join("explore")
                    .join(name)
                    .join(format!("{}-random", policy.name())),
            });
        }
    }
    let prior_graph_dir = out.join("graph_v1");
    jobs.push(ExploreJob {
        app_name: "v1".into(),
        app: Arc::clone(&apps[0].1),
        policy: Policy::Sage,
        droidbot_random: false,
        screenshots: true,
        dir: prior_graph_dir.clone(),
    });
    let bar = progress(jobs.len() as u64 * cfg.steps, "exploring");
    let results = run_explore_jobs(&jobs, cfg, &bar);
    bar.finish_and_clear();
    for (job, r) in jobs.iter().zip(results) {
        let row = r?;
        if !job.screenshots {
            summary.explore.push(row);
        }
    }
    summary
        .timing
        .push(("exploration".into(), t.elapsed().as_secs_f64()));

    // 3. Priors from SAGE's graph of v1, then the six operators on each.
    let t = Instant::now();
    reached.stage = "priors";
    let graph_file = prior_graph_dir.join("graph.json");
    let graph =
        UiGraph::load(&graph_file).with_context(|| format!("loading {}", graph_file.display()))?;
    reached.screens = graph.screen_count();
    reached.overlays = graph.entry.as_ref().map_or(0, |e| e.overlays.len());
    let build = BuildConfig {
        // Relative to the output folder, so the priors do not depend on where it is.
        graph_name: "graph_v1/graph.json".to_string(),
        ..BuildConfig::default()
    };
    let priors = build_priors(&graph, &XmlDescriber, &build).with_context(|| {
        format!(
            "building priors from SAGE's graph of v1 ({})",
            graph_file.display()
        )
    })?;
    if priors.is_empty() {
        anyhow::bail!(
            "SAGE's graph of v1 ({}) gave no priors, so there is nothing to perturb or train on: {}",
            graph_file.display(),
            sage_prior::why_no_priors(&graph)
        );
    }
    reached.priors = priors.len();
    write_priors(&out.join("priors.jsonl"), &priors)?;
    reached.stage = "perturb";
    let perturber = Perturber::new(&graph, &priors, PerturbConfig::default())?;
    let mut perturbed = Vec::with_capacity(priors.len() * 6);
    let mut not_applicable = 0usize;
    for p in &priors {
        for r in perturber.apply_all(p, cfg.seed) {
            match r {
                Ok(pp) => perturbed.push(pp),
                Err(_) => not_applicable += 1,
            }
        }
    }
    write_perturbed(&out.join("perturbed.jsonl"), &perturbed)?;
    reached.perturbed = perturbed.len();
    summary.priors = priors.len();
    summary.perturbed = perturbed.len();
    summary.not_applicable = not_applicable;
    summary
        .timing
        .push(("priors and perturbation".into(), t.elapsed().as_secs_f64()));

    // 4. Datasets in both formats (same seed, so the same splits and test samples).
    let t = Instant::now();
    reached.stage = "dataset";
    let graph_dir = prior_graph_dir.clone();
    let mut stats: Option<DatasetStats> = None;
    for format in [ExportFormat::Sharegpt, ExportFormat::Swift] {
        let dir = out.join("dataset").join(format.as_str());
        let config = DatasetConfig {
            variant: PromptVariant::FullCot,
            format,
            coords: CoordSystem::Abs,
            test_fraction: 0.3,
            seed: cfg.seed,
            split_by: SplitBy::Task,
            weights: [1.0; 6],
            // The default export: images a Qwen2-VL-family processor keeps as they are, so
            // the absolute targets are in the pixels the model sees.
            max_pixels: Some(sage_eval::DEFAULT_MAX_PIXELS),
            tool_format: sage_eval::ToolFormat::Text,
        };
        let mut builder = DatasetBuilder::new(config);
        builder.add_graph(&graph, graph_dir.clone());
        builder.add_perturbed(perturbed.clone())?;
        let ds = builder.build()?;
        let st = write_dataset(&ds, &dir, &TemplateTeacher)
            .with_context(|| format!("writing the dataset into {}", dir.display()))?;
        summary.datasets.push(dir);
        stats.get_or_insert(st);
    }
    reached.samples = stats
        .as_ref()
        .map_or(0, |s| s.train.samples + s.test.samples);
    summary.dataset_stats = stats;
    summary
        .timing
        .push(("datasets".into(), t.elapsed().as_secs_f64()));

    // 5. Reference agents, scored offline with paired bootstrap intervals.
    let t = Instant::now();
    reached.stage = "offline";
    let ds_dir = out.join("dataset").join(ExportFormat::Sharegpt.as_str());
    let test_file = ds_dir.join("test_samples.jsonl");
    let samples = read_test_samples(&test_file)?;
    let eval_dir = out.join("eval");
    std::fs::create_dir_all(&eval_dir)?;
    let boot = BootstrapConfig {
        b: cfg.bootstrap,
        seed: cfg.seed,
        resample: Resample::Steps,
    };
    let bar = progress((ReferenceAgent::ALL.len() * samples.len()) as u64, "agents");
    for (i, agent) in ReferenceAgent::ALL.iter().enumerate() {
        let mut a = agent.build(&samples);
        let base = (i * samples.len()) as u64;
        let preds = run_agent(a.as_mut(), &samples, &ds_dir, |j| {
            bar.set_position(base + j as u64);
        })?;
        let mut text = String::new();
        for p in &preds {
            text.push_str(&serde_json::to_string(p)?);
            text.push('\n');
        }
        sage_graph::write_atomic(
            &eval_dir.join(format!("{}.jsonl", agent.as_str())),
            text.as_bytes(),
        )?;
        let scored = score(&samples, &preds, sage_eval::MatcherPreset::AndroidControl)?;
        let report = OfflineReport::new(agent.as_str(), &scored, &boot);
        report.write_dir(&eval_dir.join(agent.as_str()))?;
        summary.offline.push(report);
    }
    bar.finish_and_clear();
    summary
        .timing
        .push(("offline evaluation".into(), t.elapsed().as_secs_f64()));

    // 6. Online: agents act on the drifted v2 with priors from the v1 graph.
    let t = Instant::now();
    reached.stage = "online";
    let online_agents = [
        ReferenceAgent::NoPrior,
        ReferenceAgent::BlindFollow,
        ReferenceAgent::Gated,
    ];
    let online_cfg = sage_eval::OnlineConfig {
        tasks: cfg.tasks,
        seed: cfg.seed,
        bootstrap: boot,
        ..sage_eval::OnlineConfig::default()
    };
    let eligible = sage_eval::online_tasks(
        &apps[1].1,
        &graph,
        &priors,
        &XmlDescriber,
        cfg.tasks,
        cfg.seed,
    )
    .len();
    reached.online_tasks = eligible;
    if eligible == 0 {
        // A small or drifted app where no prior's endpoint names exactly one functional
        // v2 screen: the online stage has nothing to ask, which the report says.
        summary.online_markdown = Some(format!(
            "No online task: none of the {} priors of the v1 graph ends on a screen whose \
             name is exactly one functional screen of the v2 app (other than its launch \
             screen), so there is no goal to check success against.\n",
            priors.len()
        ));
        summary.online_json = Some(serde_json::Value::Array(Vec::new()));
    } else {
        let bar = progress(0, "online");
        let mut online = Vec::new();
        for agent in online_agents {
            let mut make = || agent.build(&[]);
            let report = sage_eval::evaluate_online(
                &sage_eval::OnlineSetup {
                    app_v2: &apps[1].1,
                    graph_v1: &graph,
                    priors: &priors,
                    perturber: &perturber,
                    describer: &XmlDescriber,
                },
                &mut make,
                &online_cfg,
                |done, total| {
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                },
            )
            .with_context(|| format!("online evaluation of {}", agent.as_str()))?;
            write_json(
                &eval_dir.join(format!("online_{}.json", agent.as_str())),
                &report.to_json(),
            )?;
            online.push(report);
        }
        bar.finish_and_clear();
        summary.online_markdown = Some(report::online_table(&online));
        summary.online_json = Some(serde_json::Value::Array(
            online
                .iter()
                .map(|r| {
                    serde_json::json!({"agent": r.agent, "tasks": r.tasks.len(), "success": r.success,
                        "gain": r.gain, "avg_gain": r.avg_gain})
                })
                .collect(),
        ));
    }
    summary
        .timing
        .push(("online evaluation".into(), t.elapsed().as_secs_f64()));

    // 7. Plots and the report.
    write_plots(out, &summary)?;
    summary.seconds = start.elapsed().as_secs_f64();
    reached.stage = "done";
    let md = summary.to_markdown();
    sage_graph::write_atomic(&out.join("report.md"), md.as_bytes())
        .with_context(|| format!("writing {}", out.join("report.md").display()))?;
    Ok(summary)
}

/// One exploration run to do.
struct ExploreJob {
    app_name: String,
    app: Arc<SimApp>,
    policy: Policy,
    droidbot_random: bool,
    screenshots: bool,
    dir: PathBuf,
}

/// Runs the jobs on two worker threads (the runs are independent and deterministic, so
/// the order they finish in changes nothing); results come back in job order.
fn run_explore_jobs(
    jobs: &[ExploreJob],
    cfg: &DemoConfig,
    bar: &indicatif::ProgressBar,
) -> Vec<anyhow::Result<ExploreRow>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<anyhow::Result<ExploreRow>>>> =
        std::sync::Mutex::new((0..jobs.len()).map(|_| None).collect());
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get().clamp(1, 4));
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let r = explore_one(job, cfg, bar);
                    if let Ok(mut v) = results.lock() {
                        v[i] = Some(r);
                    }
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow::anyhow!("an exploration worker stopped early"))))
        .collect()
}

fn explore_one(
    job: &ExploreJob,
    cfg: &DemoConfig,
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<ExploreRow> {
    let mut settings = SimRunSettings::new(job.policy, cfg.seed, cfg.steps);
    let mut marks: Vec<u64> = MARKS
        .iter()
        .copied()
        .chain(
            crate::cmd_explore::CURVE_MARKS
                .into_iter()
                .filter(|m| *m <= cfg.steps),
        )
        .collect();
    marks.sort_unstable();
    marks.dedup();
    settings.marks = marks;
    settings.screenshots = job.screenshots;
    settings.droidbot_random = job.droidbot_random;
    let rt = Instant::now();
    let cli = serde_json::json!({"command": "sage demo", "app": job.app_name, "policy": job.policy.name()});
    let mut last = 0u64;
    let (ex, report) = explore_sim(
        Arc::clone(&job.app),
        &settings,
        Some(&job.dir),
        None,
        &cli,
        &mut |e| {
            let now = e.session().steps();
            bar.inc(now.saturating_sub(last));
            last = now;
        },
    )
    .with_context(|| format!("exploring {} with {}", job.app_name, job.policy.name()))?;
    bar.inc(cfg.steps.saturating_sub(last));
    let curve = &ex.session().state.curve;
    let at_marks = MARKS
        .iter()
        .map(|m| {
            let p = curve
                .iter()
                .take_while(|p| p.step <= *m)
                .last()
                .or(curve.last());
            let truth = report
                .marks
                .iter()
                .find(|x| x.step == *m)
                .map_or(0, |x| x.truth_visited);
            (
                *m,
                truth,
                p.map_or(0, |p| p.unique_screens),
                p.map_or(0, |p| p.activities),
            )
        })
        .collect();
    Ok(ExploreRow {
        app: job.app_name.clone(),
        policy: job.policy,
        name: if job.droidbot_random {
            format!("{} -random", job.policy.name())
        } else {
            job.policy.name().to_string()
        },
        curve: curve
            .iter()
            .map(|p| (p.step as f64, p.unique_screens as f64))
            .collect(),
        report,
        at_marks,
        seconds: rt.elapsed().as_secs_f64(),
    })
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    sage_graph::write_atomic(path, (text + "\n").as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

fn write_plots(out: &Path, s: &Summary) -> anyhow::Result<()> {
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir)?;
    for app in ["v1", "v2"] {
        let series: Vec<Series> = s
            .explore
            .iter()
            .filter(|r| r.app == app)
            .map(|r| Series {
                name: r.name.clone(),
                points: r.curve.clone(),
            })
            .collect();
        let svg = line_chart(
            &format!("Exploration of {} ({app})", s.app),
            "steps",
            "unique screens after dedup",
            &series,
        );
        sage_graph::write_atomic(&dir.join(format!("exploration_{app}.svg")), svg.as_bytes())?;
        let curves: Vec<(String, Vec<(u64, f64)>)> = s
            .explore
            .iter()
            .filter(|r| r.app == app)
            .map(|r| (r.name.clone(), r.truth_curve()))
            .collect();
        let svg = crate::cmd_explore::curves_svg(
            &format!("Truth screens over steps, {} ({app})", s.app),
            &curves,
        );
        sage_graph::write_atomic(&dir.join(format!("truth_curve_{app}.svg")), svg.as_bytes())?;
    }
    let groups: Vec<String> = COLUMN_TITLES.iter().map(|c| (*c).to_string()).collect();
    let series: Vec<BarSeries> = s
        .offline
        .iter()
        .filter(|r| r.system != ReferenceAgent::Oracle.as_str())
        .map(|r| {
            let row = r.row();
            BarSeries {
                name: r.system.clone(),
                values: row.delta.iter().map(|c| c.value.unwrap_or(0.0)).collect(),
                intervals: row.delta.iter().map(|c| c.interval).collect(),
            }
        })
        .collect();
    let svg = bar_chart(
        "Gain over no prior (Delta step accuracy) per condition",
        "Delta",
        &groups,
        &series,
    );
    sage_graph::write_atomic(&dir.join("delta.svg"), svg.as_bytes())?;
    Ok(())
}
