//! `recoil token new --name NAME [--sessions N]`: a new bearer token, printed once on stdout,
//! and the line to append to `auth.tokens_file` (its salted hash; the token itself is not
//! stored anywhere).

use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: TokenCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum TokenCommand {
    /// Makes a token: prints it, and the tokens-file line on stderr (or appends it to --file).
    New {
        /// The token's name (logged and shown in quota errors instead of the token).
        #[arg(long)]
        name: String,
        /// Sessions the token may hold at once (0 = no quota of its own).
        #[arg(long, default_value_t = 0)]
        sessions: usize,
        /// Append the line to this tokens file.
        #[arg(long)]
        file: Option<std::path::PathBuf>,
    },
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        TokenCommand::New {
            name,
            sessions,
            file,
        } => {
            anyhow::ensure!(
                !name.is_empty() && !name.contains(char::is_whitespace),
                "--name must be one word"
            );
            let (token, line) = crate::server::auth::new_token(&name, sessions);
            match file {
                Some(f) => {
                    use std::io::Write as _;
                    let mut out = std::fs::OpenOptions::new()
                        .create(true)
                        .append(true)
                        .open(&f)?;
                    writeln!(out, "{line}")?;
                    eprintln!("appended token {name:?} to {}", f.display());
                }
                None => eprintln!("tokens-file line:\n{line}"),
            }
            println!("{token}");
            Ok(ExitCode::SUCCESS)
        }
    }
}
