//! Exported policies (`sylva export`): an inference-only folder — `model.bpk` (weights) and
//! `policy.json` (format version, network config, observation/action spec, search settings,
//! the task and its config, provenance) — and the player that runs one in an env (`muzero:PATH`
//! in `sylva eval`): frame stacking, a noise-free search, the most valuable action.

use crate::arch::{IoSpec, NetConfig};
#[cfg(feature = "burn")]
use crate::dense::SearchModel;
#[cfg(feature = "burn")]
use crate::learner::BurnEncoder;
use crate::mcts::{Search, SearchConfig, SearchResult};
use crate::model::{Inference, Model};
#[cfg(feature = "burn")]
use crate::net::MuZeroNet;
use crate::replay::Game;
#[cfg(feature = "burn")]
use burn::module::Module;
#[cfg(feature = "burn")]
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use sylva_core::Validate;
use sylva_core::error::{Error, Result};

/// Bumped when the folder layout changes.
pub const FORMAT_VERSION: u32 = 1;

/// Where a policy came from.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Provenance {
    /// Short git commit of the sylva build that exported the policy ("unknown" outside git).
    pub commit: String,
    /// The run the checkpoint came from: its folder's name (not where it was on the machine
    /// that trained it).
    pub run: String,
    /// The run's training config (its config.toml), when recorded.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub config: String,
    /// Learner (gradient) steps of the exported checkpoint.
    pub learner_steps: u64,
    /// Env steps, over all envs, taken up to that checkpoint.
    pub env_steps: u64,
    /// Training wall-clock seconds up to that checkpoint, resumed processes summed.
    pub training_time_s: f64,
    /// Means over the training episodes of the run's last logged rows.
    pub train_episodes: serde_json::Value,
    /// Evaluation numbers, when measured (e.g. by the shipped policies' evaluation).
    #[serde(default)]
    pub eval: serde_json::Value,
}

/// `policy.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Always `sylva-policy`.
    pub format: String,
    /// Folder layout version, `FORMAT_VERSION`.
    pub version: u32,
    /// The training run's task (preset name or file).
    pub task: String,
    /// The resolved task config (TOML text), so the policy runs where it was trained.
    pub task_config: String,
    /// Network sizes, to rebuild the network before loading `model.bpk`.
    pub net: NetConfig,
    /// Observation and action shape the network was trained on.
    pub io: IoSpec,
    /// The training run's search settings, which the player uses.
    pub search: SearchConfig,
    /// Where the policy came from.
    pub provenance: Provenance,
    /// The networks' ONNX files in the folder, when exported (`crate::onnx`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub onnx: Option<crate::onnx::OnnxSpec>,
}

impl PolicySpec {
    /// Read `dir/policy.json`; errors when the folder or file is missing, does not parse, or has
    /// another format or version.
    pub fn read(dir: &Path) -> Result<PolicySpec> {
        let p = dir.join("policy.json");
        if !dir.is_dir() {
            return Err(Error::input(format!("policy folder {} does not exist", dir.display())));
        }
        let text = std::fs::read_to_string(&p).map_err(|e| Error::user_io(&p, e))?;
        let spec: PolicySpec =
            serde_json::from_str(&text).map_err(|e| Error::input(format!("{}: {e}", p.display())))?;
        let shown = p.display().to_string();
        spec.net.validate(&shown)?;
        spec.search.validate(&shown)?;
        for (key, v, lo, hi) in [
            ("io.channels", spec.io.channels, 1, 64),
            ("io.height", spec.io.height, 1, 4096),
            ("io.width", spec.io.width, 1, 4096),
            ("io.actions", spec.io.actions, 2, 32),
        ] {
            sylva_core::check_range(&shown, key, v, lo, hi)?;
        }
        if spec.format != "sylva-policy" || spec.version != FORMAT_VERSION {
            return Err(Error::input(format!(
                "{}: format `{}` v{}, this sylva reads `sylva-policy` v{FORMAT_VERSION}",
                p.display(),
                spec.format,
                spec.version
            )));
        }
        Ok(spec)
    }
}

