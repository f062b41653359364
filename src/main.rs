//! The `cavenav` command line.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = cavenav::cli::Cli::parse();
    match cavenav::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", cavenav::cli::message(&err));
            std::process::ExitCode::FAILURE
        }
    }
}
