//! Motion capture data: the BVH format, skeletons, clips and forward kinematics.
//!
//! Everything here is pure: parsing takes bytes, kinematics takes slices. Units inside are SI
//! (metres, seconds); BVH files are converted once, when a [`clip::Clip`] is scaled at load.

pub mod bvh;
pub mod clip;
pub mod kinematics;
pub mod manifest;
pub mod names;
pub mod skeleton;

pub use clip::{Clip, LoadOptions, Scale};
pub use skeleton::{Channel, Skeleton};