#[cfg(feature = "burn")]
/// The network of policy folder `dir` (whose `policy.json` is `spec`) with its weights.
pub fn load_net(dir: &Path, spec: &PolicySpec, device: &Device) -> Result<MuZeroNet> {
    let p = dir.join("model.bpk");
    // The declared network must fit the weights file before it is built (4 bytes a weight).
    let bytes = std::fs::metadata(&p).map_err(|e| Error::user_io(&p, e))?.len();
    let params = spec.net.parameters(&spec.io);
    if params.saturating_mul(4) > bytes {
        return Err(Error::input(format!(
            "{}: policy.json declares a network of {params} weights, more than the {bytes} bytes of {} hold",
            dir.join("policy.json").display(),
            p.display()
        )));
    }
    let net = MuZeroNet::new(&spec.net, &spec.io, device, &mut ChaCha8Rng::seed_from_u64(0))?;
    net.try_load_file(&p).map_err(|e| {
        Error::input(format!("{}: the weights do not fit the network of policy.json ({e})", p.display()))
    })
}

#[cfg(feature = "burn")]
/// Add the ONNX files of its networks to policy folder `dir` (`sylva export --onnx`) and
/// record them in its `policy.json`.
pub fn add_onnx(dir: &Path) -> Result<PolicySpec> {
    let mut spec = PolicySpec::read(dir)?;
    write_onnx(dir, &mut spec)?;
    write_spec(dir, &spec)?;
    Ok(spec)
}

#[cfg(feature = "burn")]
/// Export the ONNX files of the network in `dir` (its `model.bpk`, as `spec` declares it)
/// into `dir`, and record them in `spec`.
pub fn write_onnx(dir: &Path, spec: &mut PolicySpec) -> Result<()> {
    let net = load_net(dir, spec, &Device::flex())?;
    spec.onnx = Some(crate::onnx::export(&net, &spec.net, &spec.io, dir)?);
    Ok(())
}

/// Write `spec` as `dir/policy.json`.
pub fn write_spec(dir: &Path, spec: &PolicySpec) -> Result<()> {
    let json = serde_json::to_string_pretty(spec).map_err(|e| Error::input(format!("policy.json: {e}")))?;
    sylva_core::out::write_atomic(&dir.join("policy.json"), |w| std::io::Write::write_all(w, json.as_bytes()))
}

/// The networks a player runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// burn (flex) on `model.bpk`: the networks as training runs them.
    #[cfg(feature = "burn")]
    Burn,
    /// The burn-free runtime on the ONNX files' weights (`onnx::load`): what a robot's build
    /// without the `burn` feature runs.
    Native,
}

impl Backend {
    /// The backend of a build: burn where it is built in.
    #[cfg(feature = "burn")]
    pub const DEFAULT: Backend = Backend::Burn;
    /// The backend of a build: burn where it is built in.
    #[cfg(not(feature = "burn"))]
    pub const DEFAULT: Backend = Backend::Native;

    /// Its name: `burn` or `native`.
    pub fn name(self) -> &'static str {
        match self {
            #[cfg(feature = "burn")]
            Backend::Burn => "burn",
            Backend::Native => "native",
        }
    }

    /// `burn` or `native`; `what` names the option in the error.
    pub fn parse(s: &str, what: &str) -> Result<Backend> {
        match s {
            #[cfg(feature = "burn")]
            "burn" => Ok(Backend::Burn),
            "native" => Ok(Backend::Native),
            _ => Err(Error::input(format!(
                "{what}: unknown backend `{s}` (allowed: {})",
                if cfg!(feature = "burn") { "burn, native" } else { "native (this build has no burn)" }
            ))),
        }
    }
}

/// A loaded policy playing one env at a time.
pub struct Player {
    /// The policy's `policy.json`, with the search budget as overridden at load.
    pub spec: PolicySpec,
    model: Box<dyn Model + Send>,
    search: Search,
    game: Game,
    stacked: Vec<f32>,
    rng: ChaCha8Rng,
}

impl Player {
    /// Load `dir` on the build's default backend; `sims` overrides the search budget.
    pub fn load(dir: &Path, sims: Option<usize>) -> Result<Player> {
        Player::open(dir, sims, Backend::DEFAULT)
    }

