//! recoil: data-driven synthesis of reactions to pushes, after Hu et al. 2013
//! ("Data-driven human motion synthesis based on angular momentum analysis").
//!
//! The module map, pure core first, I/O at the edges:
//! - [`mocap`]: BVH reader/writer, skeleton, clip, forward kinematics, joint roles.
//! - [`analysis`]: motion type and perturbation detection with force features.
//! - [`labels`]: motion types, exertion joints, strength levels, direction bins.
//! - [`server`]: gRPC + HTTP edge (the only place proto types live).
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

pub mod analysis;
pub mod cli;
pub mod engine;
pub mod labels;
pub mod mocap;
pub mod physics;
pub mod server;
pub mod store;
