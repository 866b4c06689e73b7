//! `auv-bench ipc`: one-way latency (round trip / 2) of a message between two processes (or two
//! threads), ping-pong, for a small message, 1 KiB and 64 KiB, over iceoryx2 and the transports
//! a user would pick instead, next to the floors of the machine.
//!
//! The peer is this same binary (`auv-bench ipc-peer CASE SIZE`), started as a child process.

use crate::ipc_sampler::{QOS, Sampler, WARM_UP_MAX_NS, WARM_UP_ROUND_TRIPS, domain};
use crate::report::{self, Row};
use crate::stack::Stopped;
use auv_runtime::clock::monotonic_ns;
use auv_runtime::rt::{self, RtRequest};
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Publisher, Received, Subscriber};
use ipc_types::{Header, Message, Topic, ZeroCopySend};
use std::io::{Read, Write};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A payload of `N` bytes behind the common header.
macro_rules! payload {
    ($name:ident, $type_name:literal, $bytes:expr) => {
        #[derive(Debug, Clone, Copy, ZeroCopySend)]
        #[type_name($type_name)]
        #[repr(C)]
        pub struct $name {
            pub header: Header,
            pub data: [u8; $bytes],
        }
        impl Default for $name {
            fn default() -> Self {
                Self {
                    header: Header::default(),
                    data: [0; $bytes],
                }
            }
        }
        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                self.header.serialize(s)
            }
        }
        /// The header only (the payload bytes are not part of the JSON form).
        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                Ok(Self {
                    header: Header::deserialize(d)?,
                    ..Self::default()
                })
            }
        }
        impl Message for $name {
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

payload!(Small, "auv::bench::Small@1", 24);
payload!(OneKiB, "auv::bench::OneKiB@1", 1024 - 40);
payload!(SixtyFourKiB, "auv::bench::SixtyFourKiB@1", 65536 - 40);

/// The transports measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Case {
    Iox2Polling,
    /// iceoryx2 used directly, without the bus (`ipc_direct`), the receiver polling.
    Iox2DirectPolling,
    /// Both sides spin on a non-blocking `recv`: the sockets polled the way iceoryx2 is.
    UnixDatagramPolling,
    UdpPolling,
    Iox2Event,
    /// iceoryx2 woken through its own default event, a Unix datagram socket (`ipc_wakes`).
    Iox2SocketEvent,
    /// iceoryx2 woken through its own semaphore event (`ipc_wakes`).
    Iox2SemaphoreEvent,
    UnixDatagram,
    Udp,
    /// Zenoh peer-to-peer over TCP loopback (cargo feature `zenoh`).
    #[cfg(feature = "zenoh")]
    Zenoh,
    Pipe,
    FutexWake,
}

impl Case {
    pub const ALL: &[Case] = &[
        Case::Iox2Polling,
        Case::Iox2DirectPolling,
        Case::UnixDatagramPolling,
        Case::UdpPolling,
        Case::Iox2Event,
        Case::Iox2SocketEvent,
        Case::Iox2SemaphoreEvent,
        Case::UnixDatagram,
        Case::Udp,
        #[cfg(feature = "zenoh")]
        Case::Zenoh,
        Case::Pipe,
        Case::FutexWake,
    ];

    fn name(self) -> &'static str {
        match self {
            Case::Iox2Polling => "iox2-polling",
            Case::Iox2DirectPolling => "iox2-direct-polling",
            Case::UnixDatagramPolling => "uds-dgram-polling",
            Case::UdpPolling => "udp-loopback-polling",
            Case::Iox2Event => "iox2-event",
            Case::Iox2SocketEvent => "iox2-socket-event",
            Case::Iox2SemaphoreEvent => "iox2-semaphore-event",
            Case::UnixDatagram => "uds-dgram",
            Case::Udp => "udp-loopback",
            #[cfg(feature = "zenoh")]
            Case::Zenoh => "zenoh-tcp",
            Case::Pipe => "pipe-wake",
            Case::FutexWake => "futex-wake",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    fn label(self) -> &'static str {
        match self {
            Case::Iox2Polling => "iceoryx2 pub-sub, receiver polling",
            Case::Iox2DirectPolling => {
                "iceoryx2 pub-sub used directly (its own service, no bus), receiver polling"
            }
            Case::UnixDatagramPolling => "Unix datagram socket, receiver polling",
            Case::UdpPolling => "UDP loopback, receiver polling",
            Case::Iox2Event => "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping",
            Case::Iox2SocketEvent => {
                "iceoryx2 pub-sub + iceoryx2's socket event, receiver sleeping"
            }
            Case::Iox2SemaphoreEvent => {
                "iceoryx2 pub-sub + iceoryx2's semaphore event, receiver sleeping"
            }
            Case::UnixDatagram => "Unix datagram socket (blocking)",
            Case::Udp => "UDP loopback (blocking)",
            #[cfg(feature = "zenoh")]
            Case::Zenoh => "Zenoh peer-to-peer, TCP loopback (blocking)",
            Case::Pipe => "floor: pipe wake, 1 byte (sleeping)",
            Case::FutexWake => "floor: futex wake, shared word (sleeping)",
        }
    }

