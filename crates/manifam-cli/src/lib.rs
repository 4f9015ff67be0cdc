//! The `manifam` command's library: configuration, run store, external evaluators, progress,
//! reports. The binary (`src/main.rs`) is glue over these modules.

pub mod plot;
pub mod report;
