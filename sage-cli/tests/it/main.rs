//! Integration tests of the `sage` binary: the ADB device against a loopback adb server
//! (`adb`), the demo (`demo`), `sage graph dedup` (`graph_dedup`), hostile input
//! (`hostile_input`), the app sizes and archetypes of `sage explore precision` and
//! `faults` (`explore_sizes`) and the model-backed seams against a loopback OpenAI-compatible
//! server (`vlm`, `perturb_vlm`, `seams_vlm`). One test binary for the crate; the fixtures they share are under
//! `tests/data`.

mod adb;
mod demo;
mod eval_verdicts;
mod explore_sizes;
#[path = "../support/fake_model.rs"]
mod fake_model;
mod graph_dedup;
mod hostile_input;
mod perturb_vlm;
mod seams_vlm;
mod vlm;
