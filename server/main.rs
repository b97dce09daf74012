//! The `sitetwin` binary: parses the command line and hands over to [`sitetwin::cli`].
fn main() -> std::process::ExitCode {
    sitetwin::cli::main()
}
