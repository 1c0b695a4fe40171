//! What `sage demo` prints and writes to `report.md`, from the run's own results.

use std::fmt::Write as _;
use std::path::PathBuf;

use sage_eval::{DatasetStats, OfflineReport, markdown_table};
use sage_explore::Policy;

use super::{DemoConfig, ExploreRow, MARKS};

/// Everything a demo run produced, for the report and the summary.
#[derive(Debug)]
pub struct Summary {
    /// Output folder.
    pub out: PathBuf,
    /// Run seed.
    pub seed: u64,
    /// Steps per exploration.
    pub steps: u64,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Package of the generated app.
    pub app: String,
    /// Changes between v1 and v2.
    pub drift_changes: usize,
    /// Exploration runs.
    pub explore: Vec<ExploreRow>,
    /// Clean priors.
    pub priors: usize,
    /// Perturbed priors.
    pub perturbed: usize,
    /// (prior, operator) pairs where the operator did not apply.
    pub not_applicable: usize,
    /// Dataset folders written.
    pub datasets: Vec<PathBuf>,
    /// Statistics of the dataset.
    pub dataset_stats: Option<DatasetStats>,
    /// Offline reports, one per agent.
    pub offline: Vec<OfflineReport>,
    /// Online results as a Markdown table, when the online stage ran.
    pub online_markdown: Option<String>,
    /// Online results as JSON.
    pub online_json: Option<serde_json::Value>,
    /// Wall time per stage.
    pub timing: Vec<(String, f64)>,
    /// Wall time of the whole run.
    pub seconds: f64,
}

impl Summary {
    pub(super) fn new(cfg: &DemoConfig) -> Self {
        Summary {
            out: cfg.out.clone(),
            seed: cfg.seed,
            steps: cfg.steps,
            bootstrap: cfg.bootstrap,
            app: String::new(),
            drift_changes: 0,
            explore: Vec::new(),
            priors: 0,
            perturbed: 0,
            not_applicable: 0,
            datasets: Vec::new(),
            dataset_stats: None,
            offline: Vec::new(),
            online_markdown: None,
            online_json: None,
            timing: Vec::new(),
            seconds: 0.0,
        }
    }

    fn row(&self, app: &str, name: &str) -> Option<&ExploreRow> {
        self.explore.iter().find(|r| r.app == app && r.name == name)
    }

    /// SAGE's distinct truth screens over those of the baseline named `baseline` on
    /// `app` at the full budget.
    pub fn sage_over(&self, app: &str, baseline: &str) -> Option<f64> {
        let s = self
            .row(app, Policy::Sage.name())?
            .report
            .truth_screens_visited as f64;
        let d = self.row(app, baseline)?.report.truth_screens_visited as f64;
        (d > 0.0).then(|| s / d)
    }

    /// The exploration table in Markdown.
    pub fn exploration_table(&self) -> String {
        let mut s = String::from(
            "| app | policy | truth screens visited | screens after dedup | activities |",
        );
        for m in MARKS {
            let _ = write!(s, " @{m} truth / dedup / act. |");
        }
        s.push_str(" dedup precision | dedup recall | restarts | unexpected BACKs | s |\n|---|---|---:|---:|---:|");
        for _ in MARKS {
            s.push_str("---:|");
        }
        s.push_str("---:|---:|---:|---:|---:|\n");
        for r in &self.explore {
            let rep = &r.report;
            let _ = write!(
                s,
                "| {} | {} | {} / {} | {} | {} |",
                r.app,
                r.name,
                rep.truth_screens_visited,
                rep.truth_screens_total,
                rep.unique_screens,
                rep.activities
            );
            for (_, truth, dedup, act) in &r.at_marks {
                let _ = write!(s, " {truth} / {dedup} / {act} |");
            }
            let _ = writeln!(
                s,
                " {:.3} | {:.3} | {} | {} | {:.2} |",
                rep.dedup.precision,
                rep.dedup.recall,
                rep.restarts,
                rep.unexpected_backs,
                r.seconds
            );
        }
        s
    }

    /// Truth screens visited at each curve step, per app and policy, in Markdown.
    pub fn curve_table(&self) -> String {
        let marks = crate::cmd_explore::CURVE_MARKS;
        let mut s = String::from("| app | policy |");
        for m in marks {
            let _ = write!(s, " @{m} |");
        }
        s.push_str("\n|---|---|");
        for _ in marks {
            s.push_str("---:|");
        }
        s.push('\n');
        for r in &self.explore {
            let _ = write!(s, "| {} | {} |", r.app, r.name);
            let curve = r.truth_curve();
            for m in marks {
                match curve.iter().find(|(x, _)| *x == m) {
                    Some((_, t)) => {
                        let _ = write!(s, " {t:.0} |");
                    }
                    None => s.push_str(" - |"),
                }
            }
            s.push('\n');
        }
        s
    }

