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
/// source tree (tests and benchmarks run from there). `None` when none exists.
pub fn data_dir() -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    if let Some(d) = std::env::var_os("RECOIL_MOCAP_DIR") {
        let d = PathBuf::from(d);
        return d.is_dir().then_some(d);
    }
    let candidates = [
        PathBuf::from("../shared/mocap"),
        PathBuf::from("data"),
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/mocap")),
    ];
    candidates.into_iter().find(|d| d.is_dir())
}
