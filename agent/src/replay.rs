//! Self-play games, their training targets (n-step values, unrolled rewards and policies) and
//! a bounded prioritized replay buffer (Schaul et al. 2016, as MuZero uses it: priority
//! |ν − z|^α, importance weights (N·P)^−β normalised by their max).

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// One episode as self-play recorded it. Observations are quantised to u8 (values in [0, 1],
/// steps of 1/255) to keep the buffer small: a 3 × 60 × 60 frame is 10.8 kB.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Game {
    /// Values per observation.
    pub frame_len: usize,
    /// Number of discrete actions A (width of a policy row and of a mask).
    pub actions_n: usize,
    /// `frames[t]` for t = 0..len (the observation before action t).
    pub frames: Vec<u8>,
    /// Action taken at each step.
    pub actions: Vec<u8>,
    /// Reward received for each step's action.
    pub rewards: Vec<f32>,
    /// Search policy targets, len × actions_n.
    pub policies: Vec<f32>,
    /// Search root values.
    pub root_values: Vec<f32>,
    /// Action masks per step (bit a = action a allowed).
    pub masks: Vec<u32>,
    /// Ended by `terminated` (absorbing, values 0 beyond) rather than truncated.
    pub terminated: bool,
    /// Priority of each position.
    pub priorities: Vec<f32>,
}

impl Game {
    /// An empty game for observations of `frame_len` values and `actions_n` actions.
    pub fn new(frame_len: usize, actions_n: usize) -> Self {
        Game { frame_len, actions_n, ..Default::default() }
    }

    /// Steps (actions) recorded: the game's positions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether no step is recorded yet.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Record observation t (before action t; after the last action, optionally the final one).
    pub fn push_frame(&mut self, obs: &[f32]) {
        debug_assert_eq!(obs.len(), self.frame_len);
        self.frames.extend(obs.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
    }

    /// Frames recorded.
    pub fn frames_len(&self) -> usize {
        self.frames.len() / self.frame_len.max(1)
    }

    /// Record step t after its frame: the search's outputs, the action and the reward.
    pub fn push_step(&mut self, mask: &[bool], policy: &[f32], root_value: f32, action: usize, reward: f32) {
        debug_assert!(self.frames_len() > self.len(), "push_frame before push_step");
        self.masks.push(mask.iter().enumerate().fold(0u32, |m, (a, &ok)| m | ((ok as u32) << a)));
        self.policies.extend_from_slice(policy);
        self.root_values.push(root_value);
        self.actions.push(action as u8);
        self.rewards.push(reward);
    }

    /// `push_frame` then `push_step`.
    pub fn push(
        &mut self,
        obs: &[f32],
        mask: &[bool],
        policy: &[f32],
        root_value: f32,
        action: usize,
        reward: f32,
    ) {
        self.push_frame(obs);
        self.push_step(mask, policy, root_value, action, reward);
    }

    /// Observation t as f32 into `out`.
    pub fn frame(&self, t: usize, out: &mut [f32]) {
        let f = &self.frames[t * self.frame_len..(t + 1) * self.frame_len];
        out.iter_mut().zip(f).for_each(|(o, &v)| *o = v as f32 / 255.0);
    }

    /// Step t's action mask, `actions_n` long (true = allowed).
    pub fn mask(&self, t: usize) -> Vec<bool> {
        (0..self.actions_n).map(|a| self.masks[t] >> a & 1 == 1).collect()
    }

    /// The network input at position t: for each of the last `frames` slots (oldest first) the
    /// observation's channels then one plane holding (a + 1)/A of the action that led to it
    /// (0 for the episode's first frame); slots before the episode start are zeros.
    pub fn stacked(&self, t: usize, frames: usize, out: &mut [f32]) {
        let plane = self.frame_len;
        let hw = out.len() / frames - plane;
        debug_assert_eq!(out.len(), frames * (plane + hw));
        out.fill(0.0);
        for slot in 0..frames {
            let back = frames - 1 - slot;
            if back > t {
                continue;
            }
            let j = t - back;
            let o = &mut out[slot * (plane + hw)..(slot + 1) * (plane + hw)];
            self.frame(j, &mut o[..plane]);
            if j > 0 {
                let v = (self.actions[j - 1] as f32 + 1.0) / self.actions_n as f32;
                o[plane..].fill(v);
            }
        }
    }

    /// The n-step value target at position t (MuZero: Σ γ^i u_{t+i+1} + γ^n ν_{t+n}) with
    /// `values` as the bootstrap ν (the search's root values, or fresh ones from reanalyse).
    /// Beyond a terminated game's end values are 0; beyond a truncated one's the last root
    /// value stands in for the unseen final state's.
    pub fn value_target(&self, t: usize, n: usize, discount: f64, values: &dyn Fn(usize) -> f64) -> f64 {
        let len = self.len();
        if t >= len {
            return if self.terminated || len == 0 { 0.0 } else { values(len - 1) };
        }
        let mut z = 0.0;
        let mut g = 1.0;
        for i in 0..n {
            if t + i >= len {
                if !self.terminated {
                    z += g * values(len - 1);
                }
                return z;
            }
            z += g * self.rewards[t + i] as f64;
            g *= discount;
        }
        if t + n < len {
            z += g * values(t + n);
        } else if !self.terminated {
            z += g * values(len - 1);
        }
        z
    }
}

/// Where a sample comes from: (game id, position), with its importance weight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampled {
    /// Id of the game in the replay buffer (see `Replay::game`).
    pub game: u64,
    /// Position (step index) in that game.
    pub t: usize,
    /// Importance weight (N·P)^−β divided by the largest of its batch, in (0, 1].
    pub weight: f32,
}