    /// The dataset statistics table in Markdown (the paper's dataset-statistics table).
    pub fn dataset_table(&self) -> String {
        let Some(st) = &self.dataset_stats else {
            return "No dataset was built.\n".into();
        };
        let mut conds: Vec<&String> = st
            .train
            .by_condition
            .keys()
            .chain(st.test.by_condition.keys())
            .collect();
        conds.sort();
        conds.dedup();
        let mut labels: Vec<&String> = st
            .train
            .by_label
            .keys()
            .chain(st.test.by_label.keys())
            .collect();
        labels.sort();
        labels.dedup();
        let mut s = String::from("| split | samples | tasks | steps |");
        for c in &conds {
            let _ = write!(s, " {c} |");
        }
        for l in &labels {
            let _ = write!(s, " {l} |");
        }
        s.push_str("\n|---|---:|---:|---:|");
        s.push_str(&"---:|".repeat(conds.len() + labels.len()));
        s.push('\n');
        for (name, sp) in [("train", &st.train), ("test", &st.test)] {
            let _ = write!(
                s,
                "| {name} | {} | {} | {} |",
                sp.samples, sp.tasks, sp.steps
            );
            for c in &conds {
                let _ = write!(s, " {} |", sp.by_condition.get(*c).copied().unwrap_or(0));
            }
            for l in &labels {
                let _ = write!(s, " {} |", sp.by_label.get(*l).copied().unwrap_or(0));
            }
            s.push('\n');
        }
        let _ = writeln!(
            s,
            "\n{} screens, {} images; variant `{}`, coordinates `{}`.",
            st.screens,
            st.images,
            st.config.variant.as_str(),
            st.config.coords.as_str()
        );
        s
    }

    /// The reliability table: per-class precision/recall/F1 and Macro-F1 per agent.
    pub fn reliability_table(&self) -> String {
        let mut s = String::from(
            "| agent | FOLLOW P / R / F1 | PARTIAL P / R / F1 | IGNORE P / R / F1 | Macro-F1 |\n|---|---:|---:|---:|---:|\n",
        );
        for r in &self.offline {
            let _ = write!(s, "| {} |", r.system);
            for class in ["FOLLOW", "PARTIAL", "IGNORE"] {
                match r.reliability.per_class.get(class) {
                    Some(c) => {
                        let _ = write!(s, " {:.2} / {:.2} / {:.2} |", c.precision, c.recall, c.f1);
                    }
                    None => s.push_str(" - |"),
                }
            }
            let _ = writeln!(s, " {:.3} |", r.reliability.macro_f1);
        }
        s
    }

