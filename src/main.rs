//! The `recoil` binary: parse the command line, set up tracing, hand over to the library.

use clap::Parser;

/// Small, short-lived allocations (decoded poses, reply frames) dominate; see Cargo.toml.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `mi_option_purge_delay` (its `mimalloc.h`; not among the crate's constants).
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Freed pages stay with the process instead of going back to the OS a second after they
/// were freed: every push allocates and frees the same few hundred KiB, and giving them back
/// (`madvise`, then a page fault and a zeroed page on the next push) cost ~5 % of the engine's
/// time and, with both cores busy, stretched the push latency's tail (README, issue 10's
/// figures). The resident size stays at its peak instead (~125 KiB a session). mimalloc's own
/// `MIMALLOC_PURGE_DELAY` (milliseconds; -1 never) overrides it.
fn keep_freed_pages() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets one integer option of the allocator; mimalloc documents it as callable
        // at any time, and it reads the option on each purge.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
}

fn main() -> std::process::ExitCode {
    keep_freed_pages();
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
