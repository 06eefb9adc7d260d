//! Every seed the envs, the evaluations and training derive from another, one named stream per
//! use (docs/environment.md draws the tree). A derivation mixes its parent seed with a salt
//! of its own through SplitMix64's finalizer, so streams of different uses never coincide; the
//! salts are part of the outputs (changing one changes every episode) and stay as they are.

/// SplitMix64's finalizer (Steele, Lea & Flood 2014): a bijection on u64 whose outputs of
/// nearby inputs look independent.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Salt of the asset an episode's world is drawn from.
const WORLD_ASSET: u64 = 0xA55E7;
/// Salt of an episode's placement seeds.
const PLACEMENT: u64 = 0x5EED;
/// Salt of an episode's simulation (lidar noise, localization noise).
const SIMULATION: u64 = 0x51A;
/// Salt of the agent that plays an evaluation episode.
const EVAL_AGENT: u64 = 0x9071C7;
/// Salt of a distributed self-play actor's run seed.
const ACTOR: u64 = 0xAC7_0000;
/// Salt of a stalled self-play game's recovery.
const RECOVERY: u64 = 0x005E_5C0E;
/// Salt of a training run's demonstrators.
const DEMONSTRATOR: u64 = 0xDE30;
/// Salt of a step agent's goal policy (from the step agent's seed).
const GOAL_POLICY: u64 = 0x60A1;
/// Salt of a recovery's escalation step agent (from the recovery's seed).
const ESCALATION: u64 = 0xE5C;
/// Offset of a tree model's growth seeds.
const TREE_MODEL: u64 = 0x7EE5_0000;

/// The seed of the degradations of the metric study's cuboids (`study metrics`).
pub const DEGRADATION: u64 = 0x5EED;
/// The seed of the evaluations' bootstrap resampling (SPEC §11).
pub const BOOTSTRAP: u64 = 0xB007_5712;

/// The episode `episode` of env `index` of a vector env reset with `seed` (Python:
/// `sylva.derive_seed`).
pub fn vec_env(seed: u64, index: usize, episode: u64) -> u64 {
    mix(mix(seed ^ mix(index as u64)) ^ episode)
}

/// The seed of an env's next episode when its reset is given none: from the last episode's
/// seed and the count of episodes so far.
pub fn next_episode(last: u64, episodes: u64) -> u64 {
    mix(last ^ mix(episodes))
}

/// The draw of an episode's world asset (taken modulo the task's asset count).
pub fn world_asset(episode: u64) -> u64 {
    mix(episode ^ WORLD_ASSET)
}

/// The `k`-th placement seed an episode tries (a placement that fails takes the next).
pub fn placement(episode: u64, k: u64) -> u64 {
    mix(episode ^ PLACEMENT ^ mix(k))
}

/// The seed of an episode's simulation (sensor and localization noise).
pub fn simulation(episode: u64) -> u64 {
    mix(episode ^ SIMULATION)
}

/// The env seed of episode `e` of evaluation seed `s` (`--seeds`): `s` itself for the first.
pub fn eval_episode(s: u64, e: usize) -> u64 {
    if e == 0 { s } else { vec_env(s, 0, e as u64) }
}

/// The seed of the random choices of the agent that plays the evaluation episode of env seed
/// `env_seed` (the Python agents follow it too).
pub fn eval_agent(env_seed: u64) -> u64 {
    env_seed ^ EVAL_AGENT
}

/// An agent's seed for the episode of env seed `env_seed` when its user gave `user`
/// (Python's `sylva.agent(…, seed=user)`).
pub fn user_agent(user: u64, env_seed: u64) -> u64 {
    vec_env(user, 0, env_seed)
}

/// The run seed of distributed self-play actor `index` of a run seeded `seed` (its envs'
/// episodes, its search noise).
pub fn actor(seed: u64, index: usize) -> u64 {
    vec_env(seed ^ ACTOR, index, 0)
}

/// The seed of the recovery of env `i`'s episode `episode` in self-play (a function of where
/// the env is, so that a resumed run draws the same).
pub fn recovery(vec_env_seed: u64, i: usize, episode: u64) -> u64 {
    vec_env(vec_env_seed, i, episode) ^ RECOVERY
}

/// The seed of demonstrator `i` of a training run seeded `seed`.
pub fn demonstrator(seed: u64, i: usize) -> u64 {
    vec_env(seed ^ DEMONSTRATOR, i, 0)
}

/// The seed of the goal policy inside a step agent seeded `step_agent`.
pub fn goal_policy(step_agent: u64) -> u64 {
    step_agent ^ GOAL_POLICY
}

/// The seed of the escalation step agent of a recovery seeded `recovery` (its first fallback
/// takes `recovery` itself).
pub fn escalation(recovery: u64) -> u64 {
    recovery ^ ESCALATION
}

/// Salt of the axis of a run's misaligned map frame (`robot.frame_error_deg`).
const FRAME_ERROR: u64 = 0xF7A3_E000;

/// The seed of the misaligned map frame's axis of a run seeded `seed`.
pub fn frame_error(seed: u64) -> u64 {
    seed ^ FRAME_ERROR
}

/// Offset of the bush models' indices among the tree-growth seeds (`tree_model`): far above
/// any tree model index.
pub const BUSH_MODELS: u64 = 1 << 20;

/// The growth seed of tree model `model` (the random choices of its trunk and branches).
pub fn tree_model(model: u64) -> u64 {
    TREE_MODEL + model
}

/// The simulation seed of an NBV-XP run: the same for every policy of a (world, noise, run),
/// from the experiment's base seed, the world's spatial distribution, its asset index, the
/// noise level and the run.
pub fn nbv_run(base: u64, distribution: u64, asset: usize, noise: usize, run: usize) -> u64 {
    base ^ (distribution << 32) ^ ((asset as u64) << 24) ^ ((noise as u64) << 16) ^ run as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_keep_their_values() {
        // The derivations are part of every output: these values must never change.
        assert_eq!(mix(0), 0xE220_A839_7B1D_CDAF);
        assert_eq!(eval_episode(7, 0), 7);
        assert_eq!(eval_episode(7, 1), vec_env(7, 0, 1));
        assert_eq!(eval_agent(1), 1 ^ 0x9071C7);
        assert_eq!(nbv_run(0, 2, 1, 1, 3), (2 << 32) | (1 << 24) | (1 << 16) | 3);
        let all = [
            vec_env(1, 0, 0),
            next_episode(1, 0),
            world_asset(1),
            placement(1, 0),
            simulation(1),
            actor(1, 0),
            recovery(1, 0, 0),
            demonstrator(1, 0),
        ];
        for (i, a) in all.iter().enumerate() {
            assert!(!all[..i].contains(a), "stream {i} repeats another");
        }
    }
}
