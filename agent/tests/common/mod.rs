//! What the network tests share: a tiny network on 12 × 12 observations.

use sylva_agent::arch::{IoSpec, NetConfig};

/// Three channels on 12 × 12 cells, SPEC §10's nine actions.
pub const IO: IoSpec = IoSpec { channels: 3, height: 12, width: 12, actions: 9 };

/// Two stacked frames, two convs (12 → 4 → 2), small heads.
pub fn tiny() -> NetConfig {
    NetConfig {
        frames: 2,
        conv: vec![[8, 3], [8, 2]],
        latent: 16,
        units: 24,
        value_support: 5,
        reward_support: 3,
    }
}
