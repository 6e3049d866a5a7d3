//! The `spectramap` CLI built inside the tests package, so that the end-to-end tests can run it
//! as a real process (`CARGO_BIN_EXE_spectramap-under-test`), with its exit codes and output.

fn main() -> std::process::ExitCode {
    mapping::cli::run(std::env::args_os())
}
