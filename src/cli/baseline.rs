//! `recoil baseline-server`: the plain server of recoil's proto with canned replies
//! ([`crate::server::baseline`]), the yardstick of `recoil loadgen --versus-baseline`.

use std::process::ExitCode;

use anyhow::Context as _;

#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Address to listen on (port 0 picks a free port; the address is printed first).
    #[arg(long, default_value = "127.0.0.1:50052")]
    pub listen: String,
    /// Joints of every canned pose.
    #[arg(long, default_value_t = 22)]
    pub joints: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(&args.listen)
            .await
            .with_context(|| format!("binding {}", args.listen))?;
        // The first line of output is the address, for whoever started this process.
        println!(
            "recoil baseline: serving canned frames on {}",
            listener.local_addr()?
        );
        crate::server::baseline::serve(listener, args.joints).await
    })?;
    Ok(ExitCode::SUCCESS)
}
