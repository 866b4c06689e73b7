//! The sleeping cases of `auv-bench ipc` beside the bus's own (`ipc.rs`):
//!
//! - the bare futex floor: two processes passing a counter through a shared-memory word, each
//!   sleeping in `FUTEX_WAIT` until the other's `FUTEX_WAKE`;
//! - iceoryx2 publish-subscribe woken through each of iceoryx2's own inter-process events, on
//!   the bus's service variant with only the event swapped: its default, a Unix datagram
//!   socket (what the bus used before `auv_runtime::futex_event`), and its semaphore (an
//!   unnamed POSIX semaphore in shared memory: `sem_post`, `sem_wait`).
//!
//! Both sides wait with iceoryx2's blocking wait: a `recvfrom` on the socket, a `sem_wait` on
//! the semaphore. (The loops could not use the semaphore as it is: iceoryx2 0.10 waits on it with
//! a time-out by polling.)

use crate::ipc_sampler::{Sampler, domain};
use auv_runtime::bus_service::BusServiceWith;
use auv_runtime::clock::monotonic_ns;
use auv_runtime::shutdown::Shutdown;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use iceoryx2_cal::event;
use ipc_types::Message;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

/// iceoryx2's default event: a Unix datagram socket per listener, on the bus's service variant.
pub type SocketEventService = BusServiceWith<event::recommended::Ipc>;
/// iceoryx2's semaphore event, on the bus's service variant.
pub type SemaphoreEventService = BusServiceWith<event::SemaphoreShmCountingBitSet>;

/// One direction of the ping-pong: a publisher and the notifier of its event.
struct Sender<S: Service, T: Message> {
    publisher: iceoryx2::port::publisher::Publisher<S, T, ()>,
    notifier: Notifier<S>,
}

impl<S: Service, T: Message> Sender<S, T> {
    /// Copies `message` into shared memory once, sends it and notifies.
    fn send(&self, message: &T) -> anyhow::Result<()> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        sample.payload_mut().write(*message);
        // SAFETY: the line above initialised the whole payload.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        self.notifier
            .notify()
            .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        Ok(())
    }
}

/// The other direction: a subscriber and the listener of its event.
struct Receiver<S: Service, T: Message> {
    subscriber: iceoryx2::port::subscriber::Subscriber<S, T, ()>,
    listener: Listener<S>,
}

struct Ports<S: Service, T: Message> {
    _node: Node<S>,
    tx: Sender<S, T>,
    rx: Receiver<S, T>,
}

/// This side's ports: publishing on `tx`, subscribed to `rx`. `kind` keeps the services of the
/// event variants apart.
fn ports<S: Service, T: Message>(
    owner: u32,
    size: usize,
    kind: &str,
    tx: &str,
    rx: &str,
) -> anyhow::Result<Ports<S, T>> {
    let config = domain(owner).iceoryx_config();
    let node = NodeBuilder::new()
        .name(&NodeName::new(&format!("bench-{kind}-{tx}")).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
    let name = |side: &str| {
        ServiceName::new(&format!("bench/{owner}/{size}/{kind}-{side}"))
            .map_err(|e| anyhow::anyhow!("{e:?}"))
    };
    let open = |side: &str| -> anyhow::Result<_> {
        let pubsub = node
            .service_builder(&name(side)?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(4)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("publish-subscribe {side}: {e:?}"))?;
        let event = node
            .service_builder(&name(side)?)
            .event()
            .event_id_max_value(auv_runtime::bus::EVENT_ID_MAX)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("event {side}: {e:?}"))?;
        Ok((pubsub, event))
    };
    let (tx_pubsub, tx_event) = open(tx)?;
    let (rx_pubsub, rx_event) = open(rx)?;
    let tx = Sender {
        publisher: tx_pubsub
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("publisher: {e:?}"))?,
        notifier: tx_event
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("notifier: {e:?}"))?,
    };
    let rx = Receiver {
        subscriber: rx_pubsub
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))?,
        listener: rx_event
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("listener: {e:?}"))?,
    };
    Ok(Ports {
        _node: node,
        tx,
        rx,
    })
}

