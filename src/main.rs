//! The `recoil` binary: parse the command line, set up tracing, hand over to the library.

use clap::Parser;

/// Small, short-lived allocations (decoded poses, reply frames) dominate; see Cargo.toml.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let cli = recoil::cli::Cli::parse();
    recoil::cli::init_tracing(cli.verbose);
    match recoil::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", recoil::cli::error_text(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