/// A bounded buffer of games, prioritised by position. `capacity` bounds the positions held:
/// the oldest games go first.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Replay {
    /// Positions held at most (the newest game always stays, even when it alone is longer).
    pub capacity: usize,
    /// Priority exponent α: positions are drawn ∝ priority^α.
    pub alpha: f64,
    /// Importance-sampling exponent β of the sample weights.
    pub beta: f64,
    games: VecDeque<(u64, Game)>,
    next_id: u64,
    positions: usize,
}

impl Replay {
    /// An empty buffer of at most `capacity` positions with exponents `alpha` and `beta`.
    pub fn new(capacity: usize, alpha: f64, beta: f64) -> Self {
        Replay { capacity, alpha, beta, games: VecDeque::new(), next_id: 0, positions: 0 }
    }

    /// Positions held.
    pub fn positions(&self) -> usize {
        self.positions
    }

    /// Games held.
    pub fn games(&self) -> usize {
        self.games.len()
    }

    /// Bytes of game data held (frames, targets, priorities).
    pub fn bytes(&self) -> usize {
        self.games
            .iter()
            .map(|(_, g)| {
                g.frames.len()
                    + 4 * (g.rewards.len()
                        + g.policies.len()
                        + g.root_values.len()
                        + g.masks.len()
                        + g.priorities.len())
                    + g.actions.len()
            })
            .sum()
    }

    /// Add a finished game with initial priorities |ν_t − z_t| (n-step targets from its own
    /// root values), dropping the oldest games beyond `capacity`.
    pub fn push(&mut self, mut game: Game, n: usize, discount: f64) {
        if game.is_empty() {
            return;
        }
        let rv = game.root_values.clone();
        game.priorities = (0..game.len())
            .map(|t| {
                let z = game.value_target(t, n, discount, &|i| rv[i] as f64);
                ((rv[t] as f64 - z).abs() + 1e-6) as f32
            })
            .collect();
        self.positions += game.len();
        self.games.push_back((self.next_id, game));
        self.next_id += 1;
        while self.positions > self.capacity && self.games.len() > 1 {
            let (_, g) = self.games.pop_front().unwrap();
            self.positions -= g.len();
        }
    }

    /// The game with id `id` (ids count pushed games from 0), or None once it is evicted.
    pub fn game(&self, id: u64) -> Option<&Game> {
        let first = self.games.front()?.0;
        self.games.get(id.checked_sub(first)? as usize).map(|(_, g)| g)
    }

