//! sampo-core
#![forbid(unsafe_code)]
