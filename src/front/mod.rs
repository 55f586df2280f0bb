//! TODO doc: front

pub(crate) mod clip;
pub(crate) mod drive;
pub(crate) mod setup;
pub(crate) mod vertex;
pub(crate) mod viewport;