    /// Draw `n` positions with probability ∝ priority^α; weights (N·P)^−β / max.
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Vec<Sampled> {
        let total: f64 =
            self.games.iter().flat_map(|(_, g)| &g.priorities).map(|&p| (p as f64).powf(self.alpha)).sum();
        let mut u: Vec<(f64, usize)> = (0..n).map(|i| (rng.random::<f64>() * total, i)).collect();
        u.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut out = vec![Sampled { game: 0, t: 0, weight: 0.0 }; n];
        let mut acc = 0.0;
        let mut k = 0;
        let mut last = None;
        'games: for (id, g) in &self.games {
            for (t, &p) in g.priorities.iter().enumerate() {
                let pa = (p as f64).powf(self.alpha);
                acc += pa;
                last = Some((*id, t, pa));
                while k < n && u[k].0 < acc {
                    let w = (self.positions as f64 * pa / total).powf(-self.beta);
                    out[u[k].1] = Sampled { game: *id, t, weight: w as f32 };
                    k += 1;
                }
                if k == n {
                    break 'games;
                }
            }
        }
        // Rounding at the very top: the last position takes what is left.
        if let Some((id, t, pa)) = last {
            while k < n {
                let w = (self.positions as f64 * pa / total).powf(-self.beta);
                out[u[k].1] = Sampled { game: id, t, weight: w as f32 };
                k += 1;
            }
        }
        let max = out.iter().map(|s| s.weight).fold(0.0f32, f32::max).max(1e-12);
        out.iter_mut().for_each(|s| s.weight /= max);
        out
    }

    /// New priorities after a training step (games evicted meanwhile are skipped).
    pub fn update_priorities(&mut self, samples: &[Sampled], priorities: &[f32]) {
        let Some(first) = self.games.front().map(|g| g.0) else { return };
        for (s, &p) in samples.iter().zip(priorities) {
            if let Some(i) = s.game.checked_sub(first)
                && let Some((_, g)) = self.games.get_mut(i as usize)
                && s.t < g.priorities.len()
            {
                g.priorities[s.t] = p.max(1e-6);
            }
        }
    }
}

/// A small binary codec for games and the replay buffer (checkpoints): little-endian counts and
/// raw arrays. Hand-written because a buffer holds hundreds of MB of u8 frames, which a text
/// format would multiply; integrity is checked by the checkpoint's CRCs.
pub mod codec {
    use super::{Game, Replay};
    use std::io::{self, Read, Write};

    const MAGIC: &[u8; 8] = b"SYLVARB2";

