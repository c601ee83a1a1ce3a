//! Helpers of the command line's tests: the binary, its output, child processes.

#![allow(dead_code)] // each test binary uses its part

use std::process::{Command, Output};

/// `zenarm <args>` from the repository root, to completion.
pub fn zenarm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zenarm"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
        .output()
        .expect("the zenarm binary runs")
}

/// Standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Kills a child process when dropped (a failing test leaves no node behind).
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `python3 <script> <args>` from the repository root; the Python client needs
/// `eclipse-zenoh` (`clients/python/requirements.txt`, installed by `.ci/run`).
pub fn python(script: &str, args: &[&str]) -> Output {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    Command::new("python3").current_dir(root).arg(script).args(args).output().expect("python3 runs")
}

/// One test at a time runs a controller (`zenarm up`, `zenarm controller`): each one is a
/// 1 kHz control loop, and the tests that measure paths (the circles, jogs, moves) assume
/// the machine gives it its cycles — on a 2-core CI machine several at once do not get them.
/// Hold the guard for the whole test.
pub fn one_controller_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TURN.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
