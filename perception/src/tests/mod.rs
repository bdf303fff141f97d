//! Tests of the perception library, including end-to-end tests that render
//! images with the simulator's camera (included from sim_robot's source:
//! perception does not depend on sim_robot; only these tests use it).

#[allow(dead_code, unused_imports)]
#[path = "../../../sim_robot/src/camera/mod.rs"]
pub(crate) mod sim_camera;

mod pipeline;
mod scenes;
mod robustness;
mod unit;
mod bench;

/// Counts heap allocations per thread, so tests can check that the
/// per-frame functions allocate nothing.
#[global_allocator]
static GLOBAL: poke_testkit::CountingAllocator = poke_testkit::CountingAllocator;

/// Heap allocations made by this thread so far.
pub(crate) use poke_testkit::allocations;
