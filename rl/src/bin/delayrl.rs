//! The `delayrl` command line (`rl::cli`). With no arguments it runs the default job,
//! `reproduce delayed-pendulum`.

use std::process::ExitCode;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so a print to a closed pipe (`delayrl list | head`) would panic
    // with a backtrace; the default action ends the process quietly, as Unix tools do.
    // SAFETY: called first, before any thread exists; SIG_DFL is a valid handler.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    rl::cli::main()
}
