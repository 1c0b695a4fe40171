//! Integration tests of sage-explore: the explorers on generated simulated apps,
//! determinism, faults, checkpoints and resume after a kill -9, and the visual judges on
//! the simulator's screenshots.

mod explore;
mod judge;
