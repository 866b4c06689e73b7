//! `auv-bench ipc`: one-way latency (round trip / 2) of a message between two processes (or two
//! threads), ping-pong, for a small message, 1 KiB and 64 KiB, over iceoryx2 and the transports
//! a user would pick instead, next to the floors of the machine.
//!
//! The peer is this same binary (`auv-bench ipc-peer CASE SIZE`), started as a child process.

use crate::report::{self, Row};
use auv_runtime::clock::monotonic_ns;
use auv_runtime::rt::{self, RtRequest};
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, Domain, Publisher, Subscriber};
use ipc_types::{Header, Message, Qos, Topic, ZeroCopySend};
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

const QOS: Qos = Qos::stream(4, u64::MAX);

/// The transports measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Case {
    Iox2Polling,
    Iox2Event,
    UnixDatagram,
    Udp,
    /// Zenoh peer-to-peer over TCP loopback (cargo feature `zenoh`).
    #[cfg(feature = "zenoh")]
    Zenoh,
    Pipe,
}

impl Case {
    #[cfg(not(feature = "zenoh"))]
    pub const ALL: [Case; 5] = [
        Case::Iox2Polling,
        Case::Iox2Event,
        Case::UnixDatagram,
        Case::Udp,
        Case::Pipe,
    ];
    #[cfg(feature = "zenoh")]
    pub const ALL: [Case; 6] = [
        Case::Iox2Polling,
        Case::Iox2Event,
        Case::UnixDatagram,
        Case::Udp,
        Case::Zenoh,
        Case::Pipe,
    ];

    fn name(self) -> &'static str {
        match self {
            Case::Iox2Polling => "iox2-polling",
            Case::Iox2Event => "iox2-event",
            Case::UnixDatagram => "uds-dgram",
            Case::Udp => "udp-loopback",
            #[cfg(feature = "zenoh")]
            Case::Zenoh => "zenoh-tcp",
            Case::Pipe => "pipe-wake",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    fn label(self) -> &'static str {
        match self {
            Case::Iox2Polling => "iceoryx2 pub-sub, receiver polling",
            Case::Iox2Event => "iceoryx2 pub-sub + event, receiver sleeping",
            Case::UnixDatagram => "Unix datagram socket (blocking)",
            Case::Udp => "UDP loopback (blocking)",
            #[cfg(feature = "zenoh")]
            Case::Zenoh => "Zenoh peer-to-peer, TCP loopback (blocking)",
            Case::Pipe => "floor: pipe wake, 1 byte (sleeping)",
        }
    }
}

fn topics<T>(size: usize, pid: u32) -> (Topic<T>, Topic<T>) {
    // Leaked once per case: topic names are 'static in the table's type.
    let ping: &'static str = Box::leak(format!("bench/{pid}/{size}/ping").into_boxed_str());
    let pong: &'static str = Box::leak(format!("bench/{pid}/{size}/pong").into_boxed_str());
    (Topic::new(ping, QOS), Topic::new(pong, QOS))
}

fn domain(pid: u32) -> Domain {
    Domain::new(&format!("bench-ipc-{pid}")).expect("valid domain")
}

fn pin(cpu: usize) {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cpus >= 2 {
        let _ = rt::apply(&RtRequest {
            cpu: Some(cpu),
            ..RtRequest::default()
        });
    }
}

/// Waits on the subscriber: spinning, or sleeping on its event. `None` once shutdown was
/// requested.
fn receive<T: Message>(
    sub: &Subscriber<T>,
    sleep: bool,
    shutdown: Option<&Shutdown>,
) -> Option<u64> {
    loop {
        if let Ok(Some(sample)) = sub.receive() {
            return Some(sample.header().seq);
        }
        if shutdown.is_some_and(Shutdown::requested) {
            return None;
        }
        if sleep {
            let _ = auv_runtime::waiter::wait_readable(&[sub.wake_fd()], 100_000_000);
            sub.clear_wakeups();
        } else {
            std::hint::spin_loop();
        }
    }
}

fn iox_ping<T: Message>(
    round_trips: u64,
    size: usize,
    sleep: bool,
    peer: u32,
) -> hdrhistogram::Histogram<u64> {
    let bus = Bus::open(&domain(peer), "bench-ping").expect("bus");
    let (ping, pong) = topics::<T>(size, peer);
    let mut publisher: Publisher<T> = bus.publisher(ping).expect("publisher");
    let subscriber: Subscriber<T> = bus.subscriber(pong).expect("subscriber");
    let mut h = report::histogram();
    // Wait for the peer: it answers the first pings once connected.
    loop {
        publisher.publish(&T::default()).expect("publish");
        std::thread::sleep(std::time::Duration::from_millis(5));
        if subscriber.latest().ok().flatten().is_some() {
            break;
        }
    }
    for i in 0..round_trips + 1000 {
        let start = monotonic_ns();
        publisher.publish(&T::default()).expect("publish");
        receive(&subscriber, sleep, None);
        if i >= 1000 {
            h.saturating_record(((monotonic_ns() - start) / 2).max(1));
        }
    }
    h
}

