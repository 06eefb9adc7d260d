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
    match commands::run(cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if e.is_input() { 2 } else { 1 })
        }
    }
}