/// The measuring side of an other-event case: ping, sleep in the event's blocking wait until
/// the answer.
pub(crate) fn iox_other_event_ping<S: Service, T: Message>(
    sampler: &mut Sampler,
    size: usize,
    kind: &str,
    owner: u32,
) -> anyhow::Result<()> {
    let ports = ports::<S, T>(owner, size, kind, "ping", "pong")?;
    let message = T::default();
    // Until the peer answers, ping every 5 ms and look (the listener is not waited on here:
    // its timed wait polls).
    loop {
        crate::interrupt::check()?;
        ports.tx.send(&message)?;
        std::thread::sleep(std::time::Duration::from_millis(5));
        let mut answered = false;
        while let Ok(Some(_)) = ports.rx.subscriber.receive() {
            answered = true;
        }
        if answered {
            break;
        }
    }
    let _ = ports.rx.listener.try_wait(|_| {});
    let watchdog = Watchdog::start(format!("iceoryx2 + {kind} event"));
    loop {
        let start = monotonic_ns();
        ports.tx.send(&message)?;
        loop {
            if let Some(sample) = ports
                .rx
                .subscriber
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                drop(sample);
                break;
            }
            ports
                .rx
                .listener
                .blocking_wait(|_| {})
                .map_err(|e| anyhow::anyhow!("wait: {e:?}"))?;
        }
        watchdog.progress();
        if !sampler.record(start) {
            break;
        }
    }
    watchdog.finish();
    Ok(())
}

/// The peer: echo each ping (one copy into the answer), sleeping in the blocking wait in
/// between. SIGTERM interrupts the wait (no `SA_RESTART`), and the peer leaves.
pub(crate) fn iox_other_event_pong<S: Service, T: Message>(
    size: usize,
    kind: &str,
    owner: u32,
) -> anyhow::Result<()> {
    let ports = ports::<S, T>(owner, size, kind, "pong", "ping")?;
    let shutdown = Shutdown::install()?;
    while !shutdown.requested() {
        while let Some(ping) = ports
            .rx
            .subscriber
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            ports.tx.send(&ping)?;
        }
        // An interrupted wait is the shutdown request, seen at the loop's top.
        let _ = ports.rx.listener.blocking_wait(|_| {});
    }
    Ok(())
}

/// Exits the process if the measuring side waits for a dead peer: the blocking waits of these
/// cases have no time-out.
struct Watchdog {
    alive: std::sync::Arc<(AtomicBool, AtomicU32)>,
}

/// How long one round trip may take before the case is given up.
const STUCK_AFTER_S: u32 = 10;

impl Watchdog {
    fn start(case: String) -> Self {
        let alive = std::sync::Arc::new((AtomicBool::new(true), AtomicU32::new(0)));
        let watched = alive.clone();
        // Termination signals blocked: they go to the measuring thread and cut its wait short.
        let spawned = auv_runtime::shutdown::spawn_helper(std::thread::Builder::new(), move || {
            let mut last = u32::MAX;
            let mut still = 0;
            while watched.0.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_secs(1));
                let now = watched.1.load(Ordering::Relaxed);
                still = if now == last { still + 1 } else { 0 };
                last = now;
                if still >= STUCK_AFTER_S && watched.0.load(Ordering::Relaxed) {
                    eprintln!(
                        "auv-bench ipc: {case}: no answer from the peer for {STUCK_AFTER_S} s; giving up"
                    );
                    std::process::exit(1);
                }
            }
        });
        if let Err(e) = spawned {
            eprintln!("auv-bench ipc: {e}: no watchdog for this case");
        }
        Self { alive }
    }

    fn progress(&self) {
        self.alive.1.fetch_add(1, Ordering::Relaxed);
    }

    fn finish(self) {
        self.alive.0.store(false, Ordering::Relaxed);
    }
}

