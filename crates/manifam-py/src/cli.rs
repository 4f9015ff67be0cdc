//! The `manifam` command, installed with the package as a console script.

use clap::Parser;
use manifam_cli::cli::Cli;
use manifam_run::error::exit_code;
use pyo3::prelude::*;

/// Runs `manifam ARGS…` (`argv[0]` is the program name) and returns its exit code: what the
/// Rust binary does, including its messages and exit codes.
#[pyfunction]
pub fn cli_main(py: Python<'_>, argv: Vec<String>) -> i32 {
    let cli = match Cli::try_parse_from(&argv) {
        Ok(cli) => cli,
        // --help, --version and usage errors print as the binary does, with its exit code.
        Err(e) => {
            let _ = e.print();
            return e.exit_code();
        }
    };
    py.detach(|| match manifam_cli::commands::dispatch(cli) {
        Ok(()) => manifam_run::error::EXIT_OK,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            exit_code(&err)
        }
    })
}
