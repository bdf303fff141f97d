//! The counting allocator counts this thread's allocations and nothing else.

use poke_testkit::{allocations, CountingAllocator, SplitMix64};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn counts_allocations_and_reallocations_of_this_thread() {
    let before = allocations();
    let mut v: Vec<u64> = Vec::with_capacity(1);
    v.push(1);
    v.push(2); // grows: one realloc
    assert_eq!(allocations() - before, 2);
    let zeroed = vec![0u8; 64]; // alloc_zeroed
    assert_eq!(allocations() - before, 3);
    drop((v, zeroed));
    assert_eq!(allocations() - before, 3, "deallocations are not counted");
}

#[test]
fn does_not_count_other_threads() {
    let before = allocations();
    std::thread::scope(|s| {
        s.spawn(|| {
            let b = allocations();
            for k in 0..1000u32 {
                drop(std::hint::black_box(Box::new(k)));
            }
            assert_eq!(allocations() - b, 1000);
        });
    });
    // Spawning the thread allocates a little on this thread; the other
    // thread's 1000 allocations are not in this count.
    let here = allocations() - before;
    assert!(here < 100, "{here} allocations counted on the spawning thread");
}

#[test]
fn split_mix64_is_the_reference_generator() {
    // First outputs of SplitMix64 from seed 0 (Vigna's reference implementation).
    let mut rng = SplitMix64::new(0);
    assert_eq!(rng.next_u64(), 0xe220_a839_7b1d_cdaf);
    assert_eq!(rng.next_u64(), 0x6e78_9e6a_a1b9_65f4);
}
