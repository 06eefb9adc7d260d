//! Checkpoints: `runs/NAME/checkpoints/step-<N>/` with the weights (`model.bpk`), Adam's state
//! (`optim.bpk`), the replay buffer with its priorities (`replay.bin`), the games in progress
//! (`games.bin`) and `meta.json` (counters, the loop's RNG state, where every env is, the
//! configs that must match, and a CRC-32C of each file). Written into a temporary folder and
//! renamed, so a crash mid-write leaves the previous checkpoint intact; the last
//! `keep_checkpoints` are kept.
//!
//! Envs are not serialised: an env is deterministic given its episode seed and actions, so a
//! resume restarts each env's current episode and replays the actions its game in progress
//! recorded. With the RNG and the replay buffer restored, a resumed run continues exactly as
//! the uninterrupted one would have (tested).

use super::{EpisodeStats, Trainer, write_file};
use burn::module::Module;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use sylva_agent::arch::{IoSpec, NetConfig};
use sylva_agent::learner::Losses;
use sylva_agent::replay::codec;
use sylva_env::error::{Error, Result};

/// Bumped when the checkpoint layout changes.
pub const VERSION: u32 = 2;

/// `meta.json` of a checkpoint: counters, the loop's state and the configs a resume must match.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Learner step at which the checkpoint was written.
    pub step: u64,
    /// Checkpoint layout version (`VERSION`); a resume refuses another.
    pub version: u32,
    /// Version of the sylva crate that wrote the checkpoint.
    pub sylva: String,
    /// Env steps taken, over all envs.
    pub env_steps: u64,
    /// Env step count at which training began (`Trainer::trained_from`).
    pub trained_from: Option<u64>,
    /// Training wall-clock seconds up to the checkpoint, earlier processes included.
    pub time_s: f64,
    /// The run's task (preset name or file); must match on resume.
    pub task: String,
    /// Number of envs; must match on resume.
    pub envs: usize,
    /// Network sizes; must match on resume.
    pub net: NetConfig,
    /// Observation and action shape; must match on resume.
    pub io: IoSpec,
    rng_seed: String,
    rng_stream: u64,
    rng_word_pos: String,
    venv_seed: u64,
    episodes: Vec<u64>,
    needs_reset: Vec<bool>,
    resetting: Vec<bool>,
    masks: Vec<Vec<bool>>,
    window: Vec<Losses>,
    episode_stats: Vec<EpisodeStats>,
    /// Which games in progress are demonstrations (`[demo]`).
    #[serde(default)]
    in_demo: Vec<bool>,
    /// CRC-32C of each file of the checkpoint.
    pub files: BTreeMap<String, u32>,
}

const FILES: [&str; 4] = ["model.bpk", "optim.bpk", "replay.bin", "games.bin"];

fn io_err(p: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(p.display().to_string(), e)
}

/// CRC-32C of a file, read in 1 MiB pieces (a replay buffer is hundreds of MB: reading it
/// whole would double the trainer's memory at every checkpoint).
fn crc_of(p: &Path) -> Result<u32> {
    use std::io::Read;
    let mut f = std::fs::File::open(p).map_err(io_err(p))?;
    let mut buf = vec![0u8; 1 << 20];
    let mut crc = 0u32;
    loop {
        let n = f.read(&mut buf).map_err(io_err(p))?;
        if n == 0 {
            return Ok(crc);
        }
        crc = crc32c::crc32c_append(crc, &buf[..n]);
    }
}

/// The checkpoint folders of a run, newest first.
pub fn list(root: &Path) -> Vec<(u64, PathBuf)> {
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(root.join("checkpoints"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("step-")?.parse::<u64>().ok().map(|n| (n, e.path()))
        })
        .collect();
    v.sort_by_key(|c| std::cmp::Reverse(c.0));
    v
}

