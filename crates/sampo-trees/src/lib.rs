//! sampo-trees
#![forbid(unsafe_code)]
