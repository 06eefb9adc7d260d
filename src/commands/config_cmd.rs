//! `sylva config KIND [NAME]`: a config as the program reads it, every default filled in (the
//! presets state only what they change), or the presets of a kind.

use serde::Serialize;
use serde::de::DeserializeOwned;
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result};

/// Print config `name` of `kind` (one of `cli::CONFIG_KINDS`) as TOML, or list the presets.
pub(super) fn show(kind: &str, name: Option<&str>) -> Result<()> {
    // Presets of the study and NBV kinds lie directly in configs/, named after their kind.
    let (dir, prefix) = match kind {
        "world" => ("worlds", ""),
        "lidar" => ("lidars", ""),
        "task" => ("tasks", ""),
        "train" => ("train", ""),
        "planner" => ("planners", ""),
        "assess" => ("assess", ""),
        k => ("", k),
    };
    let Some(name) = name else {
        for n in config::preset_names(dir).into_iter().filter(|n| n.starts_with(prefix)) {
            println!("{n}");
        }
        return Ok(());
    };
    let text = match kind {
        "world" => render::<sylva_env::world::WorldConfig>(dir, name)?,
        "lidar" => render::<sylva_env::sensor::LidarConfig>(dir, name)?,
        "task" => render::<sylva_env::rl::TaskConfig>(dir, name)?,
        "train" => render::<sylva_train::TrainConfig>(dir, name)?,
        "assess" => render::<sylva_assess::preset::AssessPreset>(dir, name)?,
        // Each planner's table has its own keys: the preset's name says which.
        "planner" => match name.trim_end_matches(".toml").rsplit('/').next().unwrap_or(name) {
            "rh-nbv" => render::<sylva_env::goal::RhNbvConfig>(dir, name)?,
            "nbt" => render::<sylva_env::goal::NbtConfig>(dir, name)?,
            _ => return Err(Error::input(format!("unknown planner `{name}`: allowed rh-nbv, nbt"))),
        },
        "eval-nbv" => render::<sylva_eval::nbv::EvalNbvConfig>(dir, name)?,
        "study-metrics" => render::<sylva_eval::study_metrics::StudyMetricsConfig>(dir, name)?,
        "study-viewpoints" => render::<sylva_eval::study_viewpoints::StudyViewpointsConfig>(dir, name)?,
        k => return Err(Error::input(format!("unknown config kind `{k}`"))),
    };
    print!("{text}");
    Ok(())
}

fn render<T: DeserializeOwned + Validate + Serialize>(dir: &str, name: &str) -> Result<String> {
    let (cfg, label) = config::load::<T>(dir, name)?;
    let body = toml::to_string(&cfg).map_err(|e| Error::input(format!("{label}: {e}")))?;
    Ok(format!("# {label}, every key (defaults filled in)\n{body}"))
}
