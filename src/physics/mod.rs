//! Physics of the captured body: segment masses and inertia, angular momentum, impulses.
//! Pure functions over slices; no I/O.

pub mod body;
pub mod momentum;
pub mod sim;