/// The two futex words of the bare floor, each on its own cache line, in a shared mapping.
#[repr(C, align(64))]
struct Word(AtomicU32);

#[repr(C)]
struct FutexPair {
    /// Written by the measuring side, waited on by the peer.
    ping: Word,
    /// Written by the peer, waited on by the measuring side.
    pong: Word,
}

fn futex_path(owner: u32) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("/dev/shm/auv-bench-{owner}-futex"))
}

/// Maps the shared words (creating the file when `create`).
fn map_pair(owner: u32, create: bool) -> anyhow::Result<&'static FutexPair> {
    use std::os::fd::AsRawFd;
    let path = futex_path(owner);
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(create)
        .truncate(create)
        .open(&path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let len = core::mem::size_of::<FutexPair>();
    file.set_len(len as u64)?;
    // SAFETY: a shared read-write mapping of a file of `len` bytes; the mapping outlives the
    // file handle and is never unmapped (the process ends with the case).
    let addr = unsafe {
        libc::mmap(
            core::ptr::null_mut(),
            len,
            libc::PROT_READ | libc::PROT_WRITE,
            libc::MAP_SHARED,
            file.as_raw_fd(),
            0,
        )
    };
    if addr == libc::MAP_FAILED {
        return Err(std::io::Error::last_os_error().into());
    }
    // SAFETY: page-aligned, zero-filled, `len` bytes: two atomics of value 0.
    Ok(unsafe { &*addr.cast::<FutexPair>() })
}

/// `FUTEX_WAIT` (shared, not private: the word is in another process's mapping too) while
/// `word` holds `value`, for at most `timeout_ns`.
fn futex_wait(word: &AtomicU32, value: u32, timeout_ns: u64) {
    let timeout = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a futex wait on a valid, aligned u32 with a valid relative timespec.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            value,
            &timeout as *const libc::timespec,
        )
    };
}

/// `FUTEX_WAKE` of one waiter on `word`.
fn futex_wake(word: &AtomicU32) {
    // SAFETY: a futex wake on a valid, aligned u32.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, 1) };
}

/// Creates the shared words for a futex case of this process (before its peer starts).
pub(crate) fn futex_create(owner: u32) -> anyhow::Result<()> {
    map_pair(owner, true).map(|_| ())
}

pub(crate) fn futex_remove(owner: u32) {
    let _ = std::fs::remove_file(futex_path(owner));
}

/// The measuring side of the futex floor: store the next count, wake, sleep until the peer
/// stores it back.
pub(crate) fn futex_ping(sampler: &mut Sampler, owner: u32) -> anyhow::Result<()> {
    let pair = map_pair(owner, false)?;
    let mut count = 0u32;
    loop {
        count = count.wrapping_add(1);
        let start = monotonic_ns();
        pair.ping.0.store(count, Ordering::Release);
        futex_wake(&pair.ping.0);
        loop {
            let seen = pair.pong.0.load(Ordering::Acquire);
            if seen == count {
                break;
            }
            futex_wait(&pair.pong.0, seen, 100_000_000);
            crate::interrupt::check()?;
            // The peer starts after this side, so the first ping may wait a while for it.
            if monotonic_ns().saturating_sub(start) > 10_000_000_000 {
                anyhow::bail!("futex floor: no answer from the peer for 10 s");
            }
        }
        if !sampler.record(start) {
            return Ok(());
        }
    }
}

/// The peer of the futex floor: sleep until the count moves, store it back, wake.
pub(crate) fn futex_pong(owner: u32) -> anyhow::Result<()> {
    let pair = map_pair(owner, false)?;
    let shutdown = Shutdown::install()?;
    let mut last = 0u32;
    while !shutdown.requested() {
        let seen = pair.ping.0.load(Ordering::Acquire);
        if seen == last {
            futex_wait(&pair.ping.0, seen, 100_000_000);
            continue;
        }
        last = seen;
        pair.pong.0.store(seen, Ordering::Release);
        futex_wake(&pair.pong.0);
    }
    Ok(())
}
