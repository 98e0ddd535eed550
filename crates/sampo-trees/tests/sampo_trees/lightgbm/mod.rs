//! LightGBM model files: fixtures made by LightGBM 4.7, round trips, hostile files.

mod audit;
mod common;
mod csv;
mod fixtures;
mod hostile;
mod mutate;
mod random_model;
mod roundtrip;
mod written;
