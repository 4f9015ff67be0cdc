//! The `manifam` command's library: configuration, run store, external evaluators, progress,
//! reports. The binary (`src/main.rs`) is glue over these modules.
//!
//! Data flow of `manifam run`: [`config`] resolves a task name or TOML file into a
//! [`config::RunConfig`]; [`commands`] starts the evaluator (a built-in [`tasks`] entry or an
//! [`external`] command), opens the [`store`], and runs the core pipeline inside a rayon pool with
//! [`commands::StoreHooks`], which serve stored batches, record new ones and feed [`progress`];
//! [`output`] then writes the run directory. [`embed`] runs the same pipeline and run directory with
//! an evaluator supplied by an embedding program (the Python package).
#![warn(missing_docs)]

pub mod cli;
pub mod commands;
pub mod config;
pub mod embed;
pub mod error;
pub mod external;
pub mod lock;
pub mod log;
pub mod output;
pub mod plot;
pub mod progress;
pub mod report;
pub mod store;
pub mod tasks;
pub mod timing;
