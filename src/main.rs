//! The `recoil` binary: parse the command line, set up tracing, hand over to the library.

use clap::Parser;

/// mimalloc, not glibc's malloc: under a steady load of sessions (reply buffers allocated on the
/// engine threads, freed on the runtime's) glibc's per-thread arenas kept growing — RSS +4 MiB a
/// minute at 1,000 sessions with the live heap flat — where mimalloc returns what is freed.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let cli = recoil::cli::Cli::parse();
    recoil::cli::init_tracing(cli.verbose);
    match recoil::cli::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
