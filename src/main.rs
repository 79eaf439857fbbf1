//! The `seisocc` command line: parse, run the library, map errors to exit codes
//! (0 done, 1 failure of the system, 2 bad input or usage).

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
