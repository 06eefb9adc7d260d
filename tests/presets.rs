//! Every preset under configs/ parses, validates and states only what it changes: each default
//! lives in one place, the `Default` impl or `serde(default)` function of its config struct.

use serde::Serialize;
use serde::de::DeserializeOwned;
use sylva_env::config::{self, PRESETS, Validate};

/// Keys of `text` (dotted paths into nested tables) whose removal leaves the parsed config
/// unchanged: values the preset restates from the struct's defaults.
fn restated<T: DeserializeOwned + Serialize + Validate>(label: &str, text: &str) -> Vec<String> {
    let full =
        serde_json::to_value(config::parse::<T>(text, label).unwrap_or_else(|e| panic!("{e}"))).unwrap();
    let table: toml::Table = toml::from_str(text).unwrap();
    let mut paths = Vec::new();
    key_paths(&table, &mut Vec::new(), &mut paths);
    paths
        .into_iter()
        .filter(|path| {
            let mut t = table.clone();
            remove(&mut t, path);
            let Ok(text) = toml::to_string(&t) else { return false };
            config::parse::<T>(&text, label).is_ok_and(|c| serde_json::to_value(c).unwrap() == full)
        })
        .map(|p| p.join("."))
        .collect()
}

fn key_paths(t: &toml::Table, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    for (k, v) in t {
        prefix.push(k.clone());
        match v {
            toml::Value::Table(sub) => key_paths(sub, prefix, out),
            _ => out.push(prefix.clone()),
        }
        prefix.pop();
    }
}

fn remove(t: &mut toml::Table, path: &[String]) {
    if path.len() == 1 {
        t.remove(&path[0]);
    } else if let Some(toml::Value::Table(sub)) = t.get_mut(&path[0]) {
        remove(sub, &path[1..]);
    }
}

fn check<T: DeserializeOwned + Serialize + Validate>(key: &str, text: &str, bad: &mut Vec<String>) {
    let label = format!("configs/{key}.toml");
    // What `sylva config` prints (every key) is itself a config that reads back the same.
    let cfg = config::parse::<T>(text, &label).unwrap();
    let full = toml::to_string(&cfg).unwrap();
    let back = config::parse::<T>(&full, &label).unwrap_or_else(|e| panic!("{label} printed in full: {e}"));
    assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&cfg).unwrap(), "{label}");
    for k in restated::<T>(&label, text) {
        bad.push(format!("{label}: `{k}` restates its default"));
    }
}

/// A preset that is its struct's `Default`: parses, validates, equals the default and prints
/// back to itself.
fn defaults<T: DeserializeOwned + Serialize + Validate + Default + PartialEq + std::fmt::Debug>(
    key: &str,
    text: &str,
) {
    let cfg = sylva_env::config::parse::<T>(text, key).unwrap();
    assert_eq!(cfg, T::default(), "{key}");
    let back: T = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg, "{key} prints back");
}

#[test]
fn presets_state_only_what_they_change() {
    let mut bad = Vec::new();
    let mut seen = 0;
    for (key, text) in PRESETS {
        let kind = key.split_once('/').map_or("", |(k, _)| k);
        match (kind, *key) {
            ("worlds", _) => check::<sylva_env::world::WorldConfig>(key, text, &mut bad),
            ("lidars", _) => check::<sylva_env::sensor::LidarConfig>(key, text, &mut bad),
            ("tasks", _) => check::<sylva_env::rl::TaskConfig>(key, text, &mut bad),
            ("train", _) => check::<sylva_train::TrainConfig>(key, text, &mut bad),
            ("assess", _) => check::<sylva_assess::preset::AssessPreset>(key, text, &mut bad),
            ("reference", _) => check::<sylva_eval::reference::Thesis>(key, text, &mut bad),
            ("", k) if k.starts_with("eval-nbv") => {
                check::<sylva_eval::nbv::EvalNbvConfig>(key, text, &mut bad)
            }
            ("", k) if k.starts_with("study-metrics") => {
                check::<sylva_eval::study_metrics::StudyMetricsConfig>(key, text, &mut bad)
            }
            ("", k) if k.starts_with("study-viewpoints") => {
                check::<sylva_eval::study_viewpoints::StudyViewpointsConfig>(key, text, &mut bad)
            }
            // The planners' presets are their tables' defaults: every key, each one valid.
            ("planners", "planners/rh-nbv") => defaults::<sylva_env::goal::RhNbvConfig>(key, text),
            ("planners", "planners/nbt") => defaults::<sylva_env::goal::NbtConfig>(key, text),
            _ => panic!("preset {key} has no config type in this test"),
        }
        seen += 1;
    }
    assert!(seen >= 60, "only {seen} presets embedded");
    assert!(bad.is_empty(), "{} restated defaults:\n{}", bad.len(), bad.join("\n"));
}

#[test]
fn a_planner_table_given_in_a_config_overrides_its_preset_key_by_key_in_nested_tables() {
    use sylva_env::goal::{Aggregate, NbtConfig};
    let parse = |extra: &str| {
        let text = format!("task = \"quality\"\ndims = 3\nlidar = \"os1-16\"\nmax_steps = 200\n{extra}");
        config::parse::<sylva_env::rl::TaskConfig>(&text, "t.toml").map(|c| c.policy.nbt)
    };
    let preset = NbtConfig::default();
    let given = parse("[policy.nbt]\nstep = 3.0\n[policy.nbt.aggregate]\nnobs = \"sum\"\n").unwrap();
    assert_eq!(given.step, 3.0);
    assert_eq!(given.aggregate.nobs, Aggregate::Sum);
    // Every other key, nested ones included, keeps the preset's value.
    let mut want = preset.clone();
    (want.step, want.aggregate.nobs) = (3.0, Aggregate::Sum);
    assert_eq!(given, want);
    let e = parse("[policy.nbt.aggregate]\nnbos = \"sum\"\n").unwrap_err().to_string();
    assert!(e.contains("t.toml") && e.contains("unknown field `nbos`") && !e.contains('\n'), "{e}");
}
