//! The bins between the front end and the tile phase: the tile grid ([`grid`]) and, per front-end
//! chunk, every tile's list of triangles in submission order ([`chunk`]).

pub(crate) mod chunk;
pub(crate) mod grid;
