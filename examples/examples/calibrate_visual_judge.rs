//! Calibrating the visual judges on the simulator: how far apart are two observations
//! that the structural check cannot tell apart, for the perceptual hash and for the
//! layout signature?
//!
//! The dedup rule merges two screens when the Jaccard similarity of their control-path
//! sets is at least `tau_xml` AND the visual judge agrees. This example shows how to
//! embed the explorer with a device of your own (here a wrapper that records every
//! observation and its truth), then measures, over all pairs of observations of a run
//! that pass the structural check (same package and activity, `S_xml >= tau_xml`), two
//! distances, split by whether the simulator's truth says they are one functional
//! screen:
//! - `PerceptualHashJudge`'s: the Hamming distance of 256-bit gradient hashes;
//! - `LayoutJudge`'s: the neighbour pairs (of 1102) of an 18 x 32 grid on which the two
//!   layout signatures disagree.
//!
//! A threshold separates the two kinds of pair only where the cumulative shares below
//! show a gap. With the real fixtures present (`../shared/fixtures`), it also prints
//! both distances for the DroidBot screenshot pairs that the tests of sage-graph use.
//!
//! Run: `cargo run --release -p sage-examples --example calibrate_visual_judge -- 1 4 10`
//! (the arguments are generated-app seeds; default 1 2 3).

use std::sync::Arc;

use sage_explore::{
    Budgets, Device, DeviceError, Explorer, HeuristicAnnotator, Observation, Policy, RunConfig,
    SimDevice, SimTruth, generate,
};
use sage_graph::{
    Action, AlwaysSame, ControlPathSet, DedupConfig, LAYOUT_BITS, LayoutBands, LayoutJudge,
    LayoutSignature, PerceptualHashJudge, Screen, ScreenDeduper, Screenshot,
};

/// One observation: its truth id, activity, package, control paths, hash and layout.
struct Seen {
    truth: String,
    activity: String,
    package: String,
    paths: ControlPathSet,
    hash: image_hasher::ImageHash,
    layout: LayoutSignature,
    bands: LayoutBands,
}

/// A device that is the simulator, plus a record of every observation with a screenshot.
struct Recorder<'a> {
    inner: &'a mut SimDevice,
    hasher: &'a image_hasher::Hasher,
    seen: &'a mut Vec<Seen>,
}

impl Device for Recorder<'_> {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<Observation, DeviceError> {
        let o = self.inner.observe()?;
        let truth = self.inner.observed_truth().map(|t| t.id.clone());
        if let (Some(truth), Some(png), Ok(screen)) = (
            truth,
            o.screenshot.as_deref(),
            Screen::parse(&o.xml, "<simulator>"),
        ) {
            if let Ok(img) = image::load_from_memory(png) {
                self.seen.push(Seen {
                    truth,
                    activity: o.activity.clone().unwrap_or_default(),
                    package: screen.package().to_string(),
                    paths: screen.control_paths(),
                    hash: self.hasher.hash_image(&img),
                    layout: LayoutSignature::of_image(&img),
                    bands: LayoutBands::of_image(&img),
                });
            }
        }
        Ok(o)
    }
    fn perform(&mut self, action: &Action) -> Result<(), DeviceError> {
        self.inner.perform(action)
    }
    fn restart_app(&mut self) -> Result<(), DeviceError> {
        self.inner.restart_app()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut seeds: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse::<u64>())
        .collect::<Result<_, _>>()?;
    if seeds.is_empty() {
        seeds = vec![1, 2, 3];
    }
    // The judge's own hash: 16x16 gradient (see `PerceptualHashJudge`).
    let hasher = image_hasher::HasherConfig::new()
        .hash_size(16, 16)
        .hash_alg(image_hasher::HashAlg::Gradient)
        .to_hasher();
    let tau = DedupConfig::default().tau_xml;
    // Histograms of distances for same-truth and different-truth pairs, per judge.
    let mut hash = Hist::new(256);
    let mut layout = Hist::new(LAYOUT_BITS as usize);
    let mut backstopped = [0u64; 2];
    // Pairs beyond the layout threshold whose full-width bands are the same reordered,
    // and of those the ones the hash backstop lets through (the judge merges them).
    let mut reordered = [0u64; 2];
    let mut reordered_merged = [0u64; 2];
    for seed in seeds {
        let app = Arc::new(generate(seed, sage_explore::DEFAULT_SCREENS)?);
        let package = app.package.clone();
        let mut device = SimDevice::shared(app, 1).with_screenshots(true);
        let size = device.screen_size();
        // XML-only dedup inside the run: every observation is recorded either way.
        let mut explorer = Explorer::new(
            Policy::Sage,
            1,
            &package,
            RunConfig::with_budget(600),
            Budgets::default(),
            Box::new(HeuristicAnnotator),
            ScreenDeduper::new(DedupConfig::default(), Box::new(AlwaysSame)),
            size,
        )?;
        let mut seen = Vec::new();
        while explorer.step(&mut Recorder {
            inner: &mut device,
            hasher: &hasher,
            seen: &mut seen,
        })? {}
        for (i, a) in seen.iter().enumerate() {
            for b in &seen[..i] {
                if a.package != b.package
                    || a.activity != b.activity
                    || a.paths.jaccard(&b.paths) < tau
                {
                    continue;
                }
                let one = a.truth == b.truth;
                let (h, l) = (a.hash.dist(&b.hash), a.layout.distance(&b.layout));
                hash.add(h as usize, one);
                layout.add(l as usize, one);
                // Pairs whose layouts agree but that the hash backstop keeps apart.
                if l <= LayoutJudge::DEFAULT_MAX_DISTANCE
                    && h > LayoutJudge::DEFAULT_MAX_HASH_DISTANCE
                {
                    backstopped[usize::from(!one)] += 1;
                }
                if l > LayoutJudge::DEFAULT_MAX_DISTANCE && a.bands.reordered(&b.bands) {
                    reordered[usize::from(!one)] += 1;
                    if h <= LayoutJudge::DEFAULT_MAX_HASH_DISTANCE {
                        reordered_merged[usize::from(!one)] += 1;
                    }
                }
            }
        }
        println!("app {seed}: {} observations", seen.len());
    }
    let (ns, nd) = hash.totals();
    println!("pairs past the structural check: {ns} of one truth screen, {nd} of two");
    println!();
    println!(
        "perceptual hash (PerceptualHashJudge, default max {} bits of 256):",
        PerceptualHashJudge::DEFAULT_MAX_DISTANCE
    );
    hash.print(&[
        0, 4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48, 52, 56, 60, 64,
    ]);
    println!();
    println!(
        "layout (LayoutJudge, default max {} of {LAYOUT_BITS} neighbour pairs):",
        LayoutJudge::DEFAULT_MAX_DISTANCE
    );
    layout.print(&[0, 1, 2, 4, 8, 16, 24, 32, 48, 64, 72, 96, 128, 192, 256]);
    println!(
        "layout within {} but hash beyond the backstop ({} bits): {} pairs of one screen, {} of two",
        LayoutJudge::DEFAULT_MAX_DISTANCE,
        LayoutJudge::DEFAULT_MAX_HASH_DISTANCE,
        backstopped[0],
        backstopped[1]
    );
    println!(
        "layout beyond {} but the same bands reordered: {} pairs of one screen, {} of two; \
         within the hash backstop too (merged): {} of one, {} of two",
        LayoutJudge::DEFAULT_MAX_DISTANCE,
        reordered[0],
        reordered[1],
        reordered_merged[0],
        reordered_merged[1]
    );
    fixture_pairs();
    Ok(())
}