    fn u64w(w: &mut impl Write, v: u64) -> io::Result<()> {
        w.write_all(&v.to_le_bytes())
    }
    fn u64r(r: &mut impl Read) -> io::Result<u64> {
        let mut b = [0u8; 8];
        r.read_exact(&mut b)?;
        Ok(u64::from_le_bytes(b))
    }
    fn bad(what: &str) -> io::Error {
        io::Error::new(io::ErrorKind::InvalidData, what.to_string())
    }
    /// A length read back, bounded so that a corrupted count cannot allocate without limit.
    fn len_r(r: &mut impl Read, max: u64) -> io::Result<usize> {
        let n = u64r(r)?;
        if n > max {
            return Err(bad("length out of range"));
        }
        Ok(n as usize)
    }
    fn u32s_w(w: &mut impl Write, v: impl ExactSizeIterator<Item = u32>) -> io::Result<()> {
        u64w(w, v.len() as u64)?;
        let bytes: Vec<u8> = v.flat_map(u32::to_le_bytes).collect();
        w.write_all(&bytes)
    }
    /// `n` bytes, allocated as they arrive: a corrupted length in a short file fails at the
    /// file's end instead of reserving what the length claims.
    fn bytes_r(r: &mut impl Read, n: u64) -> io::Result<Vec<u8>> {
        let mut b = Vec::new();
        r.take(n).read_to_end(&mut b)?;
        if (b.len() as u64) < n {
            return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "file ends inside an array"));
        }
        Ok(b)
    }
    fn u32s_r(r: &mut impl Read) -> io::Result<Vec<u32>> {
        let n = len_r(r, 1 << 34)?;
        let b = bytes_r(r, 4 * n as u64)?;
        Ok(b.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect())
    }
    // f32s as their bit patterns: the same little-endian bytes.
    fn f32s_w(w: &mut impl Write, v: &[f32]) -> io::Result<()> {
        u32s_w(w, v.iter().map(|x| x.to_bits()))
    }
    fn f32s_r(r: &mut impl Read) -> io::Result<Vec<f32>> {
        Ok(u32s_r(r)?.into_iter().map(f32::from_bits).collect())
    }
    fn u8s_w(w: &mut impl Write, v: &[u8]) -> io::Result<()> {
        u64w(w, v.len() as u64)?;
        w.write_all(v)
    }
    fn u8s_r(r: &mut impl Read) -> io::Result<Vec<u8>> {
        let n = len_r(r, 1 << 36)?;
        bytes_r(r, n as u64)
    }

    /// Write one game: its sizes, the terminated flag, then its arrays.
    pub fn write_game(w: &mut impl Write, g: &Game) -> io::Result<()> {
        u64w(w, g.frame_len as u64)?;
        u64w(w, g.actions_n as u64)?;
        u64w(w, g.terminated as u64)?;
        u8s_w(w, &g.frames)?;
        u8s_w(w, &g.actions)?;
        f32s_w(w, &g.rewards)?;
        f32s_w(w, &g.policies)?;
        f32s_w(w, &g.root_values)?;
        u32s_w(w, g.masks.iter().copied())?;
        f32s_w(w, &g.priorities)
    }

    /// Read one game written by `write_game`; `InvalidData` when a length is out of range or the
    /// arrays' lengths disagree.
    pub fn read_game(r: &mut impl Read) -> io::Result<Game> {
        let frame_len = len_r(r, 1 << 30)?;
        let actions_n = len_r(r, 64)?;
        let terminated = u64r(r)? == 1;
        let g = Game {
            frame_len,
            actions_n,
            terminated,
            frames: u8s_r(r)?,
            actions: u8s_r(r)?,
            rewards: f32s_r(r)?,
            policies: f32s_r(r)?,
            root_values: f32s_r(r)?,
            masks: u32s_r(r)?,
            priorities: f32s_r(r)?,
        };
        let n = g.actions.len();
        let frames = g.frames.len() / frame_len.max(1);
        if g.rewards.len() != n
            || g.root_values.len() != n
            || g.masks.len() != n
            || g.policies.len() != n * actions_n
            || !(n..=n + 1).contains(&frames)
            || g.frames.len() != frames * frame_len
            || !(g.priorities.is_empty() || g.priorities.len() == n)
        {
            return Err(bad("inconsistent game"));
        }
        Ok(g)
    }

    /// Write the games in progress (`games.bin`): a magic number, the count, then each game.
    pub fn write_games(w: &mut impl Write, games: &[Game]) -> io::Result<()> {
        w.write_all(MAGIC)?;
        u64w(w, games.len() as u64)?;
        games.iter().try_for_each(|g| write_game(w, g))
    }

    /// Read what `write_games` wrote; `InvalidData` on another file or an inconsistent game.
    pub fn read_games(r: &mut impl Read) -> io::Result<Vec<Game>> {
        let mut m = [0u8; 8];
        r.read_exact(&mut m)?;
        if &m != MAGIC {
            return Err(bad("not a sylva games file"));
        }
        let n = len_r(r, 1 << 24)?;
        // Pushed one by one: a corrupted count must not reserve n games up front.
        let mut games = Vec::new();
        for _ in 0..n {
            games.push(read_game(r)?);
        }
        Ok(games)
    }

    /// Write a replay buffer (`replay.bin`): magic, capacity, α, β, the next game id, then each
    /// game with its id and priorities.
    pub fn write_replay(w: &mut impl Write, rb: &Replay) -> io::Result<()> {
        w.write_all(MAGIC)?;
        u64w(w, rb.capacity as u64)?;
        w.write_all(&rb.alpha.to_le_bytes())?;
        w.write_all(&rb.beta.to_le_bytes())?;
        u64w(w, rb.next_id)?;
        u64w(w, rb.games.len() as u64)?;
        for (id, g) in &rb.games {
            u64w(w, *id)?;
            write_game(w, g)?;
        }
        Ok(())
    }

    /// Read what `write_replay` wrote; `InvalidData` on another file, an inconsistent game or a
    /// game without priorities.
    pub fn read_replay(r: &mut impl Read) -> io::Result<Replay> {
        let mut m = [0u8; 8];
        r.read_exact(&mut m)?;
        if &m != MAGIC {
            return Err(bad("not a sylva replay file"));
        }
        let capacity = len_r(r, 1 << 40)?;
        let alpha = f64::from_bits(u64r(r)?);
        let beta = f64::from_bits(u64r(r)?);
        let next_id = u64r(r)?;
        let n = len_r(r, 1 << 24)?;
        let mut rb = Replay::new(capacity, alpha, beta);
        rb.next_id = next_id;
        for _ in 0..n {
            let id = u64r(r)?;
            let g = read_game(r)?;
            if g.priorities.len() != g.len() {
                return Err(bad("game without priorities"));
            }
            rb.positions += g.len();
            rb.games.push_back((id, g));
        }
        Ok(rb)
    }
}