    /// Load `dir` on `backend`; `sims` overrides the search budget.
    pub fn open(dir: &Path, sims: Option<usize>, backend: Backend) -> Result<Player> {
        let spec = PolicySpec::read(dir)?;
        let model: Box<dyn Model + Send> = match backend {
            #[cfg(feature = "burn")]
            Backend::Burn => {
                let device = Device::flex();
                let net = load_net(dir, &spec, &device)?;
                let heads = net.heads(&spec.net, spec.io.actions);
                let io = spec.io;
                let shape = [spec.net.input_planes(&io), io.height, io.width];
                Box::new(SearchModel { encoder: BurnEncoder { net, device, shape }, heads })
            }
            Backend::Native => Box::new(crate::onnx::load(dir, &spec)?),
        };
        Ok(Player::with_model(spec, model, sims))
    }

    /// A player of policy `spec` on networks `model` (one that computes the spec's network:
    /// an onnxruntime session, say); `sims` overrides the search budget.
    pub fn with_model(mut spec: PolicySpec, model: Box<dyn Model + Send>, sims: Option<usize>) -> Player {
        crate::fp::flush_denormals();
        if let Some(s) = sims {
            spec.search.simulations = s;
        }
        let io = spec.io;
        let planes = spec.net.input_planes(&io);
        let search = Search::new(spec.search.clone(), 1, spec.net.latent, io.actions);
        Player {
            game: Game::new(io.channels * io.height * io.width, io.actions),
            stacked: vec![0.0; planes * io.height * io.width],
            rng: ChaCha8Rng::seed_from_u64(0),
            model,
            search,
            spec,
        }
    }

    /// A new episode from its first observation.
    pub fn reset(&mut self, obs: &[f32]) -> Result<()> {
        let io = self.spec.io;
        if obs.len() != io.channels * io.height * io.width {
            return Err(Error::input(format!(
                "the env's observations have {} values, the policy's {} ({} × {} × {})",
                obs.len(),
                io.channels * io.height * io.width,
                io.channels,
                io.height,
                io.width
            )));
        }
        self.game = Game::new(obs.len(), io.actions);
        self.game.push_frame(obs);
        Ok(())
    }

    /// The action for the current observation (searched without noise, the final action as
    /// the search picks it at temperature 0); then call `observe` with the next observation.
    pub fn act(&mut self, mask: &[bool]) -> usize {
        let r = self.decide(mask);
        self.game.push_step(mask, &r.policy, r.value[0], r.action[0], 0.0);
        r.action[0]
    }

    /// The search of `act` on the current observation, recording nothing: its action, root
    /// policy and values (then `act`, `follow` or `observe` go on as without it).
    pub fn decide(&mut self, mask: &[bool]) -> SearchResult {
        self.stacked_input();
        self.search.run(&mut self.model, &self.stacked, mask, false, 0.0, &mut self.rng)
    }

    /// The network input of the current step (the stacked frames and action planes that
    /// `decide` searches from).
    pub fn stacked_input(&mut self) -> &[f32] {
        let t = self.game.frames_len() - 1;
        self.game.stacked(t, self.spec.net.frames, &mut self.stacked);
        &self.stacked
    }

    /// h then f on the current step's input (the root of `decide`'s search): latent, policy
    /// logits, value.
    pub fn initial(&mut self) -> Inference {
        self.stacked_input();
        let mut out = Inference::default();
        self.model.initial(&self.stacked, 1, &mut out);
        out
    }

    /// g then f on latents `hidden` (one row per action of `actions`).
    pub fn recurrent(&mut self, hidden: &[f32], actions: &[u8]) -> Inference {
        let mut out = Inference::default();
        self.model.recurrent(hidden, actions, &mut out);
        out
    }

    /// Record an action chosen by another policy (a recovery behaviour) in place of `act`, so
    /// that the stacked frames and actions stay those of the episode; then call `observe`.
    pub fn follow(&mut self, mask: &[bool], action: usize) {
        let mut policy = vec![0.0; self.spec.io.actions];
        policy[action] = 1.0;
        self.game.push_step(mask, &policy, 0.0, action, 0.0);
    }

    /// Record the observation that followed the last `act` or `follow`.
    pub fn observe(&mut self, obs: &[f32]) {
        self.game.push_frame(obs);
    }
}
