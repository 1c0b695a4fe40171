//! Integration tests of sage-prior: enumeration, description and retrieval on random,
//! generated and real graphs (`priors`), and hostile input (`hostile_input`). One test
//! binary for the crate.

mod hostile_input;
mod priors;