    /// Whether the receivers spin instead of sleeping (these cases get a time budget: on a
    /// machine whose CPUs take turns, every hand-over costs a time slice).
    pub fn polls(self) -> bool {
        matches!(
            self,
            Case::Iox2Polling
                | Case::Iox2DirectPolling
                | Case::UnixDatagramPolling
                | Case::UdpPolling
        )
    }
}

/// `recv` until a datagram arrives: blocks on a blocking socket, spins on a non-blocking one.
/// A termination signal ends either wait with `ErrorKind::Interrupted` (the blocking one through
/// `EINTR`: the handlers have no `SA_RESTART`).
/// Round trips over a socket, `message` out and its echo into `buffer`, until `sampler` has
/// its samples.
fn ping_socket(
    sampler: &mut Sampler,
    message: &[u8],
    buffer: &mut [u8],
    send: impl Fn(&[u8]) -> std::io::Result<usize>,
    mut recv: impl FnMut(&mut [u8]) -> std::io::Result<usize>,
) -> std::io::Result<()> {
    loop {
        let start = monotonic_ns();
        send(message)?;
        recv_spinning(&mut recv, buffer)?;
        if !sampler.record(start) {
            return Ok(());
        }
    }
}

fn recv_spinning(
    mut recv: impl FnMut(&mut [u8]) -> std::io::Result<usize>,
    buffer: &mut [u8],
) -> std::io::Result<usize> {
    loop {
        match recv(buffer) {
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if crate::interrupt::requested() {
                    return Err(std::io::ErrorKind::Interrupted.into());
                }
                std::hint::spin_loop()
            }
            other => return other,
        }
    }
}

fn topics<T>(size: usize, pid: u32) -> (Topic<T>, Topic<T>) {
    // Leaked once per case: topic names are 'static in the table's type.
    let ping: &'static str = Box::leak(format!("bench/{pid}/{size}/ping").into_boxed_str());
    let pong: &'static str = Box::leak(format!("bench/{pid}/{size}/pong").into_boxed_str());
    (Topic::new(ping, QOS), Topic::new(pong, QOS))
}

/// Pins the calling thread to `cpu` where the machine has two or more CPUs. True if it now
/// runs there only (or there is one CPU); otherwise says so on stderr, since the figures
/// would then be of one CPU taking turns.
fn pin(cpu: usize) -> bool {
    if rt::online_cpus() < 2 {
        return true;
    }
    let _ = rt::apply(&RtRequest {
        cpu: Some(cpu),
        ..RtRequest::default()
    });
    let allowed = rt::allowed_cpus();
    if allowed != [cpu] {
        eprintln!("# could not pin to CPU {cpu}: this thread may run on CPUs {allowed:?}");
        return false;
    }
    true
}

/// Whether the peer process `child` runs on `cpu` only, as it asked (one CPU: true).
fn peer_placed(child: &Child, cpu: usize) -> bool {
    if rt::online_cpus() < 2 {
        return true;
    }
    let cpus = rt::allowed_cpus_of(child.id() as libc::pid_t);
    if cpus != [cpu] {
        eprintln!("# the peer process runs on CPUs {cpus:?}, not on CPU {cpu} only");
    }
    cpus == [cpu]
}

/// A subscriber for `sleep`ing on its event, or a polling one (no listener: a publish then
/// costs no notification, which a spinning receiver does not read).
fn subscribe<T: Message>(bus: &Bus, topic: Topic<T>, sleep: bool) -> Subscriber<T> {
    if sleep {
        bus.subscriber(topic).expect("subscriber")
    } else {
        bus.polling_subscriber(topic).expect("subscriber")
    }
}

