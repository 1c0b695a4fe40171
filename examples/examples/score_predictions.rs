//! # Score an agent under imperfect priors
//!
//! Builds a small step-level test set from a simulated app (every test step under the
//! six prior conditions and without a prior), answers it with the reference `gated` and
//! `blind-follow` agents, and prints step accuracy, the gain over no prior (Delta) per
//! condition, and reliability Macro-F1. Replace the reference agent with your model's
//! responses (`preds.jsonl`) to score a real agent the same way.
//!
//! ```sh
//! cargo run --release -p sage-examples --example score_predictions
//! ```

use std::sync::Arc;

use sage_eval::{
    BootstrapConfig, DatasetBuilder, DatasetConfig, MatcherPreset, OfflineReport, ReferenceAgent,
    TemplateTeacher, read_test_samples, run_agent, score, write_dataset,
};
use sage_explore::{Policy, SimRunSettings, explore_sim_in_memory, generate};
use sage_perturb::{PerturbConfig, Perturber};
use sage_prior::{BuildConfig, XmlDescriber, build_priors};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::temp_dir().join("sage-example-score");
    let app = Arc::new(generate(11, 120)?);
    let settings = SimRunSettings::new(Policy::Sage, 1, 600);
    let (explorer, _) = explore_sim_in_memory(app, &settings)?;
    let graph = &explorer.session().graph;
    let priors = build_priors(graph, &XmlDescriber, &BuildConfig::default())?;
    let perturber = Perturber::new(graph, &priors, PerturbConfig::default())?;
    let perturbed: Vec<_> = priors
        .iter()
        .flat_map(|p| perturber.apply_all(p, 1))
        .filter_map(Result::ok)
        .collect();

    // The test split holds every test step under all six conditions plus no prior.
    let mut builder = DatasetBuilder::new(DatasetConfig::default());
    builder.add_graph(graph, &out);
    builder.add_perturbed(perturbed)?;
    write_dataset(&builder.build()?, &out, &TemplateTeacher)?;
    let samples = read_test_samples(&out.join("test_samples.jsonl"))?;

    for agent in [ReferenceAgent::BlindFollow, ReferenceAgent::Gated] {
        let mut a = agent.build(&samples);
        let preds = run_agent(a.as_mut(), &samples, &out, |_| {})?;
        let scored = score(&samples, &preds, MatcherPreset::AndroidControl)?;
        let report = OfflineReport::new(
            agent.as_str(),
            &scored,
            &BootstrapConfig {
                b: 500,
                ..BootstrapConfig::default()
            },
        );
        println!("{}", report.to_markdown());
    }
    Ok(())
}
