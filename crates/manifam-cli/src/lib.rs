//! The `manifam` command's library: argument parsing, the subcommands, printing and reports. The
//! binary (`src/main.rs`) is glue over these modules; runs themselves (configuration, run store,
//! external evaluators, the run directory's files) are the `manifam_run` crate, re-exported here
//! under their old paths.
#![warn(missing_docs)]

pub mod cli;
pub mod commands;
pub mod plot;
pub mod report;

pub use manifam_run::{
    config, dir, embed, error, evaluator, external, hooks, lock, log, output, progress, store,
    tasks, timing,
};
