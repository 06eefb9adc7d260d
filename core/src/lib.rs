//! What every sylva crate shares and nothing else: the error type a library caller matches on,
//! the validation contract of configs, atomic output (`out`), stopping on request (`stop`) and the
//! self-play bench's phase timers (`phases`). It sits below the simulator (`sylva-env`) and the
//! agent (`sylva-agent`), so that neither depends on the other for it.

#![warn(missing_docs)]

pub mod error;
pub mod out;
pub mod phases;
pub mod stats;
pub mod stop;

pub use error::{Error, Result, check_range, one_line};

/// A config that can check its own ranges; `file` names the source in messages. Every config
/// struct is serde with `deny_unknown_fields` and is validated once, where it is loaded.
pub trait Validate {
    /// Check every value's range; errors name `file` and the key.
    fn validate(&self, file: &str) -> Result<()>;
}
