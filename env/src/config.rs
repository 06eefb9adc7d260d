//! Config loading: presets (`configs/<kind>/<name>.toml`, embedded at build time) or a path.
//! Every config struct is serde with `deny_unknown_fields` and has a `validate` run once here,
//! so errors name the file and key.

use crate::error::{Error, Result};
use serde::de::DeserializeOwned;
use std::path::Path;

include!(concat!(env!("OUT_DIR"), "/presets.rs"));

pub use sylva_core::Validate;

/// Names of the presets of one kind (`worlds`, `lidars`, ...; `""` for the files directly in
/// configs/, such as `study-metrics`), sorted.
pub fn preset_names(kind: &str) -> Vec<&'static str> {
    let prefix = format!("{kind}/");
    PRESETS
        .iter()
        .filter_map(|(k, _)| {
            if kind.is_empty() { (!k.contains('/')).then_some(*k) } else { k.strip_prefix(prefix.as_str()) }
        })
        .collect()
}

/// The TOML text of a preset, if it exists.
pub fn preset_text(kind: &str, name: &str) -> Option<&'static str> {
    let key = if kind.is_empty() { name.to_string() } else { format!("{kind}/{name}") };
    PRESETS.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
}

/// The preset a path names as `configs/<kind>/<name>.toml` (the source tree's own path).
fn preset_at(kind: &str, path: &str) -> Option<&'static str> {
    let key = path.replace('\\', "/");
    let key = key.strip_prefix("configs/")?.strip_suffix(".toml")?;
    let name = if kind.is_empty() { key } else { key.strip_prefix(kind)?.strip_prefix('/')? };
    preset_text(kind, name)
}

/// Whether a `--world`-style argument names a file rather than a preset.
pub fn is_path(arg: &str) -> bool {
    arg.ends_with(".toml") || arg.contains('/') || arg.contains('\\')
}

/// Load a config of `kind` from a preset name or a TOML file path, parse and validate it.
/// A preset's own path (`configs/<kind>/<name>.toml`) works from any directory: when no such
/// file exists there, the embedded preset is read. Returns the config and the label used in
/// messages (the path or `configs/<kind>/<name>.toml`).
pub fn load<T: DeserializeOwned + Validate>(kind: &str, arg: &str) -> Result<(T, String)> {
    let (text, label) = if is_path(arg) {
        match preset_at(kind, arg) {
            Some(t) if !Path::new(arg).exists() => (t.to_string(), arg.to_string()),
            _ => {
                let text = std::fs::read_to_string(arg).map_err(|e| Error::user_io(Path::new(arg), e))?;
                (text, arg.to_string())
            }
        }
    } else {
        match preset_text(kind, arg) {
            Some(t) if kind.is_empty() => (t.to_string(), format!("configs/{arg}.toml")),
            Some(t) => (t.to_string(), format!("configs/{kind}/{arg}.toml")),
            None => {
                let names = preset_names(kind);
                let what = if kind.is_empty() {
                    "config".to_string()
                } else {
                    kind.trim_end_matches('s').to_string()
                };
                return Err(Error::input(format!(
                    "unknown {what} preset `{arg}` (allowed: {}, or a path to a .toml file)",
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
        let msg = crate::error::one_line(e.message());
        Error::Config { file: label.to_string(), line, message: msg }
    })?;
    cfg.validate(label)?;
    Ok(cfg)
}

/// A config table whose defaults are a preset file (configs/`KIND`/`NAME`.toml), so that the
/// constants live in the file: a table in a config overrides the preset's keys one by one
/// (`over_preset`).
pub trait Preset: DeserializeOwned {
    /// The preset's kind (its folder under configs/).
    const KIND: &'static str;
    /// The preset's name.
    const NAME: &'static str;

    /// The preset's table.
    fn table() -> toml::Table {
        let text = preset_text(Self::KIND, Self::NAME).expect("the preset is embedded");
        toml::from_str(text).expect("the embedded preset parses")
    }

    /// The preset itself.
    fn preset() -> Self {
        Self::deserialize(Self::table()).expect("the embedded preset is a valid table")
    }
}

/// Deserialize a `Preset` table: the keys given over the preset's, key by key in nested
/// tables too (for `deserialize_with`).
pub fn over_preset<'de, D: serde::Deserializer<'de>, T: Preset>(d: D) -> std::result::Result<T, D::Error> {
    use serde::Deserialize as _;
    use serde::de::Error as _;
    let given = toml::Table::deserialize(d)?;
    let mut table = T::table();
    merge(&mut table, given);
    T::deserialize(table).map_err(|e| D::Error::custom(crate::error::one_line(e.message())))
}

/// `given`'s keys over `base`'s; a table given over a table merges key by key.
fn merge(base: &mut toml::Table, given: toml::Table) {
    for (k, v) in given {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(g)) => merge(b, g),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn summarize(names: &[&str]) -> String {
    if names.len() <= 12 {
        names.join(", ")
    } else {
        format!("{}, ... ({} in all; see configs/)", names[..12].join(", "), names.len())
    }
}
