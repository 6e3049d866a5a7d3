//! The `spectramap` command-line tool.

fn main() -> std::process::ExitCode {
    mapping::cli::run(std::env::args_os())
}