/// Waits on the subscriber: spinning, or sleeping on its event. `None` once shutdown was
/// requested.
fn receive<T: Message>(
    sub: &Subscriber<T>,
    sleep: bool,
    shutdown: Option<&Shutdown>,
) -> Option<Received<T>> {
    loop {
        if let Ok(Some(sample)) = sub.receive() {
            return Some(sample);
        }
        if shutdown.is_some_and(Shutdown::requested) {
            return None;
        }
        if sleep {
            let _ = sub.wait(100_000_000);
        } else {
            std::hint::spin_loop();
        }
    }
}

fn iox_ping<T: Message>(sampler: &mut Sampler, size: usize, sleep: bool, peer: u32) {
    let bus = Bus::open(&domain(peer), "bench-ping").expect("bus");
    let (ping, pong) = topics::<T>(size, peer);
    let mut publisher: Publisher<T> = bus.publisher(ping).expect("publisher");
    let subscriber = subscribe(&bus, pong, sleep);
    // Made once, as the sockets' message is; each publish copies it into shared memory once.
    let message = T::default();
    // Wait for the peer: it answers the first pings once connected.
    loop {
        if crate::interrupt::requested() {
            return;
        }
        publisher.publish(&message).expect("publish");
        std::thread::sleep(std::time::Duration::from_millis(5));
        if subscriber.latest().ok().flatten().is_some() {
            break;
        }
    }
    loop {
        sampler.before_round_trip();
        let start = monotonic_ns();
        publisher.publish(&message).expect("publish");
        // None: a termination signal (the peer may be gone with it).
        if receive(&subscriber, sleep, crate::interrupt::handle()).is_none()
            || !sampler.record(start)
        {
            return;
        }
    }
}

fn iox_pong<T: Message>(size: usize, sleep: bool, owner: u32) {
    let bus = Bus::open(&domain(owner), "bench-pong").expect("bus");
    let (ping, pong) = topics::<T>(size, owner);
    let subscriber = subscribe(&bus, ping, sleep);
    let mut publisher: Publisher<T> = bus.publisher(pong).expect("publisher");
    // Exit cleanly on SIGTERM so nothing is left in shared memory.
    let shutdown = Shutdown::install().expect("signal handlers");
    // Echoes each ping, read in place: one copy into the answer, as the sockets' peer sends
    // back the buffer it received.
    while let Some(ping) = receive(&subscriber, sleep, Some(&shutdown)) {
        if publisher.publish(&*ping).is_err() {
            return;
        }
    }
}

/// The peer side, in the child process.
pub fn peer(case: Case, size: usize, owner: u32, cpu: usize) -> anyhow::Result<()> {
    let _ = pin(cpu);
    let sleep = case == Case::Iox2Event;
    match case {
        Case::Iox2Polling | Case::Iox2Event => match size {
            s if s <= 64 => iox_pong::<Small>(size, sleep, owner),
            s if s <= 1024 => iox_pong::<OneKiB>(size, sleep, owner),
            _ => iox_pong::<SixtyFourKiB>(size, sleep, owner),
        },
        Case::Iox2DirectPolling => match size {
            s if s <= 64 => crate::ipc_direct::pong::<Small>(size, owner)?,
            s if s <= 1024 => crate::ipc_direct::pong::<OneKiB>(size, owner)?,
            _ => crate::ipc_direct::pong::<SixtyFourKiB>(size, owner)?,
        },
        Case::UnixDatagram | Case::UnixDatagramPolling => {
            let socket = std::os::unix::net::UnixDatagram::bind(socket_path(owner, "pong"))?;
            socket.connect(socket_path(owner, "ping"))?;
            socket.set_nonblocking(case.polls())?;
            let mut buffer = vec![0u8; size.max(1)];
            loop {
                let n = recv_spinning(|b| socket.recv(b), &mut buffer)?;
                socket.send(&buffer[..n])?;
            }
        }
        Case::Udp | Case::UdpPolling => {
            let socket = std::net::UdpSocket::bind(("127.0.0.1", udp_port(owner, 1)))?;
            socket.connect(("127.0.0.1", udp_port(owner, 0)))?;
            socket.set_nonblocking(case.polls())?;
            let mut buffer = vec![0u8; size.max(1)];
            loop {
                let n = recv_spinning(|b| socket.recv(b), &mut buffer)?;
                socket.send(&buffer[..n])?;
            }
        }
        Case::Iox2SocketEvent => {
            other_event_pong::<crate::ipc_wakes::SocketEventService>(size, "socket", owner)?
        }
        Case::Iox2SemaphoreEvent => {
            other_event_pong::<crate::ipc_wakes::SemaphoreEventService>(size, "semaphore", owner)?
        }
        Case::FutexWake => crate::ipc_wakes::futex_pong(owner)?,
        #[cfg(feature = "zenoh")]
        Case::Zenoh => crate::ipc_zenoh::pong(size, owner)?,
        Case::Pipe => {
            let mut input = std::io::stdin().lock();
            let mut output = std::io::stdout().lock();
            let mut byte = [0u8; 1];
            while input.read_exact(&mut byte).is_ok() {
                output.write_all(&byte)?;
                output.flush()?;
            }
        }
    }
    Ok(())
}

