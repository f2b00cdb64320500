use std::process::ExitCode;

fn main() -> ExitCode {
    // `orchestrate plan FILE | head` closes the pipe early: end quietly there, as other Unix
    // tools do, rather than panic in println!. Rust ignores SIGPIPE by default.
    // SAFETY: set once, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    orchestrate::main_with(&orchestrate::stages::AssemblyPipeline, std::env::args_os())
}
