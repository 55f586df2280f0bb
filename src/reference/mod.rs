//! TODO doc: reference

pub(crate) mod compare;
pub(crate) mod coverage;
pub(crate) mod frames;
pub(crate) mod raycast;
