//! Real-time setup of a loop's thread (the controller's 1 kHz thread, the
//! hardware's servo thread), done once before its loop: SCHED_FIFO at a
//! priority, memory locked (`mlockall`) with the stack pre-faulted, and an
//! optional CPU pin. What the process is not permitted to do is reported as a
//! warning naming the missing permission; the run goes on at normal
//! scheduling.

/// Stack pre-faulted before the loop, bytes.
const PREFAULT_STACK: usize = 256 * 1024;

/// What to set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RealtimeSetup {
    /// SCHED_FIFO priority (1..=99); 0 keeps normal scheduling.
    pub priority: u8,
    /// Lock all memory and pre-fault the stack.
    pub lock_memory: bool,
    /// Pin the thread to this CPU.
    pub cpu: Option<usize>,
}

/// Online CPUs of this machine.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}

fn errno_text() -> String {
    std::io::Error::last_os_error().to_string()
}

/// The scheduling the calling thread got from [`apply`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AppliedScheduling {
    /// SCHED_FIFO was granted (else normal scheduling).
    pub fifo: bool,
    /// The SCHED_FIFO priority, 0 at normal scheduling.
    pub priority: u8,
    /// Memory is locked.
    pub memory_locked: bool,
}

impl AppliedScheduling {
    /// The scheduling a SCHED_FIFO priority stands for (0: normal
    /// scheduling), as threads share it through an atomic.
    pub fn from_priority(priority: u32) -> Self {
        let fifo = priority > 0;
        AppliedScheduling { fifo, priority: priority.min(99) as u8, memory_locked: fifo }
    }

    /// The SCHED_FIFO priority, 0 at normal scheduling.
    pub fn fifo_priority(&self) -> u32 {
        if self.fifo { self.priority as u32 } else { 0 }
    }
}

impl RealtimeSetup {
    /// Checks `cpu` against the online CPUs: the error names the allowed range.
    pub fn check_cpu(cpu: Option<usize>) -> Result<(), CpuError> {
        let online = online_cpus();
        match cpu {
            Some(cpu) if cpu >= online => Err(CpuError { cpu, online }),
            _ => Ok(()),
        }
    }
}

/// `--cpu N` names a CPU that is not online.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("--cpu {cpu}: must be in 0..{online} (the online CPUs)")]
pub struct CpuError {
    /// The CPU asked for.
    pub cpu: usize,
    /// Online CPUs (allowed: 0..online).
    pub online: usize,
}

/// Applies `setup` to the calling thread of process `who` (the name its
/// messages start with); prints what was applied and a warning for each
/// part that was refused, and returns what was granted.
pub fn apply(who: &str, setup: &RealtimeSetup) -> AppliedScheduling {
    let mut granted = AppliedScheduling::default();
    let mut applied: Vec<String> = Vec::new();
    if let Some(cpu) = setup.cpu {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; 0 is this thread.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if ok {
            applied.push(format!("pinned to CPU {cpu}"));
        } else {
            eprintln!("{who}: warning: --cpu {cpu}: cannot pin the real-time thread ({}); it runs on any CPU", errno_text());
        }
    }
    if setup.priority > 0 {
        let param = libc::sched_param { sched_priority: setup.priority as libc::c_int };
        // SAFETY: pthread_self() is the calling thread; param is valid.
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            applied.push(format!("SCHED_FIFO priority {}", setup.priority));
            granted.fifo = true;
            granted.priority = setup.priority;
        } else {
            eprintln!(
                "{who}: warning: SCHED_FIFO priority {} refused ({}): needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {} \
                 (e.g. `ulimit -r {}`, or `setcap cap_sys_nice+ep {who}`); running at normal scheduling",
                setup.priority,
                std::io::Error::from_raw_os_error(rc),
                setup.priority,
                setup.priority
            );
        }
    }
    if setup.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            applied.push("memory locked".into());
            granted.memory_locked = true;
        } else {
            eprintln!(
                "{who}: warning: mlockall refused ({}): needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK \
                 (`ulimit -l unlimited`); pages may be faulted in inside the loop",
                errno_text()
            );
        }
        prefault_stack();
    }
    if !applied.is_empty() {
        eprintln!("{who}: real-time thread: {}", applied.join(", "));
    }
    granted
}

/// Touches `PREFAULT_STACK` bytes of this thread's stack, so the loop does
/// not fault stack pages in.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK];
    for i in (0..PREFAULT_STACK).step_by(4096) {
        // SAFETY: i is inside buf.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_must_be_online() {
        let online = online_cpus();
        assert!(RealtimeSetup::check_cpu(None).is_ok());
        assert!(RealtimeSetup::check_cpu(Some(online - 1)).is_ok());
        let e = RealtimeSetup::check_cpu(Some(online)).unwrap_err();
        assert_eq!(e, CpuError { cpu: online, online });
        assert!(e.to_string().contains(&format!("0..{online}")));
    }
}