    /// The whole `report.md`.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# sage demo report\n");
        let _ = writeln!(
            s,
            "App `{}` (generated from seed {}), a drifted v2 with {} changes; {} steps per exploration; \
             {} bootstrap resamples. Every number below comes from this run (total {:.1} s).\n",
            self.app, self.seed, self.drift_changes, self.steps, self.bootstrap, self.seconds
        );
        let _ = writeln!(s, "## Exploration\n");
        let _ = writeln!(
            s,
            "Distinct truth screens visited (of those reachable without credentials), screens after \
             sage-graph dedup of everything observed, and activities; then the same at {} steps.\n",
            MARKS.map(|m| m.to_string()).join(", ")
        );
        s.push_str(&self.exploration_table());
        s.push('\n');
        for app in ["v1", "v2"] {
            let ratios: Vec<String> = self
                .explore
                .iter()
                .filter(|r| r.app == app && !matches!(r.policy, Policy::Sage | Policy::Oracle))
                .filter_map(|r| {
                    self.sage_over(app, &r.name)
                        .map(|x| format!("{x:.2}x those of {}", r.name))
                })
                .collect();
            if !ratios.is_empty() {
                let _ = writeln!(
                    s,
                    "On {app}, SAGE visits {} (truth screens).",
                    ratios.join(", ")
                );
            }
            if let Some(x) = self.sage_over(app, Policy::Oracle.name()) {
                let _ = writeln!(
                    s,
                    "On {app}, SAGE visits {:.1}% of the truth screens the oracle visits in the same budget.",
                    x * 100.0
                );
            }
        }
        let _ = writeln!(
            s,
            "\nTruth screens visited at {} steps (the curves; `oracle` reads the simulator's truth and is the limit):\n",
            crate::cmd_explore::CURVE_MARKS
                .map(|m| m.to_string())
                .join(", ")
        );
        s.push_str(&self.curve_table());
        let _ = writeln!(
            s,
            "\nThe greedy rows follow DroidBot's UtgGreedySearchPolicy (honeynet/droidbot \
             52aeea4a; docs/explorer.md); the `-random` rows use DroidBot's event shuffle. \
             The simulated feeds change by content epoch (cold start, pull-to-refresh, a \
             re-entry after 5 minutes away), as real apps do (docs/simulator.md). \
             `sage explore compare` holds every policy against the `oracle` on ten \
             400-screen apps of mixed archetypes (docs/explorer.md, \"The yardstick\")."
        );
        let _ = writeln!(
            s,
            "\n![exploration v1](plots/exploration_v1.svg)\n![exploration v2](plots/exploration_v2.svg)\n"
        );
        let _ = writeln!(
            s,
            "![truth screens v1](plots/truth_curve_v1.svg)\n![truth screens v2](plots/truth_curve_v2.svg)\n"
        );
        let _ = writeln!(s, "## Priors and dataset\n");
        let _ = writeln!(
            s,
            "{} priors from SAGE's graph of v1; {} perturbed priors under T0-T5 ({} operator applications did not apply).\n",
            self.priors, self.perturbed, self.not_applicable
        );
        s.push_str(&self.dataset_table());
        let _ = writeln!(s, "\n## Offline evaluation\n");
        let matcher = self
            .offline
            .first()
            .map_or("androidcontrol", |r| r.matcher.as_str());
        let _ = writeln!(
            s,
            "Gain in step accuracy over no prior (Delta, in points) per prior condition, with paired \
             bootstrap 95% intervals; matcher `{matcher}`.\n"
        );
        let rows: Vec<_> = self.offline.iter().map(OfflineReport::row).collect();
        s.push_str(&markdown_table("Agent", &rows, |r| r.delta.clone()));
        let _ = writeln!(s, "\nStep accuracy (%) per condition:\n");
        s.push_str(&markdown_table("Agent", &rows, |r| r.accuracy.clone()));
        let _ = writeln!(s, "\nHarm rate (right without the prior, wrong with it):\n");
        s.push_str(&markdown_table("Agent", &rows, |r| r.harm.clone()));
        let _ = writeln!(s, "\n### Reliability decisions\n");
        s.push_str(&self.reliability_table());
        let _ = writeln!(s, "\n![delta](plots/delta.svg)\n");
        let _ = writeln!(s, "## Online evaluation on the drifted app (v2)\n");
        match &self.online_markdown {
            Some(t) => s.push_str(t),
            None => s.push_str("Online evaluation was not run.\n"),
        }
        let _ = writeln!(s, "\n## Time per stage\n\n| stage | seconds |\n|---|---:|");
        for (name, secs) in &self.timing {
            let _ = writeln!(s, "| {name} | {secs:.2} |");
        }
        let _ = writeln!(s, "\n## Files\n");
        s.push_str(&self.files_list());
        s
    }

    fn files_list(&self) -> String {
        let o = self.out.display();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "- apps: `{o}/apps/app_v1.json`, `{o}/apps/app_v2.json`, drift log `{o}/apps/app_v2.drift.json`"
        );
        let _ = writeln!(
            s,
            "- exploration runs (graph.json, curve.csv, events.jsonl): `{o}/explore/<app>/<policy>/`"
        );
        let _ = writeln!(
            s,
            "- priors: `{o}/priors.jsonl`; perturbed priors: `{o}/perturbed.jsonl`"
        );
        for d in &self.datasets {
            let _ = writeln!(s, "- dataset: `{}/`", d.display());
        }
        let _ = writeln!(s, "- predictions and per-agent reports: `{o}/eval/`");
        let _ = writeln!(
            s,
            "- plots: `{o}/plots/*.svg`; this report: `{o}/report.md`"
        );
        s
    }

    /// The short summary printed at the end of a run.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "sage demo: done in {:.1} s; everything is under {}",
            self.seconds,
            self.out.display()
        );
        let _ = writeln!(s, "  report:   {}", self.out.join("report.md").display());
        let _ = writeln!(s, "  plots:    {}", self.out.join("plots").display());
        for d in &self.datasets {
            let _ = writeln!(s, "  dataset:  {}", d.display());
        }
        if let (Some(sage), Some(dfs)) = (
            self.row("v1", Policy::Sage.name()),
            self.row("v1", "dfs-greedy -random"),
        ) {
            let _ = writeln!(
                s,
                "  explore:  SAGE visited {} of {} truth screens of v1 in {} steps (dfs-greedy -random: {}); {} screens after dedup",
                sage.report.truth_screens_visited,
                sage.report.truth_screens_total,
                self.steps,
                dfs.report.truth_screens_visited,
                sage.report.unique_screens
            );
        }
        let _ = writeln!(
            s,
            "  priors:   {} clean, {} perturbed",
            self.priors, self.perturbed
        );
        for r in &self.offline {
            let _ = writeln!(
                s,
                "  offline:  {:<13} avg Delta {:+.1} points, reliability Macro-F1 {:.2}",
                r.system,
                r.avg_delta.unwrap_or(0.0) * 100.0,
                r.reliability.macro_f1
            );
        }
        s
    }

    /// The summary as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        let explore: Vec<_> = self
            .explore
            .iter()
            .map(|r| {
                serde_json::json!({
                    "app": r.app,
                    "policy": r.name,
                    "truth_screens_visited": r.report.truth_screens_visited,
                    "truth_screens_total": r.report.truth_screens_total,
                    "unique_screens": r.report.unique_screens,
                    "activities": r.report.activities,
                    "dedup_precision": r.report.dedup.precision,
                    "dedup_recall": r.report.dedup.recall,
                    "marks": r.at_marks.iter().map(|(m, t, u, a)| serde_json::json!({
                        "step": m, "truth_screens_visited": t, "unique_screens": u, "activities": a})).collect::<Vec<_>>(),
                })
            })
            .collect();
        serde_json::json!({
            "out": self.out.display().to_string(),
            "report": self.out.join("report.md").display().to_string(),
            "seed": self.seed,
            "app": self.app,
            "explore": explore,
            "priors": self.priors,
            "perturbed": self.perturbed,
            "dataset": self.dataset_stats,
            "offline": self.offline.iter().map(OfflineReport::to_json).collect::<Vec<_>>(),
            "online": self.online_json,
            "seconds": self.seconds,
        })
    }
}

