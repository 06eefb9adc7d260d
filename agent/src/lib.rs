//! sylva's MuZero agent (Schrittwieser et al. 2020; Gumbel MuZero, Danihelka et al. 2022):
//! categorical supports, batched search over hidden states, the networks (burn) and their
//! allocation-free inference path, replay and training targets.

#![warn(missing_docs)]
// Index loops over parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod dense;
pub mod exported;
pub mod fp;
pub mod learner;
pub mod mcts;
pub mod model;
pub mod net;
pub mod onnx;
pub mod replay;
pub mod support;

pub use mcts::{Search, SearchConfig, SearchResult};
pub use model::{Inference, Model};
pub use support::{Support, h, h_inv};
