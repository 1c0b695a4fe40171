//! `sage demo sweep`: the whole demo pipeline, with small budgets, over many generated
//! apps, to show that every app goes through every stage.
//!
//! App `i` of `n` has seed `first_seed + i` and `min + (max - min) * i / (n - 1)`
//! functional screens, so the sizes run from the smallest to the largest and every seed
//! is a different app (the generator picks the app's details from the seed). App `i`
//! has archetype `Archetype::ALL[i % 6]`, so any six consecutive apps cover every
//! archetype.

use std::path::PathBuf;
use std::time::Instant;

use super::{DemoConfig, Reached, run_demo_tracked};

/// Settings of a sweep.
#[derive(Debug, Clone)]
pub struct SweepConfig {
    /// Number of apps.
    pub apps: usize,
    /// Seed of the first app (app `i` has seed `first_seed + i`).
    pub first_seed: u64,
    /// Functional screens of the first app.
    pub min_screens: usize,
    /// Functional screens of the last app.
    pub max_screens: usize,
    /// Exploration budget per policy and app.
    pub steps: u64,
    /// Online tasks per app.
    pub tasks: usize,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Folder the apps' runs are written under (one sub-folder per app).
    pub out: PathBuf,
    /// Keep each app's run folder (otherwise it is removed once the app is done).
    pub keep: bool,
}

/// One app of a sweep.
#[derive(Debug, Clone)]
pub struct SweepRow {
    /// The app's seed.
    pub seed: u64,
    /// Functional screens asked of the generator.
    pub screens: usize,
    /// The app's archetype.
    pub archetype: sage_explore::Archetype,
    /// How far the run got, with its counts.
    pub reached: Reached,
    /// The error chain when the run did not finish.
    pub error: Option<String>,
    /// Wall time of the app's run.
    pub seconds: f64,
}

impl SweepRow {
    /// Whether the app went through every stage.
    pub fn finished(&self) -> bool {
        self.error.is_none() && self.reached.stage == "done"
    }

    /// The row as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "seed": self.seed,
            "screens_asked": self.screens,
            "archetype": self.archetype.name(),
            "stage": self.reached.stage,
            "finished": self.finished(),
            "graph_screens": self.reached.screens,
            "overlays": self.reached.overlays,
            "priors": self.reached.priors,
            "perturbed": self.reached.perturbed,
            "samples": self.reached.samples,
            "online_tasks": self.reached.online_tasks,
            "seconds": self.seconds,
            "error": self.error,
        })
    }

    /// The row as one line of the table [`TABLE_HEADER`] heads.
    pub fn to_line(&self) -> String {
        let r = &self.reached;
        let mut line = format!(
            "{:>6} {:>7} {:>8} {:>7} {:>8} {:>6} {:>9} {:>7} {:>6} {:>7.2}",
            self.seed,
            self.screens,
            r.stage,
            r.screens,
            r.overlays,
            r.priors,
            r.perturbed,
            r.samples,
            r.online_tasks,
            self.seconds
        );
        if let Some(e) = &self.error {
            line.push_str("  FAILED: ");
            line.push_str(&e.replace('\n', " | "));
        }
        line
    }
}

/// Column titles of [`SweepRow::to_line`].
pub const TABLE_HEADER: &str =
    "  seed screens    stage  graph overlays priors perturbed samples online seconds";

/// Functional screens of app `i` of `n`.
pub fn screens_of(cfg: &SweepConfig, i: usize) -> usize {
    if cfg.apps <= 1 {
        return cfg.min_screens;
    }
    let span = cfg.max_screens.saturating_sub(cfg.min_screens);
    cfg.min_screens + (span * i + (cfg.apps - 1) / 2) / (cfg.apps - 1)
}

/// The archetype of app `i` of a sweep: every archetype in turn.
pub fn archetype_of(i: usize) -> sage_explore::Archetype {
    let all = sage_explore::Archetype::ALL;
    all[i % all.len()]
}

/// Runs the sweep, calling `each` with every row as soon as its app is done.
pub fn run_sweep(cfg: &SweepConfig, mut each: impl FnMut(&SweepRow)) -> Vec<SweepRow> {
    let mut rows = Vec::with_capacity(cfg.apps);
    for i in 0..cfg.apps {
        let seed = cfg.first_seed + i as u64;
        let screens = screens_of(cfg, i);
        let archetype = archetype_of(i);
        let dir = cfg.out.join(format!("app-{seed}-{screens}"));
        let demo = DemoConfig {
            out: dir.clone(),
            seed,
            steps: cfg.steps,
            screens,
            bootstrap: cfg.bootstrap,
            tasks: cfg.tasks,
            archetype,
        };
        let mut reached = Reached::default();
        let t = Instant::now();
        let result = run_demo_tracked(&demo, &mut reached, false);
        let row = SweepRow {
            seed,
            screens,
            archetype,
            reached,
            error: result.err().map(|e| format!("{e:#}")),
            seconds: t.elapsed().as_secs_f64(),
        };
        if !cfg.keep && row.finished() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        each(&row);
        rows.push(row);
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(apps: usize) -> SweepConfig {
        SweepConfig {
            apps,
            first_seed: 1,
            min_screens: 40,
            max_screens: 400,
            steps: 10,
            tasks: 1,
            bootstrap: 0,
            out: PathBuf::new(),
            keep: false,
        }
    }

    #[test]
    fn sizes_run_from_the_smallest_to_the_largest() {
        let c = cfg(50);
        let sizes: Vec<usize> = (0..50).map(|i| screens_of(&c, i)).collect();
        assert_eq!(sizes[0], 40);
        assert_eq!(sizes[49], 400);
        assert!(sizes.windows(2).all(|w| w[0] < w[1]), "{sizes:?}");
        assert_eq!(screens_of(&cfg(1), 0), 40);
    }

    #[test]
    fn six_consecutive_apps_cover_every_archetype() {
        let seen: std::collections::BTreeSet<_> = (3..9).map(archetype_of).collect();
        assert_eq!(seen.len(), sage_explore::Archetype::ALL.len());
    }
}
