//! The `flowtwin` command line: a thin layer over the library; each subcommand lives in `cli/`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("flowtwin: error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