fn socket_path(owner: u32, side: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("auv-bench-{owner}-{side}.sock"))
}

fn udp_port(owner: u32, side: u16) -> u16 {
    40_000 + (owner % 10_000) as u16 * 2 + side
}

/// The peer process of `case`, stopped with SIGTERM and waited for when the guard is dropped,
/// on every way out of a case.
fn spawn_peer(case: Case, size: usize, piped: bool, cpu: usize) -> std::io::Result<Stopped> {
    let mut command = Command::new(std::env::current_exe()?);
    command
        .args([
            "ipc-peer",
            case.name(),
            &size.to_string(),
            &std::process::id().to_string(),
            "--cpu",
            &cpu.to_string(),
        ])
        .stderr(Stdio::inherit());
    if piped {
        command.stdin(Stdio::piped()).stdout(Stdio::piped());
    }
    command.spawn().map(|child| Stopped(child, libc::SIGTERM))
}

/// One bare iceoryx2 event hop (128 B, the receiver sleeping), this thread on `our_cpu` and
/// the peer process on `peer_cpu`: the baseline of the end-to-end chain. With `flush_bytes`,
/// that much memory is written before each round trip ([`Sampler::flushing`]). Leaves this
/// thread free to run on every CPU again. The flag says whether both ran where they were
/// pinned.
pub(crate) fn event_hop(
    round_trips: u64,
    our_cpu: usize,
    peer_cpu: usize,
    flush_bytes: usize,
) -> anyhow::Result<(hdrhistogram::Histogram<u64>, bool)> {
    let placed = pin(our_cpu);
    let sampler = Sampler::new(round_trips, None).flushing(flush_bytes);
    let measured = measure_with(Case::Iox2Event, 128, sampler, peer_cpu);
    rt::allow_all_cpus();
    let sampler = measured?;
    Ok((sampler.h, placed && sampler.placed))
}

/// Twice the largest CPU cache this machine reports (sysfs), at least 8 MiB; 64 MiB when it
/// reports none: enough written memory to leave every cache cold.
pub(crate) fn cache_flush_bytes() -> usize {
    let largest = (0..8)
        .filter_map(|index| {
            std::fs::read_to_string(format!(
                "/sys/devices/system/cpu/cpu0/cache/index{index}/size"
            ))
            .ok()
        })
        .filter_map(|size| cache_size_bytes(&size))
        .max();
    largest.map_or(64 << 20, |bytes| (2 * bytes).max(8 << 20))
}

/// A sysfs cache size (`32768K`, `1M`, `512`) in bytes.
fn cache_size_bytes(text: &str) -> Option<usize> {
    let text = text.trim();
    let (digits, unit) = match text.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((at, _)) => text.split_at(at),
        None => (text, ""),
    };
    let scale = match unit {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        _ => return None,
    };
    digits.parse::<usize>().ok()?.checked_mul(scale)
}

/// One case: `round_trips` after the warm-up, or fewer where `budget_ns` runs out first.
pub(crate) fn measure_within(
    case: Case,
    size: usize,
    round_trips: u64,
    budget_ns: Option<u64>,
    peer_cpu: usize,
) -> anyhow::Result<Sampler> {
    measure_with(case, size, Sampler::new(round_trips, budget_ns), peer_cpu)
}

