//! The `manifam` binary: parses the command line, runs it, prints the error chain on failure and
//! exits with 0 (success), 2 (bad input) or 1 (any other failure).

use clap::Parser;
use manifam_cli::cli::Cli;
use manifam_run::error::{exit_code, EXIT_OK};

fn main() {
    let cli = Cli::parse();
    // Before any thread starts: SIGINT/SIGTERM/SIGHUP then kill the evaluator's workers too.
    manifam_run::external::kill_workers_on_signals();
    let code = match manifam_cli::commands::dispatch(cli) {
        Ok(()) => EXIT_OK,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            exit_code(&err)
        }
    };
    std::process::exit(code);
}
