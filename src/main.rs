//! The `graspdb` command: parse, dispatch, map the outcome to an exit code.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = graspdb::cli::Cli::parse();
    graspdb::cli::init_logging(cli.verbose);
    // A file-size limit (`ulimit -f`) then fails a write with a message instead of killing us.
    graspdb::capture::limits::ignore_file_size_signal();
    match graspdb::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(graspdb::cli::exit_code(&err))
        }
    }
}
