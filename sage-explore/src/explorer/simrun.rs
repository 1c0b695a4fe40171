//! Running a policy on the simulator and measuring it with one yardstick (truth screens
//! visited, screens after dedup, dedup quality), with checkpoints and resume.

use std::path::Path;
use std::sync::Arc;

use sage_graph::{AlwaysSame, DedupConfig, LayoutJudge, ScreenDeduper, VisualJudge};
use serde::{Deserialize, Serialize};

use super::checkpoint::Checkpoint;
use super::churn::{ChurnCount, ChurnRecorder, ChurnTap};
use super::metrics::{DedupQuality, FalseMerge, TruthLog, TruthTap, dedup_quality, false_merges};
use super::output::{files, save_run};
use super::region::{HeuristicAnnotator, RegionAnnotator};
use super::sage::Budgets;
use super::session::{RunConfig, StepsByPurpose};
use super::{Explorer, Policy};
use crate::device::Device;
use crate::error::{ExploreError, ExploreResult};
use crate::sim::{FaultConfig, SimApp, SimDevice, SimTruth};

/// Settings of one simulated run (recorded in its checkpoint, reused on resume).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimRunSettings {
    /// The policy.
    pub policy: Policy,
    /// Run seed (policy randomness and the simulated device).
    pub seed: u64,
    /// Step budget (the total, across resumes).
    pub steps: u64,
    /// Fault rates injected by the simulator.
    #[serde(default)]
    pub faults: FaultConfig,
    /// Whether observations carry screenshots (the visual judge then looks at them).
    #[serde(default)]
    pub screenshots: bool,
    /// SAGE region budgets.
    #[serde(default)]
    pub budgets: Budgets,
    /// Checkpoint every this many steps (needs an output folder).
    #[serde(default)]
    pub checkpoint_every: Option<u64>,
    /// Steps at which coverage is sampled for the report (e.g. 100, 300, 600).
    #[serde(default)]
    pub marks: Vec<u64>,
    /// tau_xml of the dedup.
    #[serde(default = "default_tau")]
    pub tau_xml: f64,
    /// DroidBot's `-random` for the greedy baselines.
    #[serde(default)]
    pub droidbot_random: bool,
    /// The visual judge with screenshots, by name (`sage_graph::JUDGE_NAMES`); `None`
    /// is the default, `layout` (`sage_graph::LayoutJudge`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub judge: Option<String>,
    /// The region annotator of the SAGE policy, by name: `None` or `heuristic` is
    /// [`HeuristicAnnotator`]; `vlm` (a model's, which the binary builds) must be given
    /// to the run (see [`SimRunSettings::annotator_with`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub annotator: Option<String>,
}

/// What a caller supplies to a run beyond its settings: a model's visual judge and
/// region annotator, which this crate cannot build. `None` takes the one the settings
/// name.
#[derive(Default)]
pub struct RunParts {
    /// The visual judge (used with screenshots).
    pub judge: Option<Box<dyn VisualJudge>>,
    /// The region annotator.
    pub annotator: Option<Box<dyn RegionAnnotator>>,
}

impl std::fmt::Debug for RunParts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunParts")
            .field("judge", &self.judge.as_ref().map(|j| j.name().to_string()))
            .field("annotator", &self.annotator.is_some())
            .finish()
    }
}

fn default_tau() -> f64 {
    sage_graph::DEFAULT_TAU_XML
}

impl SimRunSettings {
    /// Defaults: no faults, no screenshots, default budgets, no checkpoints, marks at
    /// 100, 300 and 600 steps.
    pub fn new(policy: Policy, seed: u64, steps: u64) -> Self {
        SimRunSettings {
            policy,
            seed,
            steps,
            faults: FaultConfig::none(),
            screenshots: false,
            budgets: Budgets::default(),
            checkpoint_every: None,
            marks: vec![100, 300, 600],
            tau_xml: default_tau(),
            droidbot_random: false,
            judge: None,
            annotator: None,
        }
    }
}

/// Coverage at one step of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mark {
    /// The step sampled.
    pub step: u64,
    /// Distinct functional truth screens visited by then.
    pub truth_visited: u64,
    /// Screens in the graph by then.
    pub unique_screens: u64,
    /// Distinct DroidBot content-free state strings of the app's observations by then
    /// (see [`SimRunReport::droidbot_structures`]).
    #[serde(default)]
    pub droidbot_structures: u64,
}

/// How many false merges a [`SimRunReport`] keeps.
pub const FALSE_MERGES_KEPT: usize = 10;

