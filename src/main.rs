//! `eftb`: the EFT-Bench command line.

use std::process::ExitCode;

use clap::Parser;
use eftb::cli;

fn main() -> ExitCode {
    let result = cli::run(cli::Cli::parse());
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
