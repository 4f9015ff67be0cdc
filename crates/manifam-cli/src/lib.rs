//! The `manifam` command's library: argument parsing, the subcommands, printing and reports. The
//! binary (`src/main.rs`) is glue over these modules; runs themselves (configuration, run store,
//! external evaluators, the run directory's files) are the `manifam_run` crate.
#![warn(missing_docs)]

pub mod cli;
pub mod commands;
pub mod compare;
pub mod plot;
pub mod report;
pub mod table;