/// Remove the partial checkpoints (`checkpoints/.tmp-step-*`) a run that was killed while
/// writing one left behind (call it holding the run's lock).
pub fn remove_partial(root: &Path) {
    for e in std::fs::read_dir(root.join("checkpoints")).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(".tmp-step-") {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// A write failure injected into `save` by the tests (the file whose write fails).
#[cfg(test)]
pub(crate) static FAIL_WRITING: std::sync::Mutex<Option<&'static str>> = std::sync::Mutex::new(None);

fn injected(name: &str) -> std::io::Result<()> {
    #[cfg(test)]
    if *FAIL_WRITING.lock().unwrap() == Some(name) {
        return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC: no space left on device
    }
    let _ = name;
    Ok(())
}

/// Write a checkpoint of `t` at its current learner step. On failure (a full disk, a lost
/// permission) the partial checkpoint is removed and the earlier ones are left as they were.
pub fn save(t: &Trainer) -> Result<PathBuf> {
    let step = t.learner.steps;
    let root = t.dir.root.join("checkpoints");
    std::fs::create_dir_all(&root).map_err(io_err(&root))?;
    let tmp = root.join(format!(".tmp-step-{step}"));
    let _staged = sylva_core::out::Staged::new(&tmp);
    let r = write_into(t, &tmp, &root, step);
    if r.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    r
}

fn write_into(t: &Trainer, tmp: &Path, root: &Path, step: u64) -> Result<PathBuf> {
    let _ = std::fs::remove_dir_all(tmp);
    std::fs::create_dir_all(tmp).map_err(io_err(tmp))?;
    let rec = |e: burn::store::RecordError| {
        Error::io(tmp.display().to_string(), std::io::Error::other(e.to_string()))
    };
    t.learner.net.clone().save_file(tmp.join("model.bpk")).map_err(rec)?;
    t.learner.optim.save(tmp.join("optim.bpk")).map_err(rec)?;
    let write_bin =
        |name: &str, f: &dyn Fn(&mut BufWriter<std::fs::File>) -> std::io::Result<()>| -> Result<()> {
            let p = tmp.join(name);
            let mut w = BufWriter::new(std::fs::File::create(&p).map_err(io_err(&p))?);
            injected(name).and_then(|_| f(&mut w)).and_then(|_| w.flush()).map_err(io_err(&p))
        };
    write_bin("replay.bin", &|w| codec::write_replay(w, &t.replay))?;
    write_bin("games.bin", &|w| codec::write_games(w, &t.sp.games))?;
    let mut files = BTreeMap::new();
    for f in FILES {
        files.insert(f.to_string(), crc_of(&tmp.join(f))?);
    }
    let (venv_seed, episodes, needs_reset) = t.sp.venv.state();
    let meta = Meta {
        step,
        version: VERSION,
        sylva: env!("CARGO_PKG_VERSION").to_string(),
        env_steps: t.env_steps,
        trained_from: t.trained_from,
        time_s: t.time_s(),
        task: t.cfg.task.clone(),
        envs: t.cfg.envs,
        net: t.cfg.net.clone(),
        io: t.io,
        rng_seed: t.rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
        rng_stream: t.rng.get_stream(),
        rng_word_pos: t.rng.get_word_pos().to_string(),
        venv_seed,
        episodes,
        needs_reset,
        resetting: t.sp.resetting.clone(),
        masks: t.sp.masks.iter().map(|m| m.to_vec()).collect(),
        window: t.window.clone(),
        episode_stats: t.episodes.clone(),
        in_demo: t.sp.in_demo.clone(),
        files,
    };
    let text = serde_json::to_string_pretty(&meta).map_err(|e| Error::input(format!("meta.json: {e}")))?;
    write_file(&tmp.join("meta.json"), &text)?;
    let dest = root.join(format!("step-{step}"));
    let _ = std::fs::remove_dir_all(&dest);
    std::fs::rename(tmp, &dest).map_err(io_err(&dest))?;
    for (_, old) in list(&t.dir.root).into_iter().skip(t.cfg.keep_checkpoints) {
        let _ = std::fs::remove_dir_all(old);
    }
    Ok(dest)
}

/// Why a checkpoint cannot be used.
enum Refused {
    /// Damaged or incomplete: the previous one may do.
    Corrupt(String),
    /// From another configuration or version: an error.
    Mismatch(String),
}

/// Read and check `meta.json` and the files' CRCs.
pub fn read_meta(dir: &Path) -> std::result::Result<Meta, String> {
    let p = dir.join("meta.json");
    let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    let meta: Meta = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    for f in FILES {
        let got = crc_of(&dir.join(f)).map_err(|e| e.to_string())?;
        if meta.files.get(f) != Some(&got) {
            return Err(format!("{}: checksum mismatch", dir.join(f).display()));
        }
    }
    Ok(meta)
}

fn load(t: &mut Trainer, dir: &Path) -> std::result::Result<u64, Refused> {
    let meta = read_meta(dir).map_err(Refused::Corrupt)?;
    let differs = |what: &str, ckpt: String, now: String| {
        Refused::Mismatch(format!("{}: checkpoint {what} is {ckpt}, the config's is {now}", dir.display()))
    };
    if meta.version != VERSION {
        return Err(differs("format version", meta.version.to_string(), VERSION.to_string()));
    }
    if meta.net != t.cfg.net {
        return Err(differs("[net]", format!("{:?}", meta.net), format!("{:?}", t.cfg.net)));
    }
    if meta.io != t.io {
        return Err(differs("observation/action spec", format!("{:?}", meta.io), format!("{:?}", t.io)));
    }
    if meta.envs != t.cfg.envs || meta.task != t.cfg.task {
        return Err(differs(
            "task/envs",
            format!("{} × {}", meta.task, meta.envs),
            format!("{} × {}", t.cfg.task, t.cfg.envs),
        ));
    }
    let corrupt = |what: &str, e: String| Refused::Corrupt(format!("{}: {e}", dir.join(what).display()));
    let net = t
        .learner
        .net
        .clone()
        .try_load_file(dir.join("model.bpk"))
        .map_err(|e| corrupt("model.bpk", e.to_string()))?;
    let optim = std::mem::replace(&mut t.learner.optim, burn::optim::AdamConfig::new().init());
    let optim = optim.load(dir.join("optim.bpk")).map_err(|e| corrupt("optim.bpk", e.to_string()))?;
    let open = |name: &str| -> std::result::Result<BufReader<std::fs::File>, Refused> {
        std::fs::File::open(dir.join(name)).map(BufReader::new).map_err(|e| corrupt(name, e.to_string()))
    };
    let replay =
        codec::read_replay(&mut open("replay.bin")?).map_err(|e| corrupt("replay.bin", e.to_string()))?;
    let games =
        codec::read_games(&mut open("games.bin")?).map_err(|e| corrupt("games.bin", e.to_string()))?;
    let seed_bytes: Vec<u8> = (0..meta.rng_seed.len() / 2)
        .filter_map(|i| u8::from_str_radix(&meta.rng_seed[2 * i..2 * i + 2], 16).ok())
        .collect();
    let seed: [u8; 32] = seed_bytes.try_into().map_err(|_| corrupt("meta.json", "bad rng_seed".into()))?;
    let word_pos: u128 =
        meta.rng_word_pos.parse().map_err(|_| corrupt("meta.json", "bad rng_word_pos".into()))?;
    let n = t.cfg.envs;
    if games.len() != n
        || meta.masks.len() != n
        || meta.resetting.len() != n
        || meta.masks.iter().any(|m| m.len() != sylva_env::rl::N_ACTIONS)
    {
        return Err(corrupt("games.bin", format!("{} games for {n} envs", games.len())));
    }
    let in_demo = if meta.in_demo.len() == n { meta.in_demo.clone() } else { vec![false; n] };
    // Everything read: now change the trainer. A game in progress whose chooser holds a plan (a
    // demonstration, or a self-play game with a recovery) is replayed through that chooser, so
    // that its plan is restored with the env.
    t.sp.in_demo = in_demo;
    let chooser: Vec<bool> = (0..n).map(|i| t.sp.replays_through_chooser(i)).collect();
    let actions: Vec<Vec<usize>> = games
        .iter()
        .zip(&chooser)
        .map(|(g, &c)| if c { Vec::new() } else { g.actions.iter().map(|&a| a as usize).collect() })
        .collect();
    let infos =
        t.sp.venv
            .restore(meta.venv_seed, &meta.episodes, &meta.needs_reset, &actions)
            .map_err(|e| corrupt("meta.json", e.to_string()))?;
    for (i, g) in games.iter().enumerate() {
        t.sp.rescue_for(i);
        if chooser[i] {
            t.sp.replay_game(i, infos[i].discovered, &g.actions)
                .map_err(|e| corrupt("games.bin", e.to_string()))?;
        }
    }
    t.sp.games = games;
    t.sp.resetting = meta.resetting;
    t.sp.masks = meta.masks.iter().map(|m| std::array::from_fn(|a| m[a])).collect();
    t.learner.net = net;
    t.learner.optim = optim;
    t.learner.steps = meta.step;
    t.replay = replay;
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::from_seed(seed);
    rng.set_stream(meta.rng_stream);
    rng.set_word_pos(word_pos);
    t.rng = rng;
    t.env_steps = meta.env_steps;
    t.trained_from = meta.trained_from;
    t.window = meta.window;
    t.episodes = meta.episode_stats;
    t.time_before = meta.time_s;
    Ok(meta.step)
}

/// Load the newest valid checkpoint into `t`; a damaged one is skipped with `warn` (the
/// previous one is tried), one from another configuration is an error. metrics.csv loses the
/// rows logged after the checkpoint.
pub fn load_newest(t: &mut Trainer, mut warn: impl FnMut(&str)) -> Result<u64> {
    let all = list(&t.dir.root);
    if all.is_empty() {
        return Err(Error::input(format!(
            "--resume: no checkpoint in {} (start the run without --resume)",
            t.dir.root.join("checkpoints").display()
        )));
    }
    for (_, dir) in &all {
        match load(t, dir) {
            Ok(step) => {
                truncate_metrics(&t.dir.metrics(), step)?;
                return Ok(step);
            }
            Err(Refused::Mismatch(m)) => return Err(Error::input(m)),
            Err(Refused::Corrupt(m)) => warn(&format!("warning: skipping damaged checkpoint ({m})")),
        }
    }
    Err(Error::input(format!(
        "--resume: no valid checkpoint in {}",
        t.dir.root.join("checkpoints").display()
    )))
}

/// Keep the header and the rows up to `step`.
fn truncate_metrics(p: &Path, step: u64) -> Result<()> {
    let text = std::fs::read_to_string(p).map_err(io_err(p))?;
    let kept: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, l)| {
            *i == 0 || l.split(',').next().and_then(|s| s.parse::<u64>().ok()).is_some_and(|s| s <= step)
        })
        .map(|(_, l)| l)
        .collect();
    write_file(p, &(kept.join("\n") + "\n"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;

    #[test]
    fn a_failed_write_removes_the_partial_checkpoint_and_keeps_the_earlier_ones() {
        let out = std::env::temp_dir().join(format!("sylva-ckpt-fail-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let (smoke, _) = crate::load_config("smoke").unwrap();
        let cfg = crate::TrainConfig { learner_steps: 20, checkpoint_every: 10, ..smoke };
        {
            let mut t = Trainer::new(&cfg, &out).unwrap();
            t.run(&AtomicBool::new(false), |_, _, _| {}).unwrap();
            let before: Vec<u64> = list(&out).iter().map(|c| c.0).collect();
            assert_eq!((before.len(), before[0]), (2, 20));
            // The disk fills while the next checkpoint is written.
            t.learner.steps = 21;
            *FAIL_WRITING.lock().unwrap() = Some("replay.bin");
            let e = save(&t).err().unwrap();
            *FAIL_WRITING.lock().unwrap() = None;
            let msg = e.to_string();
            assert!(!e.is_input() && msg.contains("replay.bin") && msg.contains("No space left"), "{msg}");
            assert_eq!(msg.lines().count(), 1);
            assert!(!out.join("checkpoints/.tmp-step-21").exists());
            assert_eq!(list(&out).iter().map(|c| c.0).collect::<Vec<_>>(), before);
            assert!(read_meta(&out.join("checkpoints/step-20")).is_ok());
        }
        // A partial checkpoint left by a killed process is removed by the next trainer.
        std::fs::create_dir_all(out.join("checkpoints/.tmp-step-25")).unwrap();
        let more = crate::TrainConfig { learner_steps: 30, ..cfg };
        let mut said = None;
        crate::resume(&more, &out, |n| said = Some(n), |w| panic!("{w}"), |_, _, _| {}).unwrap();
        assert_eq!(said, Some(20));
        assert!(!out.join("checkpoints/.tmp-step-25").exists());
        assert_eq!(list(&out)[0].0, 30);
        let _ = std::fs::remove_dir_all(&out);
    }
}
