//! The polled case of `auv-bench ipc` with iceoryx2 used directly, without the bus: iceoryx2's
//! own inter-process service (`iceoryx2::service::ipc::Service`), the same message types and
//! ports' sizes as the bus's topics (`Qos::stream(4, …)`: 2 publishers, 16 subscribers, a
//! buffer of 4, no history, safe overflow), and nothing else: no header stamped, no notifier.
//!
//! Set beside the bus's polled case and the shared cache line in the same turns, it says how
//! much of the polled hand-over is the bus's (its wrapper, its service variant) and how much is
//! iceoryx2's own sample path.

use crate::ipc_sampler::{QOS, Sampler, domain};
use auv_runtime::clock::monotonic_ns;
use auv_runtime::shutdown::Shutdown;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::Message;

type Direct = ipc::Service;

/// This side's ports: publishing on `tx`, subscribed to `rx`.
struct Ports<T: Message> {
    _node: Node<Direct>,
    publisher: Publisher<Direct, T, ()>,
    subscriber: Subscriber<Direct, T, ()>,
}

fn ports<T: Message>(owner: u32, size: usize, tx: &str, rx: &str) -> anyhow::Result<Ports<T>> {
    let config = domain(owner).iceoryx_config();
    let node = NodeBuilder::new()
        .name(&NodeName::new(&format!("bench-direct-{tx}")).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Direct>()
        .map_err(|e| anyhow::anyhow!("node: {e:?}"))?;
    let open = |side: &str| {
        let name = ServiceName::new(&format!("bench/{owner}/{size}/direct-{side}"))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(QOS.max_buffer())
            .history_size(QOS.history)
            .max_publishers(QOS.max_publishers)
            .max_subscribers(QOS.max_subscribers)
            .max_nodes(QOS.max_nodes)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("publish-subscribe {side}: {e:?}"))
    };
    let publisher = open(tx)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("publisher: {e:?}"))?;
    let subscriber = open(rx)?
        .subscriber_builder()
        .buffer_size(QOS.subscriber_buffer)
        .create()
        .map_err(|e| anyhow::anyhow!("subscriber: {e:?}"))?;
    Ok(Ports {
        _node: node,
        publisher,
        subscriber,
    })
}

/// Copies `message` into a loan once and sends it, as the bus's `Publisher::publish` does
/// before it stamps the header and notifies.
fn send<T: Message>(publisher: &Publisher<Direct, T, ()>, message: &T) -> anyhow::Result<()> {
    let mut sample = publisher
        .loan_uninit()
        .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
    sample.payload_mut().write(*message);
    // SAFETY: the line above initialised the whole payload.
    let sample = unsafe { sample.assume_init() };
    sample.send().map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
    Ok(())
}

/// The measuring side: ping, spin on `receive` until the answer.
pub(crate) fn ping<T: Message>(
    sampler: &mut Sampler,
    size: usize,
    owner: u32,
) -> anyhow::Result<()> {
    let ports = ports::<T>(owner, size, "ping", "pong")?;
    let message = T::default();
    // Until the peer answers, ping every 5 ms and look.
    loop {
        crate::interrupt::check()?;
        send(&ports.publisher, &message)?;
        std::thread::sleep(std::time::Duration::from_millis(5));
        let mut answered = false;
        while let Ok(Some(_)) = ports.subscriber.receive() {
            answered = true;
        }
        if answered {
            break;
        }
    }
    loop {
        let start = monotonic_ns();
        send(&ports.publisher, &message)?;
        loop {
            if let Some(sample) = ports
                .subscriber
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                drop(sample);
                break;
            }
            if crate::interrupt::requested() {
                return Ok(());
            }
            std::hint::spin_loop();
        }
        if !sampler.record(start) {
            return Ok(());
        }
    }
}

/// The peer: echo each ping (read in place, one copy into the answer) until SIGTERM.
pub(crate) fn pong<T: Message>(size: usize, owner: u32) -> anyhow::Result<()> {
    let ports = ports::<T>(owner, size, "pong", "ping")?;
    let shutdown = Shutdown::install()?;
    while !shutdown.requested() {
        match ports
            .subscriber
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            Some(ping) => send(&ports.publisher, ping.payload())?,
            None => std::hint::spin_loop(),
        }
    }
    Ok(())
}
