//! The `cavenav` command line.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = cavenav::cli::Cli::parse();
    match cavenav::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
