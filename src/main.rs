//! `eftb`: the EFT-Bench command line.

use std::process::ExitCode;

use clap::Parser;
use eftb::cli;

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = cli::Cli::parse();
    // The main thread is worker 0 of rayon's pool (`RAYON_NUM_THREADS` threads in all): the
    // fine-grained `rayon::join`s of a TD3 update then run on it directly instead of being
    // handed to another thread and waited for (a futex round trip per join). Not for `suite`:
    // its runs go on threads of their own while the main thread waits for them, and a waiting
    // worker 0 would leave the runs' joins to the pool's other threads alone.
    if !matches!(cli.command, cli::Command::Suite(_)) {
        let _ = rayon::ThreadPoolBuilder::new()
            .use_current_thread()
            .build_global();
    }
    let result = cli::run(cli);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Rust ignores SIGPIPE, so `println!` into a closed pipe (`eftb envs | head -1`) panics.
/// A command-line tool should instead end quietly, as `cat` does: restore the default action.
fn restore_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
