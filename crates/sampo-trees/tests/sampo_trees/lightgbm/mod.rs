//! LightGBM model files: fixtures made by LightGBM 4.7, round trips, hostile files.

mod common;
mod fixtures;
mod hostile;
mod random_model;
mod roundtrip;
mod written;
