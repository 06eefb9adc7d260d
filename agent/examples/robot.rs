//! A robot's decision loop on sylva's burn-free runtime: the policy folder's `policy.json` and
//! ONNX files, the search, nothing else. Build it without burn:
//!
//! ```text
//! cargo build --release -p sylva-agent --no-default-features --example robot
//! target/release/examples/robot policies/quality-2d < steps.bin
//! ```
//!
//! Standard input holds the steps of one episode, each `io.actions` bytes of action mask (1 =
//! allowed) then the observation, `io.channels × io.height × io.width` float32 little-endian
//! (the env's observation, as `policy.json`'s `io` declares it). It prints the chosen action of
//! each step, one per line.

use std::io::{BufRead, Read, Write};
use std::path::Path;
use sylva_agent::exported::{Backend, Player};

fn main() {
    let Some(dir) = std::env::args().nth(1) else {
        eprintln!("usage: robot POLICY_DIR < steps");
        std::process::exit(2);
    };
    let mut player = match Player::open(Path::new(&dir), None, Backend::Native) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let io = player.spec.io;
    let mut mask_bytes = vec![0u8; io.actions];
    let mut obs_bytes = vec![0u8; 4 * io.channels * io.height * io.width];
    let mut input = std::io::stdin().lock();
    let mut out = std::io::stdout().lock();
    let mut first = true;
    loop {
        if input.fill_buf().map(|b| b.is_empty()).unwrap_or(true) {
            break;
        }
        if input.read_exact(&mut mask_bytes).and_then(|_| input.read_exact(&mut obs_bytes)).is_err() {
            eprintln!(
                "error: standard input ends inside a step ({} mask bytes and {} observation bytes each)",
                io.actions,
                obs_bytes.len()
            );
            std::process::exit(2);
        }
        let obs: Vec<f32> =
            obs_bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        let mask: Vec<bool> = mask_bytes.iter().map(|&m| m != 0).collect();
        if !mask.iter().any(|&m| m) {
            eprintln!("error: a step's mask allows no action");
            std::process::exit(2);
        }
        if first {
            if let Err(e) = player.reset(&obs) {
                eprintln!("error: {e}");
                std::process::exit(2);
            }
            first = false;
        } else {
            player.observe(&obs);
        }
        let _ = writeln!(out, "{}", player.act(&mask));
    }
}
