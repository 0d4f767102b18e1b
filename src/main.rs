//! The `gridslam` binary: everything is in [`gridslam::cli`].

fn main() {
    restore_default_sigpipe();
    gridslam::cli::main();
}

/// `gridslam config | head -1`, `gridslam icp … | head`: when the reader of stdout goes away,
/// end quietly the way `cat`, `grep` or `seq` do: the default SIGPIPE action ends the process
/// on the first write to the closed pipe (no message; status 128 + 13 = 141, which shells do
/// not report for a pipeline member). Rust ignores SIGPIPE, so each `println!` would instead
/// panic ("failed printing to stdout: Broken pipe", exit 101). Every command prints to stdout
/// only after its output folder is committed, so nothing partial is left behind. Only the
/// binary does this; the library (and its tests) keep Rust's default.
fn restore_default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first in `main`, before any thread exists; SIG_DFL is always valid.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
