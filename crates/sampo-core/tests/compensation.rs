//! Tests of `sampo_core::compensation` on a synthetic plant family whose dynamics depend on a
//! condition: the paper's compensation at unseen conditions, the adaptive one under a parameter
//! change, determinism, and finiteness.

mod compensation {
    pub mod common;
    mod determinism;
    mod errors;
    mod generalisation;
    mod online;
    mod properties;
}
