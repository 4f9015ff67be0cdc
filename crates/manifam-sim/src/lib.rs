//! Soft-hand simulators and their manipulation tasks.
#![warn(missing_docs)]