/// What a simulated run measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimRunReport {
    /// The policy.
    pub policy: Policy,
    /// Steps done.
    pub steps: u64,
    /// Screens in the graph (after sage-graph dedup of everything observed).
    pub unique_screens: u64,
    /// Distinct activities observed.
    pub activities: u64,
    /// Transitions in the graph.
    pub transitions: u64,
    /// Distinct functional truth screens visited.
    pub truth_screens_visited: u64,
    /// Functional truth screens reachable from launch without credentials.
    pub truth_screens_total: u64,
    /// App restarts.
    pub restarts: u64,
    /// BACKs that landed elsewhere than expected.
    pub unexpected_backs: u64,
    /// Faults the simulator injected.
    pub faults_injected: u64,
    /// Faults the run recovered from.
    pub faults_recovered: u64,
    /// Dedup quality against the truth over all observations.
    pub dedup: DedupQuality,
    /// The worst false merges of the dedup (at most [`FALSE_MERGES_KEPT`]), most wrong
    /// pairs first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub false_merges: Vec<FalseMerge>,
    /// Whether every graph edge was executed and verified.
    pub all_edges_executed: bool,
    /// Coverage at the requested marks.
    pub marks: Vec<Mark>,
    /// Whether the policy ran out of things to try before the budget.
    pub exhausted: bool,
    /// Churn of the run's observations (see [`ChurnCount`]).
    #[serde(default)]
    pub churn: ChurnCount,
    /// Distinct DroidBot content-free state strings of the app's observations (the
    /// screens DroidBot tells apart without texts; a resumed run goes on counting from its
    /// checkpoint): what `sage explore reach` counts on DroidBot's own runs.
    #[serde(default)]
    pub droidbot_structures: u64,
    /// Every step by what it was for and what it gave (the step accounting).
    #[serde(default)]
    pub steps_by_purpose: StepsByPurpose,
}

/// What a simulated run keeps in `checkpoint.extra["sim"]`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct SimExtra {
    settings: Option<SimRunSettings>,
    truth: TruthLog,
    faults_before: u64,
    marks: Vec<Mark>,
    /// The content-free state strings met so far (hashes), so that a resumed run goes on
    /// counting them.
    #[serde(default)]
    droidbot_structures: std::collections::BTreeSet<u64>,
}

impl SimRunSettings {
    /// The dedup rule of a run with these settings: `tau_xml`, and with screenshots the
    /// judge named by `judge` ([`LayoutJudge`] when `None`), without them structure alone
    /// ([`AlwaysSame`]). Simulated and adb runs both take it from here, so that they
    /// compare exactly.
    ///
    /// # Errors
    /// [`ExploreError::Setting`] when `judge` names no judge of `sage_graph::JUDGE_NAMES`
    /// (`vlm`, the model's judge, is built by the binary: see [`SimRunSettings::dedup_with`]).
    pub fn dedup(&self) -> ExploreResult<(DedupConfig, Box<dyn VisualJudge>)> {
        self.dedup_with(None)
    }

    /// [`SimRunSettings::dedup`] with the judge `given` by the caller when screenshots are
    /// on (a model's judge, which this crate cannot build); `None` is `dedup`.
    ///
    /// # Errors
    /// [`ExploreError::Setting`] when `judge` names no judge of `sage_graph::JUDGE_NAMES`
    /// and none is given.
    pub fn dedup_with(
        &self,
        given: Option<Box<dyn VisualJudge>>,
    ) -> ExploreResult<(DedupConfig, Box<dyn VisualJudge>)> {
        let config = DedupConfig {
            tau_xml: self.tau_xml,
            ..DedupConfig::default()
        };
        let judge: Box<dyn VisualJudge> = match (self.screenshots, self.judge.as_deref(), given) {
            (false, _, _) => Box::new(AlwaysSame),
            (true, _, Some(j)) => j,
            (true, None, None) => Box::new(LayoutJudge::default()),
            (true, Some("vlm"), None) => {
                return Err(ExploreError::Setting(
                    "field `judge`: the vlm judge needs a model endpoint (sage explore --vlm-url URL --vlm-model NAME)".into(),
                ));
            }
            (true, Some(name), None) => sage_graph::judge_by_name(name).ok_or_else(|| {
                ExploreError::Setting(format!(
                    "field `judge`: unknown visual judge {name:?} (known: {})",
                    sage_graph::JUDGE_NAMES.join(", ")
                ))
            })?,
        };
        Ok((config, judge))
    }

