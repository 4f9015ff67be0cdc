//! Soft-hand simulators and their manipulation tasks.
//!
//! - [`hand2d`]: the planar three-finger soft hand of Sun, King and Pollard (2021), §4.1: foam
//!   fingers as implicit pseudo-rigid-body chains, a rigid rod, Coulomb contact, fingertip drives
//!   following cubic Bézier curves.
//! - [`hand3d`]: the 3-D tendon-driven soft hand of §4.2: foam fingers as discrete Kirchhoff
//!   rods in joint coordinates, tendons along their surface.
//! - [`tasks`]: the rotation tasks `rotate2d-a`, `rotate2d-b`, `rotate2d-c` as [`manifam::Task`]s.
//! - [`tasks3d`]: the 3-D twisting tasks `rotate3d` and `rotate3d-wide`.
//! - [`render`]: filmstrips and animations of rollouts.
//! - [`render3d`]: filmstrips of 3-D rollouts, top and oblique views.
//!
//! ```
//! use manifam::Task;
//! let tasks = manifam_sim::tasks::builtin_tasks();
//! let a = &tasks[0];
//! assert_eq!(a.name(), "rotate2d-a");
//! let theta = manifam_sim::tasks::Rotate2d::rest_theta(a.space());
//! let outcome = a.evaluate(&theta);
//! assert!(!outcome.success); // holding still does not rotate the rod
//! ```
#![warn(missing_docs)]

pub mod error;
pub mod hand2d;
pub mod hand3d;
pub mod render;
pub mod render3d;
pub mod tasks;
pub mod tasks3d;

pub use error::{Result, SimError};
