//! sylva-eval: studies and evaluations over the environment — experiments, statistics,
//! curves, plots and reports. Depends on sylva-env; nothing depends on it but the binary.

#![warn(missing_docs)]

pub mod compare;
pub mod curve;
pub mod forest;
pub mod nbv;
pub mod plan;
pub mod plot;
pub mod record;
pub mod records;
pub mod reference;
pub mod rounds;
pub mod scene;
pub mod states;
pub mod stats;
pub mod study_metrics;
pub mod study_viewpoints;
pub mod task;
pub mod training;
