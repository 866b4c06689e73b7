//! The Zenoh case of `auv-bench ipc` (cargo feature `zenoh`, off by default: Zenoh and its
//! async runtime are about 270 crates, which would add minutes to every fresh build).
//!
//! Two Zenoh 1.x sessions in peer mode, one per process, over TCP on the loopback interface
//! (multicast scouting off: the ping side connects to the pong side's listener directly). Each
//! side publishes with congestion control `Block` (nothing dropped) and `express` (no batching,
//! Zenoh's setting for latency) and receives through the subscriber's default FIFO channel,
//! blocking: what a user who picked Zenoh for its low latency would write.

use crate::report;
use anyhow::{Context, anyhow};
use auv_runtime::clock::monotonic_ns;
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// The pong side's TCP port: one per run and payload size, so that a size's listener never
/// waits for the previous one's socket to leave TIME_WAIT.
fn port(owner: u32, size: usize) -> u16 {
    let size_index = match size {
        s if s <= 64 => 0,
        s if s <= 1024 => 1,
        _ => 2,
    };
    30_000 + (owner % 3_000) as u16 * 3 + size_index
}

fn key(owner: u32, size: usize, side: &str) -> String {
    format!("auv-bench/{owner}/{size}/{side}")
}

fn config(owner: u32, size: usize, listen: bool) -> anyhow::Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    let endpoints = format!(r#"["tcp/127.0.0.1:{}"]"#, port(owner, size));
    let entries = [
        ("mode", r#""peer""#),
        ("scouting/multicast/enabled", "false"),
        (
            if listen {
                "listen/endpoints"
            } else {
                "connect/endpoints"
            },
            endpoints.as_str(),
        ),
    ];
    for (field, value) in entries {
        config
            .insert_json5(field, value)
            .map_err(|e| anyhow!("zenoh config {field} = {value}: {e}"))?;
    }
    Ok(config)
}

/// One side's session and ports. The pong side listens, takes `ping` and answers on `pong`;
/// the ping side connects and does the reverse.
struct Side {
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    publisher: Publisher<'static>,
    // Kept open for the ports' lifetime (declared last: dropped after them).
    _session: zenoh::Session,
}

fn open(owner: u32, size: usize, listen: bool) -> anyhow::Result<Side> {
    let (receives, sends) = if listen {
        ("ping", "pong")
    } else {
        ("pong", "ping")
    };
    let session = zenoh::open(config(owner, size, listen)?)
        .wait()
        .map_err(|e| anyhow!("zenoh session: {e}"))?;
    let subscriber = session
        .declare_subscriber(key(owner, size, receives))
        .wait()
        .map_err(|e| anyhow!("zenoh subscriber: {e}"))?;
    let publisher = session
        .declare_publisher(key(owner, size, sends))
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("zenoh publisher: {e}"))?;
    Ok(Side {
        subscriber,
        publisher,
        _session: session,
    })
}

/// The measuring side: `round_trips` after 1000 warm-up ones; one-way = round trip / 2.
pub fn ping(
    round_trips: u64,
    size: usize,
    owner: u32,
) -> anyhow::Result<hdrhistogram::Histogram<u64>> {
    let Side {
        subscriber,
        publisher,
        _session,
    } = open(owner, size, false)?;
    let message = vec![7u8; size];
    let put = |message: &Vec<u8>| {
        publisher
            .put(message.clone())
            .wait()
            .map_err(|e| anyhow!("zenoh put: {e}"))
    };
    // The peer listens shortly after its start: ping until it echoes, then let the echoes of
    // the pings sent before it was connected drain.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        crate::interrupt::check()?;
        put(&message)?;
        let echo = subscriber
            .recv_timeout(Duration::from_millis(50))
            .map_err(|e| anyhow!("zenoh receive: {e}"))?;
        if echo.is_some() {
            break;
        }
        if Instant::now() > deadline {
            anyhow::bail!(
                "the Zenoh peer on tcp/127.0.0.1:{} did not answer in 20 s",
                port(owner, size)
            );
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    while subscriber
        .try_recv()
        .map_err(|e| anyhow!("zenoh receive: {e}"))?
        .is_some()
    {}
    let mut h = report::histogram();
    for i in 0..round_trips + 1000 {
        let start = monotonic_ns();
        put(&message)?;
        // A timed wait, as the bus's own (a loop's deadline) is, so that a termination signal
        // is seen even if the peer went with it.
        while subscriber
            .recv_timeout(Duration::from_millis(200))
            .map_err(|e| anyhow!("zenoh receive: {e}"))
            .context("the Zenoh peer went away")?
            .is_none()
        {
            crate::interrupt::check()?;
        }
        if crate::interrupt::requested() {
            break;
        }
        if i >= 1000 {
            h.saturating_record(((monotonic_ns() - start) / 2).max(1));
        }
    }
    Ok(h)
}

/// The echoing side, in the child process; it runs until it is killed.
pub fn pong(size: usize, owner: u32) -> anyhow::Result<()> {
    let Side {
        subscriber,
        publisher,
        _session,
    } = open(owner, size, true)?;
    while let Ok(sample) = subscriber.recv() {
        publisher
            .put(sample.payload().clone())
            .wait()
            .map_err(|e| anyhow!("zenoh put: {e}"))?;
    }
    Ok(())
}
