//! sylva-env: the simulated exploration environment (SPEC §1–§4, §7).
//!
//! Data flow of one scan: a [`world::World`] (parry3d scene + ground truth) is sensed by a
//! [`sensor::Lidar`] from the [`robot`]'s pose; the returned points update the
//! [`grid::OccupancyMap`] (log-odds, OctoMap sensor model) and the [`stats::ViewpointStats`].
//! 2D and 3D share the code: grids are generic over the dimension `D`.

#![warn(missing_docs)]
// Loops over the axes of `[T; D]` arrays read best with an index.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod explore;
pub mod goal;
pub mod grid;
pub mod io;
pub mod mapfiles;
pub mod predictor;
pub mod quality;
pub mod rl;
pub mod robot;
pub mod roi;
pub mod scans;
pub mod seeds;
pub mod sensor;
pub mod sim;
pub mod stats;
pub mod world;

/// The shared error type (crate `sylva-core`).
pub use sylva_core::error;
pub use sylva_core::error::{Error, Result};
pub use sylva_core::stats as core_stats;
