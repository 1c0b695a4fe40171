//! Integration tests of sage-eval: datasets (`dataset`), scoring, agents and online
//! evaluation (`eval`), and hostile input (`hostile_input`). One test binary for the crate.

mod dataset;
mod degenerate;
mod eval;
mod hostile_input;
