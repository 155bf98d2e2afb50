//! The integration tests, one binary (each file a module, linked once
//! against the crate and its dependencies rather than once per file).

mod common;

mod bad_input;
mod bop_layout;
mod check_results;
mod cli;
mod compare;
mod datasets;
mod detection;
mod fuzz_corpus;
mod layering;
mod linemod_preprocessed;
mod memory;
mod mesh_readers;
mod method;
mod metric_oracles;
mod network;
mod official_renderer;
mod official_toolkit;
mod prepare;
mod protocols;
mod published;
mod readme;
mod refiner;
mod renderer;
mod runs;
mod visualize;
mod voting_and_pose;