/// One case, timed by `sampler`.
fn measure_with(
    case: Case,
    size: usize,
    mut sampler: Sampler,
    peer_cpu: usize,
) -> anyhow::Result<Sampler> {
    let me = std::process::id();
    match case {
        Case::Iox2Polling | Case::Iox2Event => {
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let sleep = case == Case::Iox2Event;
            match size {
                s if s <= 64 => iox_ping::<Small>(&mut sampler, size, sleep, me),
                s if s <= 1024 => iox_ping::<OneKiB>(&mut sampler, size, sleep, me),
                _ => iox_ping::<SixtyFourKiB>(&mut sampler, size, sleep, me),
            }
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
        }
        Case::Iox2DirectPolling => {
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let measured = match size {
                s if s <= 64 => crate::ipc_direct::ping::<Small>(&mut sampler, size, me),
                s if s <= 1024 => crate::ipc_direct::ping::<OneKiB>(&mut sampler, size, me),
                _ => crate::ipc_direct::ping::<SixtyFourKiB>(&mut sampler, size, me),
            };
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
            measured?;
        }
        Case::UnixDatagram | Case::UnixDatagramPolling => {
            let _ = std::fs::remove_file(socket_path(me, "ping"));
            let _ = std::fs::remove_file(socket_path(me, "pong"));
            let socket = std::os::unix::net::UnixDatagram::bind(socket_path(me, "ping"))?;
            let child = spawn_peer(case, size, false, peer_cpu)?;
            while socket.connect(socket_path(me, "pong")).is_err() {
                crate::interrupt::check()?;
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            socket.set_nonblocking(case.polls())?;
            let message = vec![7u8; size];
            let mut buffer = vec![0u8; size];
            ping_socket(
                &mut sampler,
                &message,
                &mut buffer,
                |m| socket.send(m),
                |b| socket.recv(b),
            )?;
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
            let _ = std::fs::remove_file(socket_path(me, "ping"));
            let _ = std::fs::remove_file(socket_path(me, "pong"));
        }
        Case::Udp | Case::UdpPolling => {
            let socket = std::net::UdpSocket::bind(("127.0.0.1", udp_port(me, 0)))?;
            socket.connect(("127.0.0.1", udp_port(me, 1)))?;
            socket.set_read_timeout(Some(std::time::Duration::from_millis(200)))?;
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let message = vec![7u8; size];
            let mut buffer = vec![0u8; size];
            // The peer binds shortly after start; retry until it echoes.
            loop {
                crate::interrupt::check()?;
                socket.send(&message).ok();
                if socket.recv(&mut buffer).is_ok() {
                    break;
                }
            }
            socket.set_read_timeout(None)?;
            socket.set_nonblocking(case.polls())?;
            ping_socket(
                &mut sampler,
                &message,
                &mut buffer,
                |m| socket.send(m),
                |b| socket.recv(b),
            )?;
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
        }
        Case::Iox2SocketEvent | Case::Iox2SemaphoreEvent => {
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let measured = if case == Case::Iox2SocketEvent {
                other_event_ping::<crate::ipc_wakes::SocketEventService>(
                    &mut sampler,
                    size,
                    "socket",
                    me,
                )
            } else {
                other_event_ping::<crate::ipc_wakes::SemaphoreEventService>(
                    &mut sampler,
                    size,
                    "semaphore",
                    me,
                )
            };
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
            measured?;
        }
        Case::FutexWake => {
            crate::ipc_wakes::futex_create(me)?;
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let measured = crate::ipc_wakes::futex_ping(&mut sampler, me);
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
            crate::ipc_wakes::futex_remove(me);
            measured?;
        }
        #[cfg(feature = "zenoh")]
        Case::Zenoh => {
            let child = spawn_peer(case, size, false, peer_cpu)?;
            let measured = crate::ipc_zenoh::ping(sampler.round_trips, size, me);
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
            sampler.h = measured?;
        }
        Case::Pipe => {
            let mut child = spawn_peer(case, size, true, peer_cpu)?;
            let mut to_peer = child.0.stdin.take().expect("piped stdin");
            let mut from_peer = child.0.stdout.take().expect("piped stdout");
            let mut byte = [1u8; 1];
            loop {
                let start = monotonic_ns();
                to_peer.write_all(&byte)?;
                from_peer.read_exact(&mut byte)?;
                if !sampler.record(start) {
                    break;
                }
            }
            drop(to_peer);
            sampler.placed &= peer_placed(&child.0, peer_cpu);
            drop(child);
        }
    }
    Ok(sampler)
}

/// `ipc_wakes::iox_other_event_ping` with the message type of `size`'s class.
fn other_event_ping<S: iceoryx2::service::Service>(
    sampler: &mut Sampler,
    size: usize,
    kind: &str,
    me: u32,
) -> anyhow::Result<()> {
    use crate::ipc_wakes::iox_other_event_ping as ping;
    match size {
        s if s <= 64 => ping::<S, Small>(sampler, size, kind, me),
        s if s <= 1024 => ping::<S, OneKiB>(sampler, size, kind, me),
        _ => ping::<S, SixtyFourKiB>(sampler, size, kind, me),
    }
}

/// `ipc_wakes::iox_other_event_pong` with the message type of `size`'s class.
fn other_event_pong<S: iceoryx2::service::Service>(
    size: usize,
    kind: &str,
    owner: u32,
) -> anyhow::Result<()> {
    use crate::ipc_wakes::iox_other_event_pong as pong;
    match size {
        s if s <= 64 => pong::<S, Small>(size, kind, owner),
        s if s <= 1024 => pong::<S, OneKiB>(size, kind, owner),
        _ => pong::<S, SixtyFourKiB>(size, kind, owner),
    }
}

/// Two threads of one process: a crossbeam channel each way. A receiver spins a while before
/// it parks, so a ping-pong this fast mostly never sleeps: it is set against the polling floor.
fn crossbeam_case(round_trips: u64) -> Sampler {
    let (to_peer, peer_in) = crossbeam::channel::bounded::<u64>(1);
    let (peer_out, from_peer) = crossbeam::channel::bounded::<u64>(1);
    let peer = std::thread::spawn(move || {
        let placed = pin(0);
        while let Ok(v) = peer_in.recv() {
            if peer_out.send(v).is_err() {
                break;
            }
        }
        placed
    });
    let mut sampler = Sampler::new(round_trips, None);
    for i in 0.. {
        let start = monotonic_ns();
        to_peer.send(i).expect("peer alive");
        from_peer.recv().expect("peer alive");
        if !sampler.record(start) {
            break;
        }
    }
    drop(to_peer);
    sampler.placed &= peer.join().unwrap_or(false);
    sampler
}

/// The polling floor: two threads passing a counter through one cache line. The value
/// `u64::MAX` tells the peer to stop.
fn cache_line_case(round_trips: u64, budget_ns: Option<u64>) -> Sampler {
    #[repr(align(64))]
    struct Line(AtomicU64);
    let line = Arc::new(Line(AtomicU64::new(0)));
    let peer_line = line.clone();
    let peer = std::thread::spawn(move || {
        let placed = pin(0);
        let mut expect = 1;
        loop {
            let seen = loop {
                let seen = peer_line.0.load(Ordering::Acquire);
                if seen == expect || seen == u64::MAX {
                    break seen;
                }
                std::hint::spin_loop();
            };
            if seen == u64::MAX {
                return placed;
            }
            peer_line.0.store(expect + 1, Ordering::Release);
            expect += 2;
        }
    });
    let mut sampler = Sampler::new(round_trips, budget_ns);
    let mut value = 0;
    loop {
        let start = monotonic_ns();
        line.0.store(value + 1, Ordering::Release);
        while line.0.load(Ordering::Acquire) != value + 2 {
            std::hint::spin_loop();
        }
        value += 2;
        if !sampler.record(start) {
            break;
        }
    }
    line.0.store(u64::MAX, Ordering::Release);
    sampler.placed &= peer.join().unwrap_or(false);
    sampler
}

/// Prints and keeps one case's row; says so where its time budget ended it early or a side
/// did not run where it was pinned (its label goes to `misplaced`).
fn push_row(
    rows: &mut Vec<Row>,
    misplaced: &mut Vec<String>,
    label: String,
    sampler: &Sampler,
    budget_ns: Option<u64>,
) {
    let row = Row::from_histogram(label, &sampler.h, None);
    report::print_row(&row);
    if sampler.stopped_by_budget {
        println!(
            "#   (stopped by its {:.0} s budget after {} round trips: one hand-over takes {:.0} µs here)",
            budget_ns.unwrap_or(0) as f64 / 1e9,
            row.samples,
            row.p50_us
        );
    }
    if !sampler.placed {
        println!("#   (a side did not run on the CPU it was pinned to)");
        misplaced.push(row.case.clone());
    }
    rows.push(row);
}

/// The rows of `run`, and where its two sides ran.
pub struct IpcRun {
    pub rows: Vec<Row>,
    /// The placement asked for, and whether every case ran so (checked after each).
    pub placement: String,
}

/// The names of the two in-process cases, beside [`Case`]'s, for [`run`]'s filter.
const CROSSBEAM: &str = "crossbeam";
const CACHE_LINE: &str = "cache-line";

/// Blocks in which a size's polled cases and the cache-line floor take turns, each block a
/// tenth of their round trips. Where the host runs the two vCPUs changes within a run (a
/// polled case's p99 and the cache line's move together by several times): in turns, each
/// case and its floor see the same placements, and the ratio between them holds what the
/// transport adds, not when each was measured.
pub const POLLED_BLOCKS: u64 = 10;

/// One of the turns of [`polled_in_turns`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Polled {
    Case(Case),
    CacheLine,
}

