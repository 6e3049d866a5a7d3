//! Exit codes of the `spectramap` tool, which scripts rely on.

/// Everything worked.
pub const OK: u8 = 0;
/// The command failed; nothing new was written (earlier outputs are intact).
pub const FAILED: u8 = 1;
/// The command line was wrong (clap's own code).
pub const USAGE: u8 = 2;
/// The command finished and saved its output, but part of the input was unreadable (a damaged
/// or cut-off bag): the result is partial.
pub const PARTIAL: u8 = 3;
