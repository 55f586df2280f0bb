//! The producer half of the pipeline: from world-space positions to binned, set-up triangles.
//!
//! [`viewport`] maps clip space to snapped window coordinates; [`vertex`] transforms the
//! vertices in batches; [`clip`] clips in homogeneous space (near and far, and x/y against the
//! guard band); [`setup`] snaps, classifies and computes edge and plane equations (scalar, and
//! eight triangles at a time in [`setup::lanes`]); [`drive`] runs it per chunk of the input.

pub(crate) mod clip;
pub(crate) mod drive;
pub(crate) mod setup;
pub(crate) mod vertex;
pub(crate) mod viewport;
