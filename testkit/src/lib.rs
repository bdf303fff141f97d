//! Helpers shared by the tests of the poke crates (a dev-dependency only;
//! nothing of it is linked into a process binary).
//!
//! - [`CountingAllocator`] and [`allocations`]: a global allocator that counts
//!   each thread's heap allocations, so a test can check that a real-time or
//!   per-frame function allocates nothing.
//! - [`cli`]: the command-line checks every process binary must pass.
//! - [`SplitMix64`]: the project's generator, for deterministic test inputs.

#![deny(missing_docs)]

pub mod cli;
pub mod counting_allocator;

pub use counting_allocator::{allocations, CountingAllocator};
pub use poke_numeric::SplitMix64;
