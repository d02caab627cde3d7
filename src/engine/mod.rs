//! The online stage (the paper's sections V and VI): prediction, subset localization,
//! retrieval, blending. Pure and synchronous: no async, no I/O.

pub mod index;
