//! Helpers of the unit tests: those of `poke_kinematics` (robot files, the
//! deterministic generator, configurations, a controller) and the counting
//! allocator of `poke_testkit`, installed as this test binary's global
//! allocator.

pub use poke_kinematics::test_support::*;
pub use poke_testkit::allocations;

#[global_allocator]
static ALLOCATOR: poke_testkit::CountingAllocator = poke_testkit::CountingAllocator;
