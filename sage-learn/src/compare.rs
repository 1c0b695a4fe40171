//! The pieces of the regime comparison (the paper's Table 2 layout): generated apps
//! with their graphs and perturbed priors, scores of a regime paired with the no-prior
//! model's, the Macro-F1 interval, and the table itself. The binary (`sage learn
//! compare`) drives them and times them; nothing here reads a clock.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_eval::{
    BootstrapConfig, CONDITIONS, Interval, NO_PRIOR, OfflineReport, OnlineReport, Prediction,
    Scored, StepScore, TestSample, markdown_table, parse_response, percentile_interval,
    reliability_metrics,
};
use sage_explore::{DriftSettings, Policy, SimApp, SimRunSettings, explore_sim};
use sage_graph::UiGraph;
use sage_perturb::{PerturbConfig, PerturbedPrior, Perturber, Reliability};
use sage_prior::{BuildConfig, Prior, XmlDescriber, build_priors};
use serde::Serialize;

use crate::error::{LearnError, Result};

/// Sizes of a comparison run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CompareConfig {
    /// Apps the models are trained on (A).
    pub train_apps: usize,
    /// Other apps they are tested on (B), never a package of A.
    pub test_apps: usize,
    /// Functional screens per generated app.
    pub screens: usize,
    /// SAGE exploration steps per app (v1).
    pub steps: u64,
    /// Run seed.
    pub seed: u64,
}

/// One generated app with everything the comparison needs from it.
#[derive(Debug)]
pub struct AppData {
    /// Seed the app was generated from.
    pub app_seed: u64,
    /// Its package.
    pub package: String,
    /// The drifted version 2 (online evaluation).
    pub v2: Arc<SimApp>,
    /// SAGE's graph of version 1.
    pub graph: UiGraph,
    /// Priors from the graph.
    pub priors: Vec<Prior>,
    /// Every applicable operator T0-T5 on every prior.
    pub perturbed: Vec<PerturbedPrior>,
}

/// Generates app `app_seed`, drifts it, explores v1 with SAGE, builds the priors and
/// perturbs them; `None` when the graph gives no prior.
pub fn build_app_data(app_seed: u64, cfg: &CompareConfig) -> Result<Option<AppData>> {
    let ex_err = |what: &str, e: &dyn std::fmt::Display| {
        LearnError::Config(format!("app sim:gen:{app_seed}: {what}: {e}"))
    };
    let v1 = sage_explore::generate(app_seed, cfg.screens).map_err(|e| ex_err("generate", &e))?;
    let (v2, _) = sage_explore::drift(&v1, cfg.seed, &DriftSettings::default())
        .map_err(|e| ex_err("drift", &e))?;
    let package = v1.package.clone();
    let settings = SimRunSettings::new(Policy::Sage, cfg.seed, cfg.steps);
    let cli = serde_json::json!({"command": "sage learn compare", "app": app_seed});
    let (ex, _) = explore_sim(Arc::new(v1), &settings, None, None, &cli, &mut |_| {})
        .map_err(|e| ex_err("explore", &e))?;
    let graph = ex.session().graph.clone();
    let priors = build_priors(&graph, &XmlDescriber, &BuildConfig::default())
        .map_err(|e| ex_err("priors", &e))?;
    if priors.is_empty() {
        return Ok(None);
    }
    let perturber = Perturber::new(&graph, &priors, PerturbConfig::default())
        .map_err(|e| ex_err("perturb", &e))?;
    let mut perturbed = Vec::with_capacity(priors.len() * 6);
    for p in &priors {
        perturbed.extend(perturber.apply_all(p, cfg.seed).into_iter().flatten());
    }
    Ok(Some(AppData {
        app_seed,
        package,
        v2: Arc::new(v2),
        graph,
        priors,
        perturbed,
    }))
}

/// The scores of a regime's model with its `none` rows replaced by the no-prior
/// model's on the same samples: Delta and harm then measure the gain over the no-prior
/// *model*, as the paper's Table 2 does, paired by step.
pub fn mixed_scores(regime: &Scored, no_prior: &Scored) -> Scored {
    // Steps and verdicts are parallel: keep each verdict beside its step.
    let (mut steps, mut verdicts): (Vec<StepScore>, Vec<_>) = regime
        .steps
        .iter()
        .zip(&regime.verdicts)
        .filter(|(s, _)| s.condition != NO_PRIOR)
        .map(|(s, v)| (s.clone(), v.clone()))
        .unzip();
    for (s, v) in no_prior.steps.iter().zip(&no_prior.verdicts) {
        if s.condition == NO_PRIOR {
            steps.push(s.clone());
            verdicts.push(v.clone());
        }
    }
    Scored {
        matcher: regime.matcher.clone(),
        steps,
        verdicts,
        unparsed: regime.unparsed.clone(),
    }
}

