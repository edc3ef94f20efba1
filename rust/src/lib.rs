//! mldenv's geometry core: the performance-critical kernels of the MLDEnv obstacle pipeline.
//!
//! Every kernel is plain Rust over slices and nalgebra types, with no Python in it; the
//! optional `python` feature adds the one binding module that maturin builds into
//! `mldenv._core`.

pub mod cell;
pub mod cellfield;
pub mod collide;
pub mod dbscan;
pub mod deproject;
pub mod error;
pub mod features;
pub mod frames;
pub mod gjk;
pub mod kinematics;
pub mod nearest;
pub mod render;
pub mod reward;
pub mod sampling;
pub mod scan;
pub mod simd;
pub mod ssm;
pub mod walk;

#[cfg(feature = "python")]
mod bindings;
#[cfg(test)]
mod testing;

pub use error::{GeometryError, Result};