/// Distances of same-truth (`one`) and different-truth pairs.
struct Hist {
    one: Vec<u64>,
    two: Vec<u64>,
}

impl Hist {
    fn new(max: usize) -> Self {
        Hist {
            one: vec![0; max + 1],
            two: vec![0; max + 1],
        }
    }

    fn add(&mut self, d: usize, one: bool) {
        let h = if one { &mut self.one } else { &mut self.two };
        let last = h.len() - 1;
        h[d.min(last)] += 1;
    }

    fn totals(&self) -> (u64, u64) {
        (self.one.iter().sum(), self.two.iter().sum())
    }

    /// Cumulative shares at each threshold: the share of pairs a judge with that maximum
    /// distance would merge, and the largest distance seen of each kind.
    fn print(&self, at: &[usize]) {
        let (ns, nd) = self.totals();
        println!("max distance | one screen merged | two screens merged");
        for &d in at {
            let cs: u64 = self.one[..=d.min(self.one.len() - 1)].iter().sum();
            let cd: u64 = self.two[..=d.min(self.two.len() - 1)].iter().sum();
            println!(
                "{d:12} | {:17.3} | {:18.3}",
                cs as f64 / ns.max(1) as f64,
                cd as f64 / nd.max(1) as f64
            );
        }
        let max = |h: &[u64]| h.iter().rposition(|&c| c > 0).unwrap_or(0);
        let min_two = self.two.iter().position(|&c| c > 0).unwrap_or(0);
        let min_two_above0 = self
            .two
            .iter()
            .skip(1)
            .position(|&c| c > 0)
            .map_or(0, |p| p + 1);
        println!(
            "one screen: largest distance {}; two screens: smallest {min_two}, smallest above 0 {min_two_above0} ({} pairs at 0)",
            max(&self.one),
            self.two[0]
        );
    }
}

/// Both distances on the real DroidBot screenshot pairs of sage-graph's tests.
fn fixture_pairs() {
    let fx =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/droidbot");
    if !fx.is_dir() {
        println!("(no ../shared/fixtures: real screenshot pairs skipped)");
        return;
    }
    let (hash, layout) = (PerceptualHashJudge::default(), LayoutJudge::default());
    println!();
    println!("real screenshots (DroidBot runs) | phash | layout");
    for (what, a, b) in [
        (
            "Habitica task list, content changed (merge)",
            "habitica/states/screen_2020-08-29_220326.jpg",
            "habitica/states/screen_2020-08-29_220358.jpg",
        ),
        (
            "QQ Music feedback form before/after typing (merge)",
            "qqmusic/output/states/screen_2021-12-06_204625.jpg",
            "qqmusic/output/states/screen_2021-12-06_204632.jpg",
        ),
        (
            "Wikipedia Settings / Developer settings (apart)",
            "wikipedia/Wikipedia/droidbot/states/screen_2020-08-30_134021.jpg",
            "wikipedia/Wikipedia/droidbot/states/screen_2020-08-30_140440.jpg",
        ),
    ] {
        let (a, b) = (Screenshot::File(fx.join(a)), Screenshot::File(fx.join(b)));
        match (
            hash.distance(&a, &b),
            layout.distance(&a, &b),
            layout.reordered(&a, &b),
        ) {
            (Ok(h), Ok(l), Ok(moved)) => {
                let note = if moved { " (bands reordered)" } else { "" };
                println!("{what} | {h} | {l}{note}");
            }
            (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => println!("{what} | {e}"),
        }
    }
}
