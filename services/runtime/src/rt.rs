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
        status.mlock_granted = lock_memory();
    }

    if let Some(priority) = request.fifo_priority {
        status.fifo_requested = true;
        status.fifo_granted = set_fifo(priority);
    }
    status
}

/// How much of the calling thread's stack [`lock_memory`] touches ahead of the loop (bytes):
/// more than a service's deepest start-up (about 300 KiB, measured as the resident stack of the
/// estimator and control under a full `mlockall`), so the loop's calls never reach a page not
/// yet locked.
pub const STACK_PREFAULT_BYTES: usize = 512 * 1024;

/// Locks the process's memory so the loop never takes a page fault, and no more than that:
/// `mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)` locks every page once it is touched (the
/// heap, the bus's shared memory, stacks, the shared libraries' pages in use), the executable's
/// own mappings are locked whole with `mlock` (its rarely run paths, the abort and surface
/// paths among them, are resident before they are needed), and the calling thread's stack is
/// touched [`STACK_PREFAULT_BYTES`] deep. A plain `MCL_CURRENT | MCL_FUTURE` also made
/// resident every page of libc and libm (2.8 MB a process, most of libm's variants for other
/// CPUs never run) and every thread's whole stack. Without `MCL_ONFAULT` (Linux before 4.4)
/// the plain form is used. False, after one warning, when the system refuses.
pub fn lock_memory() -> bool {
    let flags = libc::MCL_CURRENT | libc::MCL_FUTURE;
    // SAFETY: plain system calls.
    let mut rc = unsafe { libc::mlockall(flags | libc::MCL_ONFAULT) };
    let on_fault = rc == 0;
    if rc != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EINVAL) {
        rc = unsafe { libc::mlockall(flags) };
    }
    if rc != 0 {
        warn!(
            error = %std::io::Error::last_os_error(),
            "mlockall refused; pages may fault in the loop. Fix: raise RLIMIT_MEMLOCK \
             (systemd: LimitMEMLOCK=infinity; shell: ulimit -l unlimited) or grant CAP_IPC_LOCK. \
             Running rt_degraded"
        );
        return false;
    }
    if on_fault {
        if let Err(error) = lock_own_executable() {
            warn!(
                %error,
                "locking the executable's pages refused; its rarely run code may fault in. \
                 Fix: raise RLIMIT_MEMLOCK (systemd: LimitMEMLOCK=infinity). Running rt_degraded"
            );
            return false;
        }
        prefault_stack();
    }
    true
}

/// `mlock`s every mapping of the running executable's file (its code and read-only data).
fn lock_own_executable() -> std::io::Result<()> {
    let exe = std::fs::read_link("/proc/self/exe")?;
    let maps = std::fs::read_to_string("/proc/self/maps")?;
    let mut locked = 0usize;
    for line in maps.lines() {
        // start-end perms offset dev inode path
        let mut fields = line.split_whitespace();
        let (Some(range), Some(path)) = (fields.next(), fields.nth(4)) else {
            continue;
        };
        if std::path::Path::new(path) != exe {
            continue;
        }
        let Some((start, end)) = range.split_once('-') else {
            continue;
        };
        let (Ok(start), Ok(end)) = (
            usize::from_str_radix(start, 16),
            usize::from_str_radix(end, 16),
        ) else {
            continue;
        };
        // SAFETY: a range the kernel reports mapped in this process; mlock only pins it.
        if unsafe { libc::mlock(start as *const libc::c_void, end - start) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
        locked += 1;
    }
    if locked == 0 {
        return Err(std::io::Error::other(format!(
            "no mapping of {} in /proc/self/maps",
            exe.display()
        )));
    }
    Ok(())
}

/// Touches [`STACK_PREFAULT_BYTES`] of the calling thread's stack, so that those pages are
/// faulted in (and, under `MCL_ONFAULT`, locked) now rather than in the loop.
#[inline(never)]
fn prefault_stack() {
    let mut block = [0u8; STACK_PREFAULT_BYTES];
    for page in block.chunks_mut(4096) {
        // SAFETY: a write inside a local array; volatile so it is not optimised away.
        unsafe { core::ptr::write_volatile(page.as_mut_ptr(), 1) };
    }
    std::hint::black_box(&block);
}

/// The CPUs online on this machine. Not `std::thread::available_parallelism`: that counts the
/// CPUs the calling thread may run on, so a process pinned to one CPU, and every thread and
/// child process it starts (they inherit the mask), would see one CPU and refuse to move to
/// another.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if online >= 1 {
        online as usize
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// Lets the calling thread run on every online CPU again (undoes a pin, so that the threads
/// and processes it starts next are not confined to its CPU). False if the system refused.
pub fn allow_all_cpus() -> bool {
    let cpus = online_cpus().min(libc::CPU_SETSIZE as usize);
    // SAFETY: a zeroed cpu_set_t is empty; CPU_SET writes inside it for cpu < CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        for cpu in 0..cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// The CPUs the calling thread may run on.
pub fn allowed_cpus() -> Vec<usize> {
    allowed_cpus_of(0)
}

/// The CPUs the thread or process `pid` may run on (0: the calling thread); empty if it cannot
/// be asked (gone, or not ours to see).
pub fn allowed_cpus_of(pid: libc::pid_t) -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid output buffer for sched_getaffinity; CPU_ISSET
    // reads inside it for cpu < CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(pid, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&cpu| libc::CPU_ISSET(cpu, &set))
            .collect()
    }
}

