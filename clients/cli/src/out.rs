//! Standard output that never panics: `println!` and `print!` of this crate write through
//! here. A closed pipe (`zenarm status --json | head -c 10`) or a full disk
//! (`zenarm fk … > /dev/full`) ends the command quietly with a non-zero status — never a
//! panic and a backtrace, as the standard macros give.

use std::io::Write;

/// Exit status of a command line that is wrong — an unknown flag, a value that does not
/// parse, the wrong number of values (clap's own status for its errors, and the same for
/// the counts checked once the robot is known).
pub const USAGE_STATUS: u8 = 2;

/// An error in the command line itself (exit status [`USAGE_STATUS`]): the same mistake
/// gets the same status in every command.
#[derive(Debug)]
pub struct Usage(pub String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// Exit status after a write to a closed pipe (128 + SIGPIPE, as a shell reports it).
pub const BROKEN_PIPE_STATUS: i32 = 141;

/// Exit status after any other failed write to standard output.
pub const WRITE_FAILED_STATUS: i32 = 74; // EX_IOERR of sysexits.h

fn failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(BROKEN_PIPE_STATUS);
    }
    let _ = writeln!(std::io::stderr(), "Error: standard output: {e}");
    std::process::exit(WRITE_FAILED_STATUS);
}

/// Writes `args` and a newline, flushed.
pub fn line(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")).and_then(|()| out.flush()) {
        failed(e);
    }
}

/// Writes `args`, flushed.
pub fn text(args: std::fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        failed(e);
    }
}