    /// The region annotator of a run with these settings: the one `given` by the caller
    /// (a model's), else the one `annotator` names ([`HeuristicAnnotator`] when `None`).
    /// Simulated and adb runs both take it from here.
    ///
    /// # Errors
    /// [`ExploreError::Setting`] when `annotator` is `vlm` and none is given, or names
    /// no annotator.
    pub fn annotator_with(
        &self,
        given: Option<Box<dyn RegionAnnotator>>,
    ) -> ExploreResult<Box<dyn RegionAnnotator>> {
        match (self.annotator.as_deref(), given) {
            (_, Some(a)) => Ok(a),
            (None | Some("heuristic"), None) => Ok(Box::new(HeuristicAnnotator)),
            (Some("vlm"), None) => Err(ExploreError::Setting(
                "field `annotator`: the vlm annotator needs a model endpoint (sage explore --vlm-url URL --vlm-model NAME)".into(),
            )),
            (Some(name), None) => Err(ExploreError::Setting(format!(
                "field `annotator`: unknown region annotator {name:?} (known: heuristic, vlm)"
            ))),
        }
    }
}

/// The error of a run that stopped on `e`, after saving what it found into `dir`
/// ([`ExploreError::Stopped`], or `e` with the saving error when the save failed too).
pub fn stopped(
    dir: &Path,
    ex: &Explorer,
    extra: serde_json::Value,
    e: ExploreError,
) -> ExploreError {
    match save_run(dir, ex, extra) {
        Ok(()) => ExploreError::Stopped {
            steps: ex.session().steps(),
            dir: dir.to_path_buf(),
            error: Box::new(e),
        },
        Err(s) => ExploreError::Setting(format!(
            "{e}; the run so far could not be saved in {}: {s}",
            dir.display()
        )),
    }
}

/// The settings recorded in the checkpoint of a simulated run.
pub fn recorded_settings(cp: &Checkpoint) -> ExploreResult<SimRunSettings> {
    let extra: SimExtra = serde_json::from_value(cp.extra.get("sim").cloned().unwrap_or_default())
        .map_err(|e| ExploreError::Setting(format!("checkpoint extra.sim: {e}")))?;
    extra
        .settings
        .ok_or_else(|| ExploreError::Setting("checkpoint extra.sim.settings: missing".into()))
}

/// [`explore_sim`] in memory: no run folder, no resume, nothing recorded for a caller and
/// no progress callback. The explorer (its session holds the graph) and the report.
///
/// ```
/// use std::sync::Arc;
/// use sage_explore::{Policy, SimRunSettings, explore_sim_in_memory, generate};
///
/// let app = Arc::new(generate(1, 40).unwrap());
/// let (explorer, report) =
///     explore_sim_in_memory(app, &SimRunSettings::new(Policy::Sage, 1, 50)).unwrap();
/// assert!(explorer.session().graph.screen_count() > 1);
/// assert_eq!(report.steps, 50);
/// ```
///
/// # Errors
/// As [`explore_sim`].
pub fn explore_sim_in_memory(
    app: Arc<SimApp>,
    settings: &SimRunSettings,
) -> ExploreResult<(Explorer, SimRunReport)> {
    explore_sim(
        app,
        settings,
        None,
        None,
        &serde_json::Value::Null,
        &mut |_| {},
    )
}

/// Runs `settings.policy` on a simulated `app` until the budget is spent or nothing is
/// left, calling `progress` after every move.
///
/// With `out`, the run folder (`graph.json`, `curve.csv`, `events.jsonl`,
/// `checkpoint.json`, `screens/`) is written every `checkpoint_every` steps and at the
/// end. With `resume` (a checkpoint of `out`), the run continues from it with the
/// recorded settings except `steps`, the new total; the simulated device starts afresh
/// (as a real one would after the process died) and the explorer restarts the app.
/// `cli` is stored in the checkpoint for the caller.
pub fn explore_sim(
    app: Arc<SimApp>,
    settings: &SimRunSettings,
    out: Option<&Path>,
    resume: Option<&Checkpoint>,
    cli: &serde_json::Value,
    progress: &mut dyn FnMut(&Explorer),
) -> ExploreResult<(Explorer, SimRunReport)> {
    explore_sim_with(
        app,
        settings,
        RunParts::default(),
        out,
        resume,
        cli,
        progress,
    )
}

