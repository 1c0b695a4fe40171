//! The `sage` command line: the definition of the interface and glue code. Flags are
//! parsed into validated settings and handed to the library crates; no algorithm lives
//! here.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
// The device and model back-ends live in the library target (`sage_cli`), so that Rust
// programs can embed them; the commands below reach them as `crate::adb`, `crate::vlm`.
use sage_cli::{adb, util, vlm};

mod cmd_dataset;
mod cmd_demo;
mod cmd_eval;
mod cmd_explore;
mod cmd_graph;
mod cmd_learn;
mod cmd_perturb;
mod cmd_precision;
mod cmd_priors;
mod cmd_sim;
mod demo;
mod outputs;
mod owned;

/// sage: turn autonomous exploration of mobile apps into reliable knowledge for GUI
/// agents, and measure whether agents use that knowledge well.
///
/// The pipeline: `sage explore` an app into a deduplicated UI transition graph,
/// `sage priors build` (goal, trajectory) priors from it, `sage perturb` them into
/// labelled noisy priors, `sage dataset build` step-level training and test sets, and
/// `sage eval` agents on them. `sage demo` runs all of it on built-in simulated apps.
#[derive(Debug, Parser)]
#[command(name = "sage", version, about, long_about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    #[command(about = "Run the whole pipeline on built-in simulated apps (no phone, no model)")]
    Demo(cmd_demo::DemoArgs),
    #[command(about = "Parse, deduplicate, import, inspect and export UI transition graphs")]
    Graph(cmd_graph::GraphArgs),
    #[command(about = "Explore an app (simulated or on a device) into a UI transition graph")]
    Explore(Box<cmd_explore::ExploreArgs>),
    #[command(about = "Generate, drift and serve simulated apps")]
    Sim(cmd_sim::SimArgs),
    #[command(about = "Build (goal, trajectory) priors from a graph and retrieve them by goal")]
    Priors(cmd_priors::PriorsArgs),
    #[command(about = "Apply the six drift operators T0-T5 to priors")]
    Perturb(cmd_perturb::PerturbArgs),
    /// Build step-level training and test datasets.
    Dataset(cmd_dataset::DatasetArgs),
    #[command(about = "Run reference or model agents and score them offline and online")]
    Eval(cmd_eval::EvalArgs),
    #[command(about = "Train the learned agent on datasets and compare the training regimes")]
    Learn(cmd_learn::LearnArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd_demo::run(a),
        Command::Graph(a) => cmd_graph::run(a),
        Command::Explore(a) => cmd_explore::run(*a),
        Command::Sim(a) => cmd_sim::run(a),
        Command::Priors(a) => cmd_priors::run(a),
        Command::Perturb(a) => cmd_perturb::run(a),
        Command::Dataset(a) => cmd_dataset::run(a),
        Command::Eval(a) => cmd_eval::run(a),
        Command::Learn(a) => cmd_learn::run(a),
    };
    util::finish(result)
}

#[cfg(test)]
mod help_tests {
    use clap::CommandFactory;

    /// Every command whose arguments carry a long help (`long_about`) shows it under
    /// `--help`: a doc comment on the enum variant would replace it with its one line.
    #[test]
    fn long_help_reaches_every_command_that_has_one() {
        let root = super::Cli::command();
        let with_long_help = [
            "demo",
            "demo sweep",
            "graph",
            "graph dedup",
            "graph import-droidbot",
            "graph corpus",
            "graph bench-index",
            "graph judge",
            "explore",
            "explore precision",
            "explore reach",
            "sim",
            "sim generate",
            "sim drift",
            "sim run",
            "priors",
            "priors build",
            "priors retrieve",
            "priors measure",
            "perturb",
            "dataset build",
            "dataset import-aitz",
            "dataset import-androidcontrol",
            "eval",
            "learn",
        ];
        for path in with_long_help {
            let mut c = &root;
            for name in path.split(' ') {
                c = c
                    .find_subcommand(name)
                    .unwrap_or_else(|| panic!("no command `sage {path}`"));
            }
            let long = c.get_long_about().map(ToString::to_string);
            let short = c.get_about().map(ToString::to_string);
            assert!(
                long.is_some() && long != short,
                "`sage {path} --help` shows only its one-line about"
            );
        }
    }
}
