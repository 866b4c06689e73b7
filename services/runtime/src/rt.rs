//! Real-time setup: SCHED_FIFO, CPU affinity, mlockall.
//!
//! Each request that the system refuses leaves the service running with normal scheduling;
//! one warning names the fix, and the refusal shows in `Health.rt` (`rt_degraded`).

use ipc_types::RtStatus;
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};
use tracing::warn;

/// What a service asks for (from its command line, which the launcher fills from the config).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtRequest {
    /// SCHED_FIFO priority, 1–99.
    pub fifo_priority: Option<u8>,
    /// The one CPU to run on.
    pub cpu: Option<usize>,
    /// Lock all current and future pages in memory.
    pub mlockall: bool,
}

/// Applies `request` to the calling thread (call it before spawning threads, which inherit it).
pub fn apply(request: &RtRequest) -> RtStatus {
    let mut status = RtStatus::default();

    // Linux lets a normally scheduled thread's timers fire up to 50 µs late by default (timer
    // slack) to batch wake-ups; a control loop wants its deadline, so ask for 1 ns. SCHED_FIFO
    // threads have no slack anyway. Never refused for the calling thread.
    // SAFETY: plain prctl on the calling thread.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };

    if let Some(cpu) = request.cpu {
        status.affinity_requested = true;
        status.affinity_granted = set_affinity(cpu);
    }

    if request.mlockall {
        status.mlock_requested = true;
        // SAFETY: plain system call.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        status.mlock_granted = rc == 0;
        if rc != 0 {
            warn!(
                error = %std::io::Error::last_os_error(),
                "mlockall refused; pages may fault in the loop. Fix: raise RLIMIT_MEMLOCK \
                 (systemd: LimitMEMLOCK=infinity; shell: ulimit -l unlimited) or grant CAP_IPC_LOCK. \
                 Running rt_degraded"
            );
        }
    }

    if let Some(priority) = request.fifo_priority {
        status.fifo_requested = true;
        status.fifo_granted = set_fifo(priority);
    }
    status
}

fn set_affinity(cpu: usize) -> bool {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cpu >= cpus || cpu >= libc::CPU_SETSIZE as usize {
        warn!(
            cpu,
            cpus,
            "CPU affinity refused: this machine has CPUs 0-{}. Fix: set `cpu` in the stack config \
             to one of them. Running rt_degraded",
            cpus - 1
        );
        return false;
    }
    // SAFETY: a zeroed cpu_set_t is empty; CPU_SET writes inside it for cpu < CPU_SETSIZE.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        warn!(
            cpu,
            error = %std::io::Error::last_os_error(),
            "CPU affinity refused (a cpuset or container may forbid that CPU). Fix: allow the CPU \
             in the service's cpuset (systemd: AllowedCPUs=). Running rt_degraded"
        );
        return false;
    }
    true
}

fn set_fifo(priority: u8) -> bool {
    let value = match ThreadPriorityValue::try_from(priority.clamp(1, 99)) {
        Ok(value) => value,
        Err(_) => return false,
    };
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        Ok(()) => true,
        Err(error) => {
            warn!(
                priority,
                ?error,
                "SCHED_FIFO refused; running with normal scheduling. Fix: grant CAP_SYS_NICE \
                 (setcap cap_sys_nice+ep BINARY) or raise RLIMIT_RTPRIO (systemd: LimitRTPRIO={priority}; \
                 shell: ulimit -r {priority}). Running rt_degraded"
            );
            false
        }
    }
}