/// [`explore_sim`] with the parts the caller gives: a visual judge, used when
/// screenshots are on (see [`SimRunSettings::dedup_with`]), and a region annotator (see
/// [`SimRunSettings::annotator_with`]). How the binary runs with a model.
///
/// # Errors
/// As [`explore_sim`].
pub fn explore_sim_with(
    app: Arc<SimApp>,
    settings: &SimRunSettings,
    parts: RunParts,
    out: Option<&Path>,
    resume: Option<&Checkpoint>,
    cli: &serde_json::Value,
    progress: &mut dyn FnMut(&Explorer),
) -> ExploreResult<(Explorer, SimRunReport)> {
    let mut extra = SimExtra::default();
    let (config, judge) = settings.dedup_with(parts.judge)?;
    let annotator = settings.annotator_with(parts.annotator)?;
    if let Some(cp) = resume {
        extra = serde_json::from_value(cp.extra.get("sim").cloned().unwrap_or_default())
            .map_err(|e| ExploreError::Setting(format!("checkpoint extra.sim: {e}")))?;
        // The truth log must line up with the observations of the checkpoint.
        extra
            .truth
            .ids
            .truncate(cp.session.stats.observations as usize);
    }
    // A resumed device starts afresh, with its own random stream.
    let device_seed = resume.map_or(settings.seed, |cp| {
        settings.seed ^ cp.session.stats.steps.wrapping_mul(0x9e37_79b9_7f4a_7c15)
    });
    let package = app.package.clone();
    let mut dev = SimDevice::shared(app, device_seed)
        .with_faults(settings.faults)
        .with_screenshots(settings.screenshots);
    let size = dev.screen_size();
    let mut ex = if let Some(cp) = resume {
        let graph = cp.graph.to_graph();
        let dedup = ScreenDeduper::from_graph(&graph, config, judge, out);
        Explorer::resume(cp, settings.steps, annotator, dedup, size)?
    } else {
        let mut rc = RunConfig::with_budget(settings.steps);
        rc.droidbot_random = settings.droidbot_random;
        if settings.screenshots {
            rc.screenshot_dir = out.map(|d| d.join(files::SCREENS));
        }
        Explorer::new(
            settings.policy,
            settings.seed,
            &package,
            rc,
            settings.budgets,
            annotator,
            ScreenDeduper::new(config, judge),
            size,
        )?
    };
    extra.settings = Some(settings.clone());
    let total = dev.reachable_truth().len() as u64;
    let mut next_checkpoint = settings
        .checkpoint_every
        .filter(|n| *n > 0)
        .map(|n| (ex.session().steps() / n + 1) * n);
    let snapshot =
        |extra: &SimExtra, dev: &SimDevice, churn: &ChurnRecorder| -> serde_json::Value {
            let mut e = extra.clone();
            e.droidbot_structures.clone_from(&churn.structures);
            e.faults_before += dev.fault_counters().total();
            serde_json::json!({ "sim": e, "cli": cli })
        };
    let mut churn = ChurnRecorder::default();
    churn.structures = std::mem::take(&mut extra.droidbot_structures);
    loop {
        let step = {
            let mut tap = TruthTap {
                inner: &mut dev,
                log: &mut extra.truth,
            };
            let mut ct = ChurnTap {
                inner: &mut tap,
                rec: &mut churn,
            };
            ex.step_oracle(&mut ct)
        };
        let more = match step {
            Ok(more) => more,
            Err(e) => {
                // A fatal error (the device is gone, never dumps): keep what the run found
                // with a checkpoint to resume from, as ADB runs do, and fail.
                return Err(match out {
                    Some(dir) => stopped(dir, &ex, snapshot(&extra, &dev, &churn), e),
                    None => e,
                });
            }
        };
        let steps = ex.session().steps();
        for m in &settings.marks {
            if steps >= *m && !extra.marks.iter().any(|x| x.step == *m) {
                extra.marks.push(Mark {
                    step: *m,
                    truth_visited: extra.truth.visited() as u64,
                    unique_screens: ex.session().graph.screen_count() as u64,
                    droidbot_structures: churn.structures.len() as u64,
                });
            }
        }
        progress(&ex);
        if let (Some(dir), Some(at)) = (out, next_checkpoint) {
            if steps >= at && more {
                save_run(dir, &ex, snapshot(&extra, &dev, &churn))?;
                let n = settings.checkpoint_every.unwrap_or(1).max(1);
                next_checkpoint = Some((steps / n + 1) * n);
            }
        }
        if !more {
            break;
        }
    }
    // Marks beyond an early end take the final values.
    for m in &settings.marks {
        if !extra.marks.iter().any(|x| x.step == *m) {
            extra.marks.push(Mark {
                step: *m,
                truth_visited: extra.truth.visited() as u64,
                unique_screens: ex.session().graph.screen_count() as u64,
                droidbot_structures: churn.structures.len() as u64,
            });
        }
    }
    extra.marks.sort_by_key(|m| m.step);
    if let Some(dir) = out {
        save_run(dir, &ex, snapshot(&extra, &dev, &churn))?;
    }
    let s = ex.session();
    let stats = &s.state.stats;
    let report = SimRunReport {
        policy: ex.policy(),
        steps: stats.steps,
        unique_screens: s.graph.screen_count() as u64,
        activities: s.state.activities.len() as u64,
        transitions: s.graph.transition_count() as u64,
        truth_screens_visited: extra.truth.visited() as u64,
        truth_screens_total: total,
        restarts: stats.restarts,
        unexpected_backs: stats.unexpected_backs,
        faults_injected: extra.faults_before + dev.fault_counters().total(),
        faults_recovered: stats.faults_recovered,
        dedup: dedup_quality(&s.state.events, &extra.truth),
        false_merges: false_merges(&s.state.events, &extra.truth, FALSE_MERGES_KEPT),
        all_edges_executed: s
            .graph
            .transitions()
            .all(|(_, _, t)| t.executed && t.verified),
        marks: extra.marks.clone(),
        exhausted: ex.is_exhausted(),
        churn: churn.count,
        droidbot_structures: churn.structures.len() as u64,
        steps_by_purpose: stats.steps_by_purpose,
    };
    Ok((ex, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_judge_comes_from_the_settings_and_an_unknown_name_is_refused() {
        let mut s = SimRunSettings::new(Policy::Sage, 1, 10);
        assert_eq!(s.dedup().unwrap().1.name(), "always-same", "no screenshots");
        s.screenshots = true;
        assert_eq!(s.dedup().unwrap().1.name(), "layout", "the default");
        s.judge = Some("phash".into());
        assert_eq!(s.dedup().unwrap().1.name(), "phash");
        s.judge = Some("vlm".into());
        let err = s.dedup().err().expect("vlm needs a model").to_string();
        assert!(err.contains("--vlm-url"), "{err}");
        assert_eq!(
            s.dedup_with(Some(Box::new(AlwaysSame))).unwrap().1.name(),
            "always-same",
            "a given judge is used"
        );
        s.judge = Some("nope".into());
        let err = s
            .dedup()
            .err()
            .expect("an unknown judge is an error")
            .to_string();
        assert!(
            err.contains("field `judge`") && err.contains("\"nope\""),
            "{err}"
        );
    }

    /// An annotator that calls every node a distraction, to tell which one a run got.
    struct AllDistraction;

    impl RegionAnnotator for AllDistraction {
        fn annotate(
            &self,
            screen: &sage_graph::Screen,
            size: (u32, u32),
        ) -> super::super::RegionMap {
            let mut m = HeuristicAnnotator.annotate(screen, size);
            m.regions.fill(sage_graph::Region::Distraction);
            m
        }
    }

    #[test]
    fn the_annotator_comes_from_the_settings_and_vlm_needs_one_given() {
        let screen = sage_graph::Screen::parse(
            r#"<hierarchy><node class="android.widget.Button" text="OK" clickable="true" bounds="[0,0][100,100]"/></hierarchy>"#,
            "<test>",
        )
        .unwrap();
        let heuristic = HeuristicAnnotator.annotate(&screen, (1080, 1920));
        let mut s = SimRunSettings::new(Policy::Sage, 1, 10);
        for name in [None, Some("heuristic")] {
            s.annotator = name.map(str::to_string);
            let a = s.annotator_with(None).unwrap();
            assert_eq!(a.annotate(&screen, (1080, 1920)).regions, heuristic.regions);
        }
        let given = s.annotator_with(Some(Box::new(AllDistraction))).unwrap();
        assert!(
            given
                .annotate(&screen, (1080, 1920))
                .regions
                .iter()
                .all(|r| *r == sage_graph::Region::Distraction),
            "a given annotator is used"
        );
        s.annotator = Some("vlm".into());
        let err = s
            .annotator_with(None)
            .err()
            .expect("vlm needs a model")
            .to_string();
        assert!(
            err.contains("field `annotator`") && err.contains("--vlm-url"),
            "{err}"
        );
        assert!(s.annotator_with(Some(Box::new(AllDistraction))).is_ok());
        s.annotator = Some("nope".into());
        let err = s.annotator_with(None).err().expect("unknown").to_string();
        assert!(
            err.contains("\"nope\"") && err.contains("heuristic, vlm"),
            "{err}"
        );
        // Recorded only when chosen: old checkpoints without the field still load.
        let json = serde_json::to_value(SimRunSettings::new(Policy::Sage, 1, 10)).unwrap();
        assert!(json.get("annotator").is_none());
        let back: SimRunSettings = serde_json::from_value(json).unwrap();
        assert_eq!(back.annotator, None);
    }
}
