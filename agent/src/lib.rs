//! sylva's MuZero agent (Schrittwieser et al. 2020; Gumbel MuZero, Danihelka et al. 2022):
//! categorical supports, batched search over hidden states, the networks (burn) and their
//! allocation-free inference path, replay and training targets. Without the `burn` feature it
//! is the runtime a robot carries: a policy folder's ONNX weights on the inference path
//! (`conv`, `dense`), and the search (docs/runtime.md).

#![warn(missing_docs)]
// Index loops over parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod arch;
#[cfg(feature = "burn")]
pub mod bench;
pub mod conv;
pub mod dense;
pub mod exported;
pub mod fp;
#[cfg(feature = "burn")]
pub mod learner;
pub mod mcts;
pub mod model;
#[cfg(feature = "burn")]
pub mod net;
pub mod onnx;
pub mod replay;
pub mod support;

pub use mcts::{Search, SearchConfig, SearchResult};
pub use model::{Inference, Model};
pub use support::{Support, h, h_inv};
