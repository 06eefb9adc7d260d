//! sylva-assess: a map that a real robot built, judged cuboid by cuboid without ground truth
//! (SPEC §12; thesis §3.2.2, the REAL experiment). [`cloud`] reads one scan (PCD, PLY,
//! LAS/LAZ, NPY); [`trajectory`] reads the robot's poses and interpolates them at scan times;
//! [`entropy`] holds the no-ground-truth baselines that map-evaluation tools offer (Mean Map
//! Entropy and Mean Plane Variance, Razlaw et al. 2015); [`suggest`] the views a goal policy
//! would take next on the assessed map.

#![warn(missing_docs)]

pub mod bag;
pub mod cloud;
pub mod entropy;
pub mod pipeline;
pub mod preset;
pub mod reference;
pub mod request;
pub mod suggest;
pub mod trajectory;
