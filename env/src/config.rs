//! Config loading: presets (`configs/<kind>/<name>.toml`, embedded at build time) or a path.
//! Every config struct is serde with `deny_unknown_fields` and has a `validate` run once here,
//! so errors name the file and key.

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use std::path::Path;

include!(concat!(env!("OUT_DIR"), "/presets.rs"));

pub use sylva_core::Validate;

/// Names of the presets of one kind (`worlds`, `lidars`, ...), sorted.
pub fn preset_names(kind: &str) -> Vec<&'static str> {
    let prefix = format!("{kind}/");
    PRESETS.iter().filter_map(|(k, _)| k.strip_prefix(prefix.as_str())).collect()
}

/// The TOML text of a preset, if it exists.
pub fn preset_text(kind: &str, name: &str) -> Option<&'static str> {
    let key = format!("{kind}/{name}");
    PRESETS.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
}

/// Whether a `--world`-style argument names a file rather than a preset.
pub fn is_path(arg: &str) -> bool {
    arg.ends_with(".toml") || arg.contains('/') || arg.contains('\\')
}

/// Load a config of `kind` from a preset name or a TOML file path, parse and validate it.
/// Returns the config and the label used in messages (the path or `preset <name>`).
pub fn load<T: DeserializeOwned + Validate>(kind: &str, arg: &str) -> Result<(T, String)> {
    let (text, label) = if is_path(arg) {
        let text = std::fs::read_to_string(arg).map_err(|e| Error::user_io(Path::new(arg), e))?;
        (text, arg.to_string())
    } else {
        match preset_text(kind, arg) {
            Some(t) => (t.to_string(), format!("configs/{kind}/{arg}.toml")),
            None => {
                let names = preset_names(kind);
                return Err(Error::input(format!(
                    "unknown {} preset `{arg}` (allowed: {}, or a path to a .toml file)",
                    kind.trim_end_matches('s'),
                    summarize(&names)
                )));
            }
        }
    };
    let cfg = parse::<T>(&text, &label)?;
    Ok((cfg, label))
}

/// Parse TOML text into a validated config; errors are one line: `file:line: message`.
pub fn parse<T: DeserializeOwned + Validate>(text: &str, label: &str) -> Result<T> {
    let cfg: T = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].lines().count().max(1));
        let msg = e.message().replace('\n', " ");
        Error::Config { file: label.to_string(), line, message: msg }
    })?;
    cfg.validate(label)?;
    Ok(cfg)
}

fn summarize(names: &[&str]) -> String {
    if names.len() <= 12 {
        names.join(", ")
    } else {
        format!("{}, ... ({} in all; see configs/)", names[..12].join(", "), names.len())
    }
}