/// The floor's row beside the polled cases of `size` (it passes an 8-byte counter, so the
/// label carries no payload size).
pub fn cache_line_label(size: usize) -> String {
    format!("floor: shared cache line, two threads polling (beside the {size} B cases)")
}

/// The size measured for `case` at `size` and its row's label: UDP carries at most 65,507
/// bytes, so it measures that instead of 64 KiB.
fn labelled(case: Case, size: usize) -> (usize, String) {
    if matches!(case, Case::Udp | Case::UdpPolling) && size > 65_507 {
        (65_507, format!("{} (65507 B)", case.label()))
    } else {
        (size, format!("{}, {} B", case.label(), size))
    }
}

/// `round_trips` of each of `turns` at `size`, in [`POLLED_BLOCKS`] blocks taken in turn (each
/// case's peer started anew per block, its warm-up discarded); `budget_ns` per case, shared
/// out among its blocks.
fn polled_in_turns(
    turns: &[Polled],
    size: usize,
    round_trips: u64,
    budget_ns: Option<u64>,
) -> anyhow::Result<Vec<Sampler>> {
    let mut merged: Vec<Sampler> = turns
        .iter()
        .map(|_| Sampler::new(round_trips, budget_ns))
        .collect();
    let per_block = round_trips.div_ceil(POLLED_BLOCKS).max(1);
    let block_budget_ns = budget_ns.map(|b| b / POLLED_BLOCKS);
    for _ in 0..POLLED_BLOCKS {
        for (turn, total) in turns.iter().zip(&mut merged) {
            let left = round_trips.saturating_sub(total.h.len());
            if left == 0 {
                continue;
            }
            let block = match *turn {
                Polled::Case(case) => measure_within(
                    case,
                    labelled(case, size).0,
                    per_block.min(left),
                    block_budget_ns,
                    0,
                )?,
                Polled::CacheLine => cache_line_case(per_block.min(left), block_budget_ns),
            };
            crate::interrupt::check()?;
            total.absorb(&block)?;
        }
    }
    Ok(merged)
}

