//! `recoil inspect FILE...`

use std::path::PathBuf;
use std::process::ExitCode;

use crate::mocap::{bvh, clip::estimate_scale};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// BVH files (.bvh or .bvh.gz).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut failed = false;
    for path in &args.files {
        match bvh::read_file(path) {
            Ok(clip) => {
                let s = estimate_scale(&clip);
                println!(
                    "{}: {} joints, {} frames, {:.1} fps, unit {} ({:.4} m)",
                    path.display(),
                    clip.joints(),
                    clip.frames(),
                    clip.fps(),
                    s.unit,
                    s.factor
                );
            }
            Err(e) => {
                eprintln!("error: {e}");
                failed = true;
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
