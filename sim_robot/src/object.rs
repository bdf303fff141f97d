//! The object description format, re-exported from `poke_description` so the
//! simulator and every other process read `objects/*.toml` the same way.

pub use poke_description::object::*;