/// Every case name [`run`] accepts in its filter.
pub fn case_names() -> Vec<&'static str> {
    Case::ALL
        .iter()
        .map(|c| c.name())
        .chain([CROSSBEAM, CACHE_LINE])
        .collect()
}

/// Every case (or those named in `only`, when it is not empty) for every size. Polling cases
/// stop after `polling_budget_s` seconds each if their round trips take longer (where the two
/// sides cannot run at once, each hand-over costs a time slice). Per size, the polled cases and
/// the cache-line floor run first, in turns ([`POLLED_BLOCKS`]), then the others one by one.
pub fn run(
    round_trips: u64,
    sizes: &[usize],
    polling_budget_s: f64,
    only: &[String],
) -> anyhow::Result<IpcRun> {
    let known = case_names();
    if let Some(unknown) = only.iter().find(|name| !known.contains(&name.as_str())) {
        anyhow::bail!(
            "ipc: no case named {unknown:?}; the cases are {}",
            known.join(", ")
        );
    }
    let wanted = |name: &str| only.is_empty() || only.iter().any(|n| n == name);
    let cpus = rt::online_cpus();
    let budget_ns = Some((polling_budget_s.max(0.0) * 1e9) as u64);
    println!(
        "# auv-bench ipc: one-way latency = round trip / 2, {round_trips} round trips per case after a warm-up of {WARM_UP_ROUND_TRIPS} (at most {} s); polling cases at most {polling_budget_s} s each, in {POLLED_BLOCKS} blocks taken in turns with the cache-line floor; {}",
        WARM_UP_MAX_NS / 1_000_000_000,
        if cpus >= 2 {
            "sender on CPU 1, receiver on CPU 0"
        } else {
            "one CPU: nothing pinned"
        }
    );
    println!("# {}", crate::report::machine_load());
    let mut misplaced = Vec::new();
    if !pin(1) {
        misplaced.push("the measuring side".to_owned());
    }
    let mut rows = Vec::new();
    report::print_header();
    for &size in sizes {
        // The polled cases and their floor, in turns.
        let mut turns: Vec<Polled> = Case::ALL
            .iter()
            .copied()
            .filter(|case| case.polls() && wanted(case.name()))
            .map(Polled::Case)
            .collect();
        if wanted(CACHE_LINE) {
            turns.push(Polled::CacheLine);
        }
        let samplers = polled_in_turns(&turns, size, round_trips, budget_ns)?;
        for (turn, sampler) in turns.iter().zip(&samplers) {
            let label = match turn {
                Polled::Case(case) => labelled(*case, size).1,
                Polled::CacheLine => cache_line_label(size),
            };
            push_row(&mut rows, &mut misplaced, label, sampler, budget_ns);
        }
        for &case in Case::ALL {
            if case.polls()
                || (matches!(case, Case::Pipe | Case::FutexWake) && size != sizes[0])
                || !wanted(case.name())
            {
                continue;
            }
            let (measured_size, label) = labelled(case, size);
            let sampler = measure_within(case, measured_size, round_trips, None, 0)?;
            crate::interrupt::check()?;
            push_row(&mut rows, &mut misplaced, label, &sampler, None);
        }
        if size == sizes[0] && wanted(CROSSBEAM) {
            let sampler = crossbeam_case(round_trips);
            crate::interrupt::check()?;
            push_row(
                &mut rows,
                &mut misplaced,
                "crossbeam channel, two threads (spins, then parks)".into(),
                &sampler,
                None,
            );
        }
    }
    let _ = domain(std::process::id()).remove_dead_nodes();
    // The cases beside the bus's (other events, iceoryx2 used directly) open nodes of their
    // own, not through a `Bus`, which would have removed it.
    domain(std::process::id()).remove_global_segment_if_idle();
    // What runs after this (the e2e stack, other benches' peers) must not inherit the pin.
    rt::allow_all_cpus();
    let placement = if cpus < 2 {
        "ipc: one CPU, nothing pinned".to_owned()
    } else if misplaced.is_empty() {
        "ipc: measuring side on CPU 1, every peer (process or thread) on CPU 0, checked after each case".to_owned()
    } else {
        format!(
            "ipc: measuring side on CPU 1 and peers on CPU 0 asked, NOT as asked in: {}",
            misplaced.join("; ")
        )
    };
    println!("# {placement}");
    Ok(IpcRun { rows, placement })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sysfs_cache_sizes_read_in_bytes() {
        assert_eq!(cache_size_bytes("32768K\n"), Some(32 << 20));
        assert_eq!(cache_size_bytes("1M"), Some(1 << 20));
        assert_eq!(cache_size_bytes("512"), Some(512));
        assert_eq!(cache_size_bytes("12 KiB"), None);
        assert_eq!(cache_size_bytes(""), None);
    }

    #[test]
    fn a_case_measured_in_blocks_adds_their_round_trips_and_keeps_their_flags() {
        let block = |values: &[u64], by_budget: bool, placed: bool| {
            let mut sampler = Sampler::new(values.len() as u64, None);
            for &v in values {
                sampler.h.record(v).unwrap();
            }
            sampler.stopped_by_budget = by_budget;
            sampler.placed = placed;
            sampler
        };
        let mut total = Sampler::new(5, None);
        total.absorb(&block(&[1000, 2000], false, true)).unwrap();
        assert!(!total.stopped_by_budget && total.placed);
        total
            .absorb(&block(&[3000, 4000, 900_000], true, false))
            .unwrap();
        assert_eq!(total.h.len(), 5);
        let median = total.h.value_at_quantile(0.5);
        assert!(total.h.equivalent(median, 3000), "{median}");
        assert!(total.h.max() >= 900_000);
        assert!(total.stopped_by_budget, "one block stopped by its budget");
        assert!(!total.placed, "one block ran where it was not pinned");
    }

    #[test]
    fn the_cache_line_floor_beside_a_size_carries_no_payload_size() {
        let label = cache_line_label(1024);
        assert!(
            label.contains("1024 B") && !label.ends_with(" B"),
            "{label}"
        );
    }

    #[test]
    fn a_flushing_sampler_writes_its_whole_buffer_before_each_round_trip() {
        let mut sampler = Sampler::new(10, None).flushing(4096);
        sampler.before_round_trip();
        sampler.before_round_trip();
        // One byte in every 64-byte line, twice.
        assert!(sampler.flush.iter().step_by(64).all(|&b| b == 2));
        assert_eq!(
            sampler.flush.iter().map(|&b| b as usize).sum::<usize>(),
            2 * 4096 / 64
        );
    }
}