/// The reliability Macro-F1 of `steps` with a 95 % percentile interval over `cfg.b`
/// resamples of the labelled samples; `None` without labelled samples.
pub fn macro_f1_interval(steps: &[StepScore], cfg: &BootstrapConfig) -> Option<Interval> {
    let labelled: Vec<&StepScore> = steps.iter().filter(|s| s.label.is_some()).collect();
    if labelled.is_empty() {
        return None;
    }
    let all: Vec<StepScore> = labelled.iter().copied().cloned().collect();
    let estimate = reliability_metrics(&all).macro_f1;
    if cfg.b == 0 {
        return Some(Interval {
            estimate,
            lo: estimate,
            hi: estimate,
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x6d61_6372_6f66_3100);
    let n = labelled.len();
    let mut reps = Vec::with_capacity(cfg.b);
    let mut draw: Vec<StepScore> = Vec::with_capacity(n);
    for _ in 0..cfg.b {
        draw.clear();
        for _ in 0..n {
            draw.push(labelled[rng.random_range(0..n)].clone());
        }
        reps.push(reliability_metrics(&draw).macro_f1);
    }
    let (lo, hi) = percentile_interval(&mut reps);
    Some(Interval { estimate, lo, hi })
}

/// How well the trusted step indices of PARTIAL answers match the sample's truth.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrustedScore {
    /// Samples whose truth is PARTIAL and whose answer says PARTIAL.
    pub samples: usize,
    /// Share of those whose trusted set is exactly the truth's.
    pub exact: f64,
    /// Mean Jaccard similarity of the answer's and the truth's trusted sets.
    pub jaccard: f64,
}

/// Scores the trusted steps of the answers (parsed by the standard parser) against
/// the samples' truth, over the samples both label PARTIAL; `None` when there are none.
pub fn trusted_score(samples: &[TestSample], preds: &[Prediction]) -> Option<TrustedScore> {
    let by_id: std::collections::HashMap<&str, &Prediction> =
        preds.iter().map(|p| (p.id.as_str(), p)).collect();
    let (mut n, mut exact, mut jac) = (0usize, 0usize, 0.0f64);
    for s in samples {
        if s.truth.label != Some(Reliability::Partial) {
            continue;
        }
        let Some(p) = by_id.get(s.id.as_str()) else {
            continue;
        };
        let r = parse_response(&p.response);
        if r.reliability != Some(Reliability::Partial) {
            continue;
        }
        let got: BTreeSet<usize> = r.trusted.unwrap_or_default().into_iter().collect();
        let want: BTreeSet<usize> = s.truth.trusted.iter().copied().collect();
        n += 1;
        exact += usize::from(got == want);
        let union = got.union(&want).count();
        jac += if union == 0 {
            1.0
        } else {
            got.intersection(&want).count() as f64 / union as f64
        };
    }
    (n > 0).then(|| TrustedScore {
        samples: n,
        exact: exact as f64 / n as f64,
        jaccard: jac / n as f64,
    })
}

/// One model's results on one test split.
#[derive(Clone, Debug, Serialize)]
pub struct RegimeResult {
    /// Row title (`sage`, `untrained`, ...).
    pub name: String,
    /// Offline report of the mixed scores (gain over the no-prior model).
    pub offline: OfflineReport,
    /// Reliability Macro-F1 with its interval (models that state decisions).
    pub macro_f1: Option<Interval>,
    /// Trusted steps of the PARTIAL answers (models that state decisions).
    pub trusted: Option<TrustedScore>,
}

/// One split's offline results and, optionally, online results on drifted apps.
#[derive(Clone, Debug, Serialize)]
pub struct SplitData {
    /// Split title (`seen apps (A), held-out tasks`, `unseen apps (B)`).
    pub title: String,
    /// Test samples.
    pub samples: usize,
    /// Apps in the split.
    pub apps: usize,
    /// Per model.
    pub rows: Vec<RegimeResult>,
}

/// One model's online line: success per condition on the drifted apps.
#[derive(Clone, Debug, Serialize)]
pub struct TableLine {
    /// Row title.
    pub name: String,
    /// The pooled online report.
    pub online: OnlineReport,
    /// The success without a prior its gains are measured against: the no-prior
    /// model's for a learned model, the no-prior reference agent's for a hand-written one.
    pub baseline: Option<f64>,
}

/// The whole comparison, ready to print.
#[derive(Clone, Debug, Serialize)]
pub struct ComparisonTable {
    /// The sizes.
    pub config: CompareConfig,
    /// Offline splits.
    pub splits: Vec<SplitData>,
    /// Online lines (unseen apps, drifted to v2).
    pub online: Vec<TableLine>,
    /// Success rate of the no-prior model online without a prior.
    pub online_no_prior: Option<f64>,
    /// Extra lines printed under the tables (timing, memory, counts).
    pub notes: Vec<String>,
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{:.1}", v * 100.0))
}

fn interval(i: Option<&Interval>) -> String {
    i.map_or_else(
        || "-".into(),
        |i| {
            format!(
                "{:.1} [{:.1}, {:.1}]",
                i.estimate * 100.0,
                i.lo * 100.0,
                i.hi * 100.0
            )
        },
    )
}

/// Renders the comparison in the paper's Table 2 layout: per split, step accuracy per
/// condition, the gain over the no-prior model with paired bootstrap intervals, harm
/// rate and reliability Macro-F1; then online success on the drifted apps.
pub fn comparison_table(t: &ComparisonTable) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Learned agents: the regimes compared (Table 2 layout)\n\n\
         Trained on {} generated apps (A), tested on held-out tasks of A and on {} other apps (B); \
         {} SAGE steps per app, seed {}.\n",
        t.config.train_apps, t.config.test_apps, t.config.steps, t.config.seed
    );
    for split in &t.splits {
        let rows: Vec<_> = split
            .rows
            .iter()
            .map(|r| {
                let mut row = r.offline.row();
                row.system.clone_from(&r.name);
                row
            })
            .collect();
        let none = split
            .rows
            .first()
            .and_then(|r| r.offline.accuracy.get(NO_PRIOR).copied());
        let _ = writeln!(
            s,
            "## {} ({} apps, {} test samples)\n\nStep accuracy of the no-prior model without a prior: {} %.\n",
            split.title,
            split.apps,
            split.samples,
            pct(none)
        );
        s.push_str("### Step accuracy (%)\n\n");
        s.push_str(&markdown_table("Model", &rows, |r| r.accuracy.clone()));
        s.push_str(
            "\n### Gain over the no-prior model (points, 95 % paired bootstrap intervals)\n\n",
        );
        s.push_str(&markdown_table("Model", &rows, |r| r.delta.clone()));
        s.push_str("\n### Harm rate (%)\n\n");
        s.push_str(&markdown_table("Model", &rows, |r| r.harm.clone()));
        s.push_str("\n### Reliability Macro-F1 (%, 95 % bootstrap interval)\n\n| Model | Macro-F1 |\n|---|---:|\n");
        for r in &split.rows {
            let _ = writeln!(s, "| {} | {} |", r.name, interval(r.macro_f1.as_ref()));
        }
        s.push_str(
            "\n### Trusted steps of PARTIAL answers (samples labelled and answered PARTIAL)\n\n\
             | Model | Samples | Exact set (%) | Mean Jaccard (%) |\n|---|---:|---:|---:|\n",
        );
        for r in &split.rows {
            match &r.trusted {
                Some(t) => {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {:.1} | {:.1} |",
                        r.name,
                        t.samples,
                        t.exact * 100.0,
                        t.jaccard * 100.0
                    );
                }
                None => {
                    let _ = writeln!(s, "| {} | 0 | - | - |", r.name);
                }
            }
        }
        s.push('\n');
    }
    if !t.online.is_empty() {
        let _ = writeln!(
            s,
            "## Online on the drifted apps B (v2, priors from the v1 graphs)\n\n\
             Success of the no-prior model without a prior: {} %. Cells: success (%) without a \
             prior (None) and per condition; Avg. gain: mean gain over the no-prior baseline \
             (points): the no-prior model's None for a learned model, the hand-written \
             no-prior agent's for a hand-written one, on the same tasks.\n",
            pct(t.online_no_prior)
        );
        // COLUMN_TITLES lists the conditions in CONDITIONS order, then Avg.
        let titles = &sage_eval::COLUMN_TITLES[..CONDITIONS.len()];
        let _ = writeln!(
            s,
            "| Model | None | {} | Avg. gain |\n|---|---:|{}---:|",
            titles.join(" | "),
            "---:|".repeat(titles.len())
        );
        for line in &t.online {
            let cells: Vec<String> = CONDITIONS
                .iter()
                .map(|c| pct(line.online.success.get(*c).copied()))
                .collect();
            let gains: Vec<f64> = CONDITIONS
                .iter()
                .filter_map(|c| Some(line.online.success.get(*c)? - line.baseline?))
                .collect();
            let avg = (!gains.is_empty()).then(|| gains.iter().sum::<f64>() / gains.len() as f64);
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                line.name,
                pct(line.online.success.get(NO_PRIOR).copied()),
                cells.join(" | "),
                avg.map_or_else(|| "-".into(), |v| format!("{:+.1}", v * 100.0))
            );
        }
        s.push('\n');
    }
    for n in &t.notes {
        let _ = writeln!(s, "{n}");
    }
    s
}