fn iox_pong<T: Message>(size: usize, sleep: bool, owner: u32) {
    let bus = Bus::open(&domain(owner), "bench-pong").expect("bus");
    let (ping, pong) = topics::<T>(size, owner);
    let subscriber: Subscriber<T> = bus.subscriber(ping).expect("subscriber");
    let mut publisher: Publisher<T> = bus.publisher(pong).expect("publisher");
    // Exit cleanly on SIGTERM so nothing is left in shared memory.
    let shutdown = Shutdown::install().expect("signal handlers");
    while receive(&subscriber, sleep, Some(&shutdown)).is_some() {
        if publisher.publish(&T::default()).is_err() {
            return;
        }
    }
}

/// The peer side, in the child process.
pub fn peer(case: Case, size: usize, owner: u32) -> anyhow::Result<()> {
    pin(0);
    let sleep = case == Case::Iox2Event;
    match case {
        Case::Iox2Polling | Case::Iox2Event => match size {
            s if s <= 64 => iox_pong::<Small>(size, sleep, owner),
            s if s <= 1024 => iox_pong::<OneKiB>(size, sleep, owner),
            _ => iox_pong::<SixtyFourKiB>(size, sleep, owner),
        },
        Case::UnixDatagram => {
            let socket = std::os::unix::net::UnixDatagram::bind(socket_path(owner, "pong"))?;
            socket.connect(socket_path(owner, "ping"))?;
            let mut buffer = vec![0u8; size.max(1)];
            loop {
                let n = socket.recv(&mut buffer)?;
                socket.send(&buffer[..n])?;
            }
        }
        Case::Udp => {
            let socket = std::net::UdpSocket::bind(("127.0.0.1", udp_port(owner, 1)))?;
            socket.connect(("127.0.0.1", udp_port(owner, 0)))?;
            let mut buffer = vec![0u8; size.max(1)];
            loop {
                let n = socket.recv(&mut buffer)?;
                socket.send(&buffer[..n])?;
            }
        }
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

fn spawn_peer(case: Case, size: usize, piped: bool) -> std::io::Result<Child> {
    let mut command = Command::new(std::env::current_exe()?);
    command
        .args([
            "ipc-peer",
            case.name(),
            &size.to_string(),
            &std::process::id().to_string(),
        ])
        .stderr(Stdio::inherit());
    if piped {
        command.stdin(Stdio::piped()).stdout(Stdio::piped());
    }
    command.spawn()
}

pub(crate) fn measure(
    case: Case,
    size: usize,
    round_trips: u64,
) -> anyhow::Result<hdrhistogram::Histogram<u64>> {
    let me = std::process::id();
    let mut h = report::histogram();
    match case {
        Case::Iox2Polling | Case::Iox2Event => {
            let mut child = spawn_peer(case, size, false)?;
            let sleep = case == Case::Iox2Event;
            h = match size {
                s if s <= 64 => iox_ping::<Small>(round_trips, size, sleep, me),
                s if s <= 1024 => iox_ping::<OneKiB>(round_trips, size, sleep, me),
                _ => iox_ping::<SixtyFourKiB>(round_trips, size, sleep, me),
            };
            stop(&mut child);
        }
        Case::UnixDatagram => {
            let _ = std::fs::remove_file(socket_path(me, "ping"));
            let _ = std::fs::remove_file(socket_path(me, "pong"));
            let socket = std::os::unix::net::UnixDatagram::bind(socket_path(me, "ping"))?;
            let mut child = spawn_peer(case, size, false)?;
            while socket.connect(socket_path(me, "pong")).is_err() {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            let message = vec![7u8; size];
            let mut buffer = vec![0u8; size];
            for i in 0..round_trips + 1000 {
                let start = monotonic_ns();
                socket.send(&message)?;
                socket.recv(&mut buffer)?;
                if i >= 1000 {
                    h.saturating_record(((monotonic_ns() - start) / 2).max(1));
                }
            }
            stop(&mut child);
            let _ = std::fs::remove_file(socket_path(me, "ping"));
            let _ = std::fs::remove_file(socket_path(me, "pong"));
        }
        Case::Udp => {
            let socket = std::net::UdpSocket::bind(("127.0.0.1", udp_port(me, 0)))?;
            socket.connect(("127.0.0.1", udp_port(me, 1)))?;
            socket.set_read_timeout(Some(std::time::Duration::from_millis(200)))?;
            let mut child = spawn_peer(case, size, false)?;
            let message = vec![7u8; size];
            let mut buffer = vec![0u8; size];
            // The peer binds shortly after start; retry until it echoes.
            loop {
                socket.send(&message).ok();
                if socket.recv(&mut buffer).is_ok() {
                    break;
                }
            }
            socket.set_read_timeout(None)?;
            for i in 0..round_trips + 1000 {
                let start = monotonic_ns();
                socket.send(&message)?;
                socket.recv(&mut buffer)?;
                if i >= 1000 {
                    h.saturating_record(((monotonic_ns() - start) / 2).max(1));
                }
            }
            stop(&mut child);
        }
        #[cfg(feature = "zenoh")]
        Case::Zenoh => {
            let mut child = spawn_peer(case, size, false)?;
            let measured = crate::ipc_zenoh::ping(round_trips, size, me);
            stop(&mut child);
            h = measured?;
        }
        Case::Pipe => {
            let mut child = spawn_peer(case, size, true)?;
            let mut to_peer = child.stdin.take().expect("piped stdin");
            let mut from_peer = child.stdout.take().expect("piped stdout");
            let mut byte = [1u8; 1];
            for i in 0..round_trips + 1000 {
                let start = monotonic_ns();
                to_peer.write_all(&byte)?;
                from_peer.read_exact(&mut byte)?;
                if i >= 1000 {
                    h.saturating_record(((monotonic_ns() - start) / 2).max(1));
                }
            }
            drop(to_peer);
            stop(&mut child);
        }
    }
    Ok(h)
}

fn stop(child: &mut Child) {
    // SAFETY: SIGTERM to our own child; iceoryx2 peers exit on it via the default action, and
    // the domain's dead node is cleaned below.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let _ = child.wait();
}

/// Two threads of one process: a crossbeam channel each way.
fn crossbeam_case(round_trips: u64) -> hdrhistogram::Histogram<u64> {
    let (to_peer, peer_in) = crossbeam::channel::bounded::<u64>(1);
    let (peer_out, from_peer) = crossbeam::channel::bounded::<u64>(1);
    let peer = std::thread::spawn(move || {
        pin(0);
        while let Ok(v) = peer_in.recv() {
            if peer_out.send(v).is_err() {
                break;
            }
        }
    });
    let mut h = report::histogram();
    for i in 0..round_trips + 1000 {
        let start = monotonic_ns();
        to_peer.send(i).expect("peer alive");
        from_peer.recv().expect("peer alive");
        if i >= 1000 {
            h.saturating_record(((monotonic_ns() - start) / 2).max(1));
        }
    }
    drop(to_peer);
    peer.join().ok();
    h
}

/// The polling floor: two threads passing a counter through one cache line.
fn cache_line_case(round_trips: u64) -> hdrhistogram::Histogram<u64> {
    #[repr(align(64))]
    struct Line(AtomicU64);
    let line = Arc::new(Line(AtomicU64::new(0)));
    let peer_line = line.clone();
    let total = round_trips + 1000;
    let peer = std::thread::spawn(move || {
        pin(0);
        let mut expect = 1;
        while expect < 2 * total {
            while peer_line.0.load(Ordering::Acquire) != expect {
                std::hint::spin_loop();
            }
            peer_line.0.store(expect + 1, Ordering::Release);
            expect += 2;
        }
    });
    let mut h = report::histogram();
    let mut value = 0;
    for i in 0..total {
        let start = monotonic_ns();
        line.0.store(value + 1, Ordering::Release);
        while line.0.load(Ordering::Acquire) != value + 2 {
            std::hint::spin_loop();
        }
        value += 2;
        if i >= 1000 {
            h.saturating_record(((monotonic_ns() - start) / 2).max(1));
        }
    }
    peer.join().ok();
    h
}

pub fn run(round_trips: u64, sizes: &[usize]) -> anyhow::Result<Vec<Row>> {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "# auv-bench ipc: one-way latency = round trip / 2, {round_trips} round trips per case after 1000 warm-up; {}",
        if cpus >= 2 {
            "sender on CPU 1, receiver on CPU 0"
        } else {
            "one CPU: nothing pinned"
        }
    );
    println!("# {}", crate::report::machine_load());
    pin(1);
    let mut rows = Vec::new();
    report::print_header();
    for &size in sizes {
        for case in Case::ALL {
            if case == Case::Pipe && size != sizes[0] {
                continue;
            }
            if case == Case::Udp && size > 65_507 {
                // The largest UDP payload is 65,507 bytes: measure that instead of 64 KiB.
                let h = measure(case, 65_507, round_trips)?;
                let row = Row::from_histogram(format!("{} (65507 B)", case.label()), &h, None);
                report::print_row(&row);
                rows.push(row);
                continue;
            }
            let h = measure(case, size, round_trips)?;
            let row = Row::from_histogram(format!("{}, {} B", case.label(), size), &h, None);
            report::print_row(&row);
            rows.push(row);
        }
        if size == sizes[0] {
            for (label, h) in [
                (
                    "crossbeam channel, two threads",
                    crossbeam_case(round_trips),
                ),
                (
                    "floor: shared cache line, two threads polling",
                    cache_line_case(round_trips),
                ),
            ] {
                let row = Row::from_histogram(label, &h, None);
                report::print_row(&row);
                rows.push(row);
            }
        }
    }
    let _ = domain(std::process::id()).remove_dead_nodes();
    Ok(rows)
}
