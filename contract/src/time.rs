//! The clocks of the contract.

/// Current `CLOCK_MONOTONIC` time in nanoseconds.
///
/// In realtime mode every [`Stamp`](crate::Stamp) of the set is on this clock.
/// In lockstep mode robot time is simulated time (tick × 1 ms) instead.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc_timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into valid memory.
    unsafe { clock_gettime(CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[repr(C)]
struct libc_timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

const CLOCK_MONOTONIC: i32 = 1;

extern "C" {
    fn clock_gettime(clk: i32, ts: *mut libc_timespec) -> i32;
}
