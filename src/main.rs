//! `fieldpilot`: the command-line front end. Thin: parse arguments, call the library, print
//! ([`cli`]). All behaviour lives in the `fieldpilot` library crate.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