/// The online table: rows are agents; success without a prior, then the gain over it per
/// condition (with bootstrap intervals) and for the retrieved prior.
pub fn online_table(reports: &[sage_eval::OnlineReport]) -> String {
    const COLS: [(&str, &str); 7] = [
        ("correct", "Correct"),
        ("local", "Local"),
        ("noise", "Noise"),
        ("omit", "Omit"),
        ("rewrite", "Rewrite"),
        ("other", "Other"),
        ("retrieved", "Retrieved"),
    ];
    let mut s = String::new();
    let tasks = reports.first().map_or(0, |r| r.tasks.len());
    let limit = reports.first().map_or(0, |r| r.config.step_limit);
    let _ = writeln!(
        s,
        "{tasks} tasks (goal, target screen) on v2, priors from SAGE's graph of v1, step limit {limit}. \
         Success without a prior, then the gain in success rate over it (points) with paired bootstrap 95% intervals.\n"
    );
    s.push_str("| Agent | None (success %) |");
    for (_, t) in COLS {
        let _ = write!(s, " {t} |");
    }
    s.push_str(" Avg. |\n|---|---:|");
    s.push_str(&"---:|".repeat(COLS.len() + 1));
    s.push('\n');
    for r in reports {
        let _ = write!(
            s,
            "| {} | {} |",
            r.agent,
            r.success
                .get("none")
                .map_or_else(|| "-".to_string(), |v| format!("{:.1}", v * 100.0))
        );
        for (key, _) in COLS {
            let iv = r.intervals.as_ref().and_then(|i| i.per_condition.get(key));
            let cell = match (r.gain.get(key), iv) {
                (None, _) => "-".to_string(),
                (Some(v), None) => format!("{:+.1}", v * 100.0),
                (Some(v), Some(i)) => {
                    format!(
                        "{:+.1} [{:.1}, {:.1}]",
                        v * 100.0,
                        i.lo * 100.0,
                        i.hi * 100.0
                    )
                }
            };
            let _ = write!(s, " {cell} |");
        }
        let _ = writeln!(
            s,
            " {} |",
            r.avg_gain
                .map_or_else(|| "-".to_string(), |v| format!("{:+.1}", v * 100.0))
        );
    }
    s
}
