//! TODO doc: bins

pub(crate) mod chunk;
pub(crate) mod grid;
