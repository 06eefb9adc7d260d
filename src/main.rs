//! `sylva`: the command-line interface. Thin: `cli` parses the flags, `commands` runs them;
//! here the exit code is chosen (2 for bad input, 1 for a failure of the environment).

mod bench;
mod cli;
mod commands;
mod demo;
mod export;

use clap::Parser;
use cli::Cli;
use std::process::ExitCode;

fn main() -> ExitCode {
    // `sylva … | head` must end quietly, like other Unix tools, not panic inside println!.
    #[cfg(unix)]
    // SAFETY: called first, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // The learner allocates ~26 MB of tensor buffers afresh every step (burn's convolutions)
    // and glibc, by default, maps buffers that large anew and hands freed heap back to the
    // kernel, so each step page-faults them in again (19 ms of a 71 ms step; performance.md).
    // Kept on the heap and not trimmed, they are reused.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: called before any thread exists; both are valid mallopt parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) {
                print!("{e}");
                return ExitCode::SUCCESS;
            }
            // One line: clap's first line names the flag and what is allowed.
            let text = e.render().to_string();
            eprintln!("{}", text.lines().next().unwrap_or("error: bad arguments"));
            return ExitCode::from(2);
        }
    };
    if let Some(n) = cli.threads
        && (!(1..=1024).contains(&n)
            || rayon::ThreadPoolBuilder::new().num_threads(n).build_global().is_err())
    {
        eprintln!("error: --threads {n}: allowed 1 ..= 1024");
        return ExitCode::from(2);
    }
    // Every command computes with subnormals flushed, on all threads (see sylva_agent::fp).
    sylva_agent::fp::flush_denormals();
    #[cfg(unix)]
    on_signals();
    match commands::run(cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if e.is_input() { 2 } else { 1 })
        }
    }
}

/// SIGINT and SIGTERM (Ctrl-C; a cluster's notice before preemption): a command that stops by
/// itself (`sylva_core::stop::is_graceful`: `sylva train` checkpoints and exits 0) is asked to;
/// any other command, or a second signal, ends the process at once (exit 128 + the signal)
/// after removing the outputs still being written, so nothing half-written is left.
#[cfg(unix)]
fn on_signals() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return; // the default dispositions stay
    };
    std::thread::spawn(move || {
        for sig in signals.forever() {
            if sylva_core::stop::is_graceful() && !sylva_core::stop::requested() {
                sylva_core::stop::request();
                eprintln!(
                    "\nstopping: finishing the learner step and writing a checkpoint (signal again to exit at once)"
                );
                continue;
            }
            sylva_core::out::remove_staging();
            std::process::exit(128 + sig);
        }
    });
}
