//! # From a graph to priors, and from a prior to six labelled variants
//!
//! Explores a simulated app, turns the graph's paths into (goal, trajectory) priors,
//! retrieves a prior for a goal, then applies the six drift operators T0-T5 to it and
//! prints each variant's reliability label and trusted steps.
//!
//! ```sh
//! cargo run --release -p sage-examples --example priors_and_drift
//! ```

use std::sync::Arc;

use sage_explore::{Policy, SimRunSettings, explore_sim_in_memory, generate};
use sage_perturb::{PerturbConfig, Perturber};
use sage_prior::{BuildConfig, Retriever, XmlDescriber, build_priors};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let app = Arc::new(generate(7, 120)?);
    let settings = SimRunSettings::new(Policy::Sage, 1, 600);
    let (explorer, _) = explore_sim_in_memory(app, &settings)?;
    let graph = &explorer.session().graph;

    // Paths from the entry screen to functional endpoints, described from the XML.
    let priors = build_priors(graph, &XmlDescriber, &BuildConfig::default())?;
    println!(
        "{} priors; the first one:\n  goal: {}\n{}\n",
        priors.len(),
        priors[0].goal,
        priors[0].text
    );

    // BM25 retrieval by goal.
    let retriever = Retriever::new(&priors);
    let goal = &priors[priors.len() / 2].goal;
    for hit in retriever.search(goal, 3) {
        println!("  {:.3}  {}", hit.score, priors[hit.index].goal);
    }

    // T0..T5 on one prior. The same run seed gives the same variants, byte for byte.
    let perturber = Perturber::new(graph, &priors, PerturbConfig::default())?;
    let prior = &priors[priors.len() / 2];
    println!("\nvariants of {:?}:", prior.goal);
    for variant in perturber.apply_all(prior, 42) {
        match variant {
            Ok(v) => println!(
                "  T{} {:<28} {:<8} trusted {:?} of {} steps",
                v.k,
                format!("{:?}", v.operator),
                v.label.as_str(),
                v.trusted,
                v.prior.steps.len()
            ),
            Err(e) => println!("  not applicable: {e}"),
        }
    }
    Ok(())
}
