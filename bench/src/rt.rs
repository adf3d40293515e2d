//! Real-time setup of the cycle thread: mlockall and SCHED_FIFO where permitted.
//!
//! Call [`setup_current_thread`] from inside the cycle thread itself: a thread
//! spawned from a SCHED_FIFO thread inherits its policy (and affinity), so the
//! recorder and emulator threads are spawned before and stay SCHED_OTHER.
//! Nothing here busy-waits: the cycle sleeps in clock_nanosleep and poll.

/// What the real-time setup achieved; reported in summary.json and on stderr.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RtReport {
    /// mlockall(MCL_CURRENT | MCL_FUTURE) succeeded: no page faults on the hot path.
    pub mlockall: bool,
    /// SCHED_FIFO was granted.
    pub sched_fifo: bool,
    /// The SCHED_FIFO priority asked for.
    pub priority: i32,
    /// Why a step failed (empty when all succeeded).
    pub warnings: Vec<String>,
}

/// Lock memory and switch the calling thread to SCHED_FIFO at `priority`.
/// Failures are warnings, not errors: the run goes on with normal scheduling
/// and says so.
pub fn setup_current_thread(priority: i32) -> RtReport {
    let mut r = RtReport {
        priority,
        ..Default::default()
    };
    // SAFETY: plain syscalls on the calling process/thread with valid arguments.
    // SCHED_FIFO first: mlockall faults in the whole process (≈ 85 ms for the
    // 96 MB bench binary, measured with perf on the loaded 2-core VM), and under
    // SCHED_OTHER on a busy host that start-up stretched past the run's t = 0
    // (the emulators then answered nothing for the first 16 ms: an alarm).
    unsafe {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        if libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 {
            r.sched_fifo = true;
        } else {
            r.warnings.push(format!(
                "SCHED_FIFO priority {priority} refused: the cycle runs under SCHED_OTHER \
                 (needs CAP_SYS_NICE or an rtprio ulimit); timing figures are then best effort"
            ));
        }
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 {
            r.mlockall = true;
        } else {
            r.warnings.push(format!(
                "mlockall failed ({}): page faults may delay the cycle (needs CAP_IPC_LOCK or a memlock ulimit)",
                std::io::Error::last_os_error()
            ));
        }
    }
    r
}

/// Lock the whole process's memory now (mlockall, current and future
/// mappings), before the run's t = 0 is chosen. The real-time threads lock
/// again in [`setup_current_thread`], which then finds everything resident and
/// returns at once. Faulting in the process took ≈ 85 ms on the loaded 2-core
/// VM (perf, 2026-12-14); done inside the threads, after t = 0 was fixed, it
/// made the first cycles late and the emulators silent for the first 16 ms (a
/// false alarm in a fault-free run).
/// Returns false when refused (the threads then report the warning).
pub fn lock_process_memory() -> bool {
    // SAFETY: plain syscall on the calling process with valid flags.
    unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 }
}

/// Pre-fault `bytes` of stack so that the hot path never touches a fresh page.
pub fn prefault_stack() {
    const BYTES: usize = 256 * 1024;
    let buf = [0u8; BYTES];
    std::hint::black_box(&buf);
}
