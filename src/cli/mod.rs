//! Command-line front end: one file per subcommand, each a thin shell around library calls.

mod baseline;
mod client;
pub mod db;
mod detector;
mod eval;
mod fetch_sample;
mod ingest;
mod inspect;
mod loadgen;
mod mine;
mod render;
mod serve;
mod simulate;
mod sweep;
mod token;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// recoil: real-time synthesis of reactions to pushes from motion capture.
#[derive(Debug, Parser)]
#[command(name = "recoil", version, about)]
pub struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Summarise BVH files: skeleton, rate, units, motion type, detected perturbations.
    Inspect(inspect::Args),
    /// Serve gRPC + HTTP (builds the sample database first when there is none).
    Serve(serve::Args),
    /// Play a stored clip as a client, push it, write the reply as BVH + JSON.
    Client(client::Args),
    /// Load test: N concurrent sessions on 127.0.0.1, latency percentiles.
    Loadgen(loadgen::Args),
    /// The plain server of the same proto with canned replies (loadgen's yardstick).
    BaselineServer(baseline::Args),
    /// Parse BVH files (+ manifest), compute momenta, store clips and events in the database.
    Ingest(ingest::Args),
    /// The database: `stats`, `build-sample`, `snapshot`.
    Db(db::Args),
    /// Leave-one-out evaluation of the engine and its baselines (writes docs/evaluation.md).
    Eval(eval::Args),
    /// Simulate pushes on the base captures (rapier): labelled BVH windows + one manifest.
    SimulatePushes(simulate::Args),
    /// The perturbation detector on simulated pushes and clean gait, per hold-out part.
    DetectorEval(detector::Args),
    /// Real pushes in pushed takes (LAFAN1): detect, estimate the force, keep the confident
    /// ones as a manifest of labelled events.
    MinePushes(mine::Args),
    /// Download the CMU sample (md5-checked, resumable) for machines without shared/mocap.
    FetchSample(fetch_sample::Args),
    /// Draw a capture: a contact sheet PNG (stick figures, momentum, COM path) or a GIF.
    Render(render::Args),
    /// Bearer tokens for `auth.tokens_file`: `new`.
    Token(token::Args),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Inspect(a) => inspect::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Client(a) => client::run(a),
        Command::Loadgen(a) => loadgen::run(a),
        Command::BaselineServer(a) => baseline::run(a),
        Command::Ingest(a) => ingest::run(a),
        Command::Db(a) => db::run(a),
        Command::Eval(a) => eval::run(a),
        Command::SimulatePushes(a) => simulate::run(a),
        Command::DetectorEval(a) => detector::run(a),
        Command::MinePushes(a) => mine::run(a),
        Command::FetchSample(a) => fetch_sample::run(a),
        Command::Render(a) => render::run(a),
        Command::Token(a) => token::run(a),
    }
}

/// Logs to stderr; `RUST_LOG` wins over the verbosity flag.
pub fn init_tracing(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// An error as one line for the terminal: the message, then each cause that the text before
/// it does not already end with (errors that print their source, as most of ours do, would
/// otherwise show it twice: "x.toml: No such file … (os error 2): No such file … (os error 2)").
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.is_empty() {
            text = c;
        } else if !text.ends_with(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

/// The font family plots draw their text in: plotters' (and criterion's) sans-serif.
pub const PLOT_FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans with plotters as [`PLOT_FONT`], once per process. Plots
/// with text need it (no system font is assumed). Anything else in the process that draws text
/// with plotters needs it too: criterion's charts in the benchmarks call it before they run.
pub fn plot_fonts() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(
            PLOT_FONT,
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        )
        .is_ok()
    });
    anyhow::ensure!(ok, "the embedded font (DejaVu Sans) did not load");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_that_prints_its_source_shows_it_once() {
        let missing = std::path::Path::new("/no/such/dir/manifest.toml");
        let e = anyhow::Error::from(crate::mocap::manifest::Manifest::load(missing).unwrap_err());
        let os = std::io::Error::from(std::io::ErrorKind::NotFound).to_string();
        let text = error_text(&e);
        assert!(text.starts_with("/no/such/dir/manifest.toml: "), "{text}");
        assert_eq!(text.matches("No such file").count(), 1, "{text} ({os})");
        // A context whose cause it does not repeat keeps it.
        let e = e.context("loading the base clips");
        let text = error_text(&e);
        assert!(
            text.starts_with("loading the base clips: /no/such/dir/manifest.toml: "),
            "{text}"
        );
        assert_eq!(text.matches("No such file").count(), 1, "{text}");
    }
}
