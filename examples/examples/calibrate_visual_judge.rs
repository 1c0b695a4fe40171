//! Calibrating the visual judge on the simulator: how far apart are the perceptual
//! hashes of two observations that the structural check cannot tell apart?
//!
//! The dedup rule merges two screens when the Jaccard similarity of their control-path
//! sets is at least `tau_xml` AND the visual judge agrees. This example shows how to
//! embed the explorer with a device of your own (here a wrapper that records every
//! observation and its truth), then measures, over all pairs of observations of a run
//! that pass the structural check (same package and activity, `S_xml >= tau_xml`), the
//! Hamming distance of their 256-bit gradient hashes, split by whether the simulator's
//! truth says they are one functional screen. A threshold separates the two only where
//! the cumulative shares below show a gap.
//!
//! Run: `cargo run --release -p sage-examples --example calibrate_visual_judge -- 1 4 10`
//! (the arguments are generated-app seeds; default 1 2 3).

use std::sync::Arc;

use sage_explore::{
    Budgets, Device, DeviceError, Explorer, HeuristicAnnotator, Observation, Policy, RunConfig,
    SimDevice, SimTruth, generate,
};
use sage_graph::{Action, AlwaysSame, ControlPathSet, DedupConfig, Screen, ScreenDeduper};

/// One observation: its truth id, activity, package, control paths and hash.
struct Seen {
    truth: String,
    activity: String,
    package: String,
    paths: ControlPathSet,
    hash: image_hasher::ImageHash,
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
    // Histograms of distances (0..=256) for same-truth and different-truth pairs.
    let mut same = vec![0u64; 257];
    let mut diff = vec![0u64; 257];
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
                let d = a.hash.dist(&b.hash) as usize;
                if a.truth == b.truth {
                    same[d] += 1;
                } else {
                    diff[d] += 1;
                }
            }
        }
        println!("app {seed}: {} observations", seen.len());
    }
    let (ns, nd): (u64, u64) = (same.iter().sum(), diff.iter().sum());
    println!("pairs past the structural check: {ns} of one truth screen, {nd} of two");
    println!("max distance | one screen merged | two screens merged");
    let (mut cs, mut cd) = (0u64, 0u64);
    for d in 0..=256 {
        cs += same[d];
        cd += diff[d];
        if d % 4 == 0 && (cs < ns || cd < nd || d == 0) {
            println!(
                "{d:12} | {:17.3} | {:18.3}",
                cs as f64 / ns.max(1) as f64,
                cd as f64 / nd.max(1) as f64
            );
        }
    }
    Ok(())
}
