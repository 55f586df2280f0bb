//! The accuracy reference: a primary-ray ray caster over the same scene ([`raycast`]), the
//! frames it renders ([`frames`]), exact coverage counts ([`coverage`]), and image comparison
//! ([`compare`]).

pub(crate) mod compare;
pub(crate) mod coverage;
pub(crate) mod frames;
pub(crate) mod raycast;
