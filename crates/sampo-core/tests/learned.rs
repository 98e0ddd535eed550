//! Tests of `sampo_core::learned`: feature assembly, least-squares fits, residual composition and
//! NARX dynamics.

mod learned {
    pub mod common;
    mod composite;
    mod control;
    mod errors;
    mod features;
    mod integrated;
    mod linear;
    mod narx;
}
