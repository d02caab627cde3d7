//! Motion capture data: the BVH format, skeletons, clips and forward kinematics.
//!
//! Everything here is pure: parsing takes bytes, kinematics takes slices. Units inside are SI
//! (metres, seconds); BVH files are converted once, when a [`clip::Clip`] is scaled at load.

pub mod bvh;
pub mod clip;
pub mod footlock;
pub mod kinematics;
pub mod lanes;
pub mod manifest;
pub mod names;
pub mod retarget;
pub mod roles;
pub mod skeleton;
pub mod up;

pub use clip::{Clip, LoadOptions, Scale};
pub use skeleton::{Channel, Skeleton};

/// Where the motion captures are: `RECOIL_MOCAP_DIR` if set, else the first of `../shared/mocap`
/// and `./data` (from the working directory) that exists, else `../shared/mocap` beside the
/// source tree (tests and benchmarks run from there). `None` when none exists. The path is
/// absolute, so it can be written into a manifest anywhere (a manifest's relative paths are
/// its own directory's).
pub fn data_dir() -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    if let Some(d) = std::env::var_os("RECOIL_MOCAP_DIR") {
        let d = PathBuf::from(d);
        return d.is_dir().then(|| absolute(d));
    }
    let candidates = [
        PathBuf::from("../shared/mocap"),
        PathBuf::from("data"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/mocap")),
    ];
    candidates.into_iter().find(|d| d.is_dir()).map(absolute)
}

/// `d` made absolute (resolved, or joined to the working directory), or `d` itself when
/// neither works.
fn absolute(d: std::path::PathBuf) -> std::path::PathBuf {
    std::fs::canonicalize(&d)
        .or_else(|_| std::path::absolute(&d))
        .unwrap_or(d)
}
