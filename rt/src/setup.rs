//! Real-time process set-up on Linux: memory locking, CPU pinning, SCHED_FIFO, the monotonic
//! clock with absolute-deadline sleeps on it, and a termination flag for SIGINT, SIGTERM and
//! SIGHUP.
//!
//! Each request is tried once at start-up; a refusal (no CAP_SYS_NICE or CAP_IPC_LOCK, a
//! container without RT budget) is reported in an [`RtGrant`] so the caller can say so once,
//! clearly, and carry on.
#![allow(unsafe_code)] // libc calls, each with its safety argument below.

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What the operating system granted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtGrant {
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub memory_locked: bool,
    /// The CPU the thread is pinned to, when pinning succeeded.
    pub pinned_cpu: Option<usize>,
    /// The SCHED_FIFO priority, when granted.
    pub fifo_priority: Option<i32>,
    /// One line for each refusal, to print once.
    pub refusals: Vec<String>,
}

impl RtGrant {
    /// A one-line summary, for logs and reports.
    pub fn summary(&self) -> String {
        format!(
            "mlockall: {}, cpu: {}, SCHED_FIFO: {}",
            if self.memory_locked { "yes" } else { "no" },
            self.pinned_cpu
                .map_or("not pinned".to_string(), |c| c.to_string()),
            self.fifo_priority
                .map_or("no".to_string(), |p| format!("priority {p}")),
        )
    }
}

/// Locks all current and future pages in memory.
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only and touches no memory of ours.
    let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Pins the calling thread to one CPU.
pub fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write inside it; sched_setaffinity reads
    // exactly size_of::<cpu_set_t>() bytes from it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(io::Error::last_os_error())
        }
    }
}

/// Asks for SCHED_FIFO at `priority` (1 to 99) for the calling thread.
pub fn set_fifo(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: param is a valid sched_param living across the call.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Tries memory locking, pinning (when `cpu` is given) and SCHED_FIFO (when `fifo` is given).
pub fn setup(cpu: Option<usize>, fifo: Option<i32>) -> RtGrant {
    let mut g = RtGrant::default();
    match lock_memory() {
        Ok(()) => g.memory_locked = true,
        Err(e) => g.refusals.push(format!(
            "mlockall refused ({e}): pages may fault in the loop"
        )),
    }
    if let Some(c) = cpu {
        match pin_to_cpu(c) {
            Ok(()) => g.pinned_cpu = Some(c),
            Err(e) => g.refusals.push(format!("pinning to cpu {c} refused ({e})")),
        }
    }
    if let Some(p) = fifo {
        match set_fifo(p) {
            Ok(()) => g.fifo_priority = Some(p),
            Err(e) => g.refusals.push(format!(
                "SCHED_FIFO priority {p} refused ({e}): running at normal priority"
            )),
        }
    }
    g
}

/// The monotonic clock (CLOCK_MONOTONIC), ns. A vDSO call, no system call (about 20 to 50 ns
/// on a VM with a TSC clock source).
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid timespec for the call to write.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .wrapping_mul(1_000_000_000)
        .wrapping_add(ts.tv_nsec as u64)
}

/// A flag raised by SIGINT or SIGTERM (and SIGHUP); checking it is one atomic load.
pub fn termination_flag() -> io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, Arc::clone(&flag))?;
    }
    Ok(flag)
}

/// Whether the termination flag is raised.
#[inline]
pub fn terminated(flag: &AtomicBool) -> bool {
    flag.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_ns_wakes_at_its_deadline_not_before() {
        let start = monotonic_ns();
        let deadline = start + 2_000_000;
        crate::clock::sleep_until_ns_or_signal(deadline);
        let woke = monotonic_ns();
        assert!(woke >= deadline, "woke {} ns early", deadline - woke);
        // A deadline in the past returns at once.
        crate::clock::sleep_until_ns_or_signal(start);
        assert!(monotonic_ns() - woke < 1_000_000_000);
    }
}
