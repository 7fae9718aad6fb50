//! `vcc`: the command-line tool of vcc-servo (stereo visual servoing with the Virtual Composite
//! Camera model).
//!
//! Exit codes: 0 on success (also when a queried point is invalid: that is a result, reported as
//! `valid: false`), 2 for bad arguments or an unreadable or invalid rig file, 1 for other
//! failures (for example an unwritable standard output).

mod cli;

use std::process::ExitCode;

use clap::Parser as _;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    if let cli::Command::Rt(rt) = args.command {
        // The real-time loop keeps its own exit codes (64 configuration, 70, 71).
        return vcc_rt::cli::run(rt);
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match cli::run(args, &mut out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => failure.report(),
    }
}
