use std::process::ExitCode;

fn main() -> ExitCode {
    orchestrate::cli::main_with(&orchestrate::stages::Paper, std::env::args_os())
}