fn set_affinity(cpu: usize) -> bool {
    let cpus = online_cpus();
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

/// The kernel's CPU wake-up latency request (PM QoS): a process that holds this file open with
/// a limit written to it keeps every CPU out of the idle states that take longer than the
/// limit to leave, until it closes it (or dies).
pub const CPU_WAKE_LATENCY_DEVICE: &str = "/dev/cpu_dma_latency";

/// The largest limit the kernel takes (µs: its `S32_MAX`).
pub const CPU_WAKE_LATENCY_MAX_US: u32 = i32::MAX as u32;

/// A CPU wake-up latency limit for the whole machine, held while this value lives
/// ([`CPU_WAKE_LATENCY_DEVICE`]; cyclictest holds one at 0 µs for its measurement).
///
/// A data-triggered stage sleeps until its input is published; a CPU with nothing to run
/// halts, and waking a halted CPU is most of the hop between two processes (on a VM a halted
/// vCPU leaves the guest; `auv-bench ipc --cases futex-wake` measures it, docs/benchmarks.md). The price is the idle power: at 0 µs an idle CPU polls instead of
/// halting (on a VM it keeps its host core busy), which a vehicle's battery pays for.
#[derive(Debug)]
pub struct CpuWakeLatency {
    // Held open: closing it drops the request.
    _file: std::fs::File,
    limit_us: u32,
}

impl CpuWakeLatency {
    /// Asks that no CPU take longer than `limit_us` to wake (0: none sleeps deeper than
    /// polling). Fails where the file cannot be opened for writing (not root, or no such
    /// device) or refuses the value; the error names the device and keeps the kind.
    pub fn hold(limit_us: u32) -> std::io::Result<Self> {
        use std::io::Write;
        let named = |e: std::io::Error| {
            std::io::Error::new(e.kind(), format!("{CPU_WAKE_LATENCY_DEVICE}: {e}"))
        };
        let value = limit_us.min(CPU_WAKE_LATENCY_MAX_US) as i32;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_WAKE_LATENCY_DEVICE)
            .map_err(named)?;
        // The kernel takes the limit as a native 32-bit integer (or as hexadecimal text).
        file.write_all(&value.to_ne_bytes()).map_err(named)?;
        Ok(Self {
            _file: file,
            limit_us: value as u32,
        })
    }

    /// The limit held (µs).
    pub fn limit_us(&self) -> u32 {
        self.limit_us
    }
}

/// The limit the kernel applies now, the lowest of every request held (µs), read from
/// [`CPU_WAKE_LATENCY_DEVICE`]; `None` where it cannot be read.
pub fn cpu_wake_latency_now_us() -> Option<u32> {
    use std::io::Read;
    let mut file = std::fs::File::open(CPU_WAKE_LATENCY_DEVICE).ok()?;
    let mut value = [0u8; 4];
    file.read_exact(&mut value).ok()?;
    u32::try_from(i32::from_ne_bytes(value)).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// While held, the kernel's limit (the lowest of every request, so other holders can only
    /// lower it) is at most the one asked for. Where the device cannot be opened (not root),
    /// the refusal is an error, not a panic.
    #[test]
    fn a_held_wake_latency_limit_is_in_force_while_held() {
        match CpuWakeLatency::hold(3) {
            Ok(held) => {
                assert_eq!(held.limit_us(), 3);
                let now = cpu_wake_latency_now_us().expect("readable where writable");
                assert!(now <= 3, "the kernel's limit is {now} µs with 3 µs held");
                // Dropping it ends the request; other holders may keep the limit as low, so
                // that is not asserted.
                drop(held);
            }
            Err(error) => {
                eprintln!("refused here: {error}");
                assert!(matches!(
                    error.kind(),
                    std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::NotFound
                ));
            }
        }
    }

    /// A thread pinned to one CPU (as a pinned parent's children are) can still be moved to
    /// another: the count of CPUs comes from the machine, not from the thread's mask.
    #[test]
    fn a_pinned_thread_can_move_to_another_cpu_and_back_to_all() {
        let cpus = online_cpus();
        assert!(cpus >= 1);
        if cpus < 2 {
            eprintln!("one CPU online: nothing to move between");
            return;
        }
        std::thread::spawn(move || {
            assert!(set_affinity(0), "pinning to CPU 0");
            assert_eq!(allowed_cpus(), vec![0]);
            assert_eq!(
                online_cpus(),
                cpus,
                "the pin must not change the machine's count"
            );
            assert!(set_affinity(1), "moving from CPU 0 to CPU 1");
            assert_eq!(allowed_cpus(), vec![1]);
            assert!(allow_all_cpus());
            assert_eq!(allowed_cpus(), (0..cpus).collect::<Vec<_>>());
        })
        .join()
        .expect("the pinning thread");
    }
}
