//! Typed publishers and subscribers over the topic table.
//!
//! Each topic is two iceoryx2 services of the same name: publish-subscribe for the samples and
//! an event for the wake-ups, so a data-triggered loop sleeps until its input arrives instead of
//! polling. [`Publisher::publish`] sends the sample and then notifies; [`Subscriber::wait`]
//! sleeps until then (a futex wait: [`crate::futex_event`]).

use crate::bus_service::BusService;
use crate::clock::monotonic_ns;
use crate::domain::Domain;
use crate::error::BusError;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use ipc_types::{Message, Topic};
use std::sync::Arc;

type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<BusService, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<BusService>;

thread_local! {
    /// When this thread's runtime loop began its current cycle; 0 outside a cycle.
    static CYCLE_START_NS: core::cell::Cell<u64> = const { core::cell::Cell::new(0) };
}

/// Runs `body` as one loop cycle that began at `start_ns`: every publish of this thread inside
/// it stamps how long the cycle had run ([`ipc_types::Header::cycle_elapsed_ns`]).
pub(crate) fn in_cycle<R>(start_ns: u64, body: impl FnOnce() -> R) -> R {
    CYCLE_START_NS.set(start_ns);
    let result = body();
    CYCLE_START_NS.set(0);
    result
}

/// The largest event id of a topic's event service. The bus notifies with one id only (the
/// default, 0), and a listener's wait takes its pending notifications by swapping every id's
/// counter with zero: at iceoryx2's default of 255 that is 256 atomic swaps on every wake of
/// every loop, which `perf` showed as the hottest user-space code of a sleeping receiver.
pub const EVENT_ID_MAX: usize = 0;

/// A process's connection to the bus of one domain: one iceoryx2 node.
///
/// When the bus and every publisher and subscriber opened through it are gone, so is the node,
/// and the domain's global management segment (iceoryx2's persistent node counter, 16 bytes in
/// `/dev/shm` that iceoryx2 itself never removes) goes too if no node of the domain is left
/// alive: a test or a bench run on a domain of its own leaves nothing behind.
#[derive(Debug)]
pub struct Bus {
    node: Arc<BusNode>,
}

/// The node, shared by the bus and its ports (iceoryx2's ports keep the node alive too).
#[derive(Debug)]
struct BusNode {
    node: core::mem::ManuallyDrop<Node<BusService>>,
    domain: Domain,
}

impl Drop for BusNode {
    fn drop(&mut self) {
        // SAFETY: dropped here once; `node` is not used after. Every port of this node holds
        // this handle, so none is left to keep the iceoryx2 node alive past this line (but a
        // received sample kept past its subscriber: the segment then stays, as before).
        unsafe { core::mem::ManuallyDrop::drop(&mut self.node) };
        self.domain.remove_global_segment_if_idle();
    }
}

impl Bus {
    /// Opens a node called `node_name` in `domain`. Signal handling is left to
    /// [`crate::shutdown`], not to iceoryx2.
    pub fn open(domain: &Domain, node_name: &str) -> Result<Self, BusError> {
        let config = domain.iceoryx_config();
        let node_error = |reason: String| BusError::Node {
            node: node_name.to_owned(),
            domain: domain.name().to_owned(),
            reason,
        };
        let name = NodeName::new(node_name).map_err(|e| node_error(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<BusService>()
            .map_err(|e| node_error(format!("{e:?}")))?;
        Ok(Self {
            node: Arc::new(BusNode {
                node: core::mem::ManuallyDrop::new(node),
                domain: domain.clone(),
            }),
        })
    }

    pub fn domain(&self) -> &Domain {
        &self.node.domain
    }

    fn service_name<T>(topic: &Topic<T>) -> Result<ServiceName, BusError> {
        ServiceName::new(topic.name).map_err(|e| BusError::Open {
            topic: topic.name,
            what: "service name",
            reason: format!("{e:?}"),
        })
    }

    fn pubsub<T: Message>(&self, topic: &Topic<T>) -> Result<PubSubFactory<T>, BusError> {
        let qos = topic.qos;
        self.node
            .node
            .service_builder(&Self::service_name(topic)?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(qos.max_buffer())
            .history_size(qos.history)
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes,
                ) => BusError::SchemaMismatch {
                    topic: topic.name,
                    type_name: T::schema_name(),
                    size: core::mem::size_of::<T>(),
                },
                other => BusError::Open {
                    topic: topic.name,
                    what: "publish-subscribe service",
                    reason: format!("{other:?}"),
                },
            })
    }

    /// The topic's event service: its publishers' notifiers wake its subscribers' listeners.
    fn event<T>(&self, topic: &Topic<T>) -> Result<EventFactory, BusError> {
        let qos = topic.qos;
        self.node
            .node
            .service_builder(&Self::service_name(topic)?)
            .event()
            .event_id_max_value(EVENT_ID_MAX)
            .max_notifiers(qos.max_publishers + 2)
            .max_listeners(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .open_or_create()
            .map_err(|e| BusError::Open {
                topic: topic.name,
                what: "event service",
                reason: format!("{e:?}"),
            })
    }

    /// A publisher on `topic`.
    pub fn publisher<T: Message>(&self, topic: Topic<T>) -> Result<Publisher<T>, BusError> {
        let open_error = |what, e: String| BusError::Open {
            topic: topic.name,
            what,
            reason: e,
        };
        let publisher = self
            .pubsub(&topic)?
            .publisher_builder()
            .create()
            .map_err(|e| open_error("publisher", format!("{e:?}")))?;
        let notifier = self
            .event(&topic)?
            .notifier_builder()
            .create()
            .map_err(|e| open_error("notifier", format!("{e:?}")))?;
        Ok(Publisher {
            topic,
            publisher,
            notifier,
            seq: 0,
            _node: self.node.clone(),
        })
    }

    /// A subscriber on `topic`, with the topic's buffer size.
    pub fn subscriber<T: Message>(&self, topic: Topic<T>) -> Result<Subscriber<T>, BusError> {
        self.subscriber_with(topic, topic.qos.subscriber_buffer, true)
    }

    /// A subscriber for a receiver that polls (spins on [`Subscriber::receive`]): the topic's
    /// buffer and no listener, so a publish costs no notification (a system call) for it.
    pub fn polling_subscriber<T: Message>(
        &self,
        topic: Topic<T>,
    ) -> Result<Subscriber<T>, BusError> {
        self.subscriber_with(topic, topic.qos.subscriber_buffer, false)
    }

    /// A subscriber for the flight recorder: the recorder's buffer (`Qos::record_buffer`) and
    /// no listener. It polls, so publishers are not asked to wake it: a listener would cost every
    /// publish of the topic one more notification that nobody reads.
    pub fn recording_subscriber<T: Message>(
        &self,
        topic: Topic<T>,
    ) -> Result<Subscriber<T>, BusError> {
        self.subscriber_with(topic, topic.qos.record_buffer, false)
    }

    fn subscriber_with<T: Message>(
        &self,
        topic: Topic<T>,
        buffer: usize,
        with_listener: bool,
    ) -> Result<Subscriber<T>, BusError> {
        let open_error = |what, e: String| BusError::Open {
            topic: topic.name,
            what,
            reason: e,
        };
        let subscriber = self
            .pubsub(&topic)?
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| open_error("subscriber", format!("{e:?}")))?;
        let listener = if with_listener {
            Some(
                self.event(&topic)?
                    .listener_builder()
                    .create()
                    .map_err(|e| open_error("listener", format!("{e:?}")))?,
            )
        } else {
            None
        };
        Ok(Subscriber {
            topic,
            subscriber,
            listener,
            _node: self.node.clone(),
        })
    }
}

/// Publishes samples of one topic and wakes its subscribers.
#[derive(Debug)]
pub struct Publisher<T: Message> {
    topic: Topic<T>,
    publisher: iceoryx2::port::publisher::Publisher<BusService, T, ()>,
    notifier: Notifier<BusService>,
    seq: u64,
    /// Last: dropped after the iceoryx2 ports above (see [`Bus`]).
    _node: Arc<BusNode>,
}

impl<T: Message> Publisher<T> {
    pub fn topic(&self) -> Topic<T> {
        self.topic
    }

    fn io_error(&self, operation: &'static str, reason: String) -> BusError {
        BusError::Io {
            topic: self.topic.name,
            operation,
            reason,
        }
    }

    /// Publishes a copy of `message` (written once, straight into shared memory) and notifies
    /// the subscribers.
    ///
    /// Sets `header.seq` and `header.sent_ns`; a zero `stamp_ns` becomes the send time and a
    /// zero `origin_ns` becomes `stamp_ns`.
    pub fn publish(&mut self, message: &T) -> Result<(), BusError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| self.io_error("loan", format!("{e:?}")))?;
        sample.payload_mut().write(*message);
        // SAFETY: the line above initialised the whole payload.
        let sample = unsafe { sample.assume_init() };
        self.stamp_and_send(sample)
    }

    /// Publishes a sample filled in place by `fill`, which starts from `T::default()`; for large
    /// messages this writes shared memory directly. Headers as for [`Publisher::publish`].
    pub fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| self.io_error("loan", format!("{e:?}")))?;
        let mut sample = sample.write_payload(T::default());
        fill(sample.payload_mut());
        self.stamp_and_send(sample)
    }

    /// Stamps the header (see [`Publisher::publish`]), sends the sample and notifies.
    fn stamp_and_send(
        &mut self,
        mut sample: iceoryx2::sample_mut::SampleMut<BusService, T, ()>,
    ) -> Result<(), BusError> {
        let message = sample.payload_mut();
        self.seq += 1;
        let now = monotonic_ns();
        let header = message.header_mut();
        header.seq = self.seq;
        header.sent_ns = now;
        if header.stamp_ns == 0 {
            header.stamp_ns = now;
        }
        if header.origin_ns == 0 {
            header.origin_ns = header.stamp_ns;
        }
        let cycle_start_ns = CYCLE_START_NS.get();
        header.cycle_elapsed_ns = if cycle_start_ns == 0 {
            0
        } else {
            now.saturating_sub(cycle_start_ns).min(u64::from(u32::MAX)) as u32
        };
        sample
            .send()
            .map_err(|e| self.io_error("send", format!("{e:?}")))?;
        self.notifier
            .notify()
            .map_err(|e| self.io_error("notify", format!("{e:?}")))?;
        Ok(())
    }

    /// Connects subscribers that appeared since the last send and hands them the topic's
    /// history. A latched topic that is published rarely (the abort) must call this regularly,
    /// or a late subscriber sees nothing until the next send.
    pub fn update_connections(&self) -> Result<(), BusError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| self.io_error("update connections", format!("{e:?}")))
    }

    /// Samples published so far.
    pub fn published(&self) -> u64 {
        self.seq
    }
}

/// Receives samples of one topic.
#[derive(Debug)]
pub struct Subscriber<T: Message> {
    topic: Topic<T>,
    subscriber: iceoryx2::port::subscriber::Subscriber<BusService, T, ()>,
    /// None for a polling subscriber (the recorder's).
    listener: Option<Listener<BusService>>,
    /// Last: dropped after the iceoryx2 ports above (see [`Bus`]).
    _node: Arc<BusNode>,
}

/// A received sample, read in place in shared memory; dereferences to the message. The slot is
/// handed back to the publisher when this is dropped.
pub struct Received<T: Message>(Sample<BusService, T, ()>);

impl<T: Message> core::ops::Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0.payload()
    }
}

impl<T: Message> core::fmt::Debug for Received<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(&**self, f)
    }
}

impl<T: Message> Subscriber<T> {
    pub fn topic(&self) -> Topic<T> {
        self.topic
    }

    /// The next sample in arrival order, read in place; `None` when none is waiting.
    pub fn receive(&self) -> Result<Option<Received<T>>, BusError> {
        self.subscriber
            .receive()
            .map(|sample| sample.map(Received))
            .map_err(|e| BusError::Io {
                topic: self.topic.name,
                operation: "receive",
                reason: format!("{e:?}"),
            })
    }

    /// Drains every waiting sample and returns a copy of the newest.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut newest = None;
        while let Some(sample) = self.receive()? {
            newest = Some(*sample);
        }
        Ok(newest)
    }

    /// Sleeps until a publisher notifies, `timeout_ns` passes or a signal arrives, and takes the
    /// pending wake-ups (the samples stay in the queue). A subscriber without a listener (a
    /// polling one) just sleeps `timeout_ns`.
    pub fn wait(&self, timeout_ns: u64) -> Result<(), BusError> {
        let timeout = core::time::Duration::from_nanos(timeout_ns);
        let Some(listener) = &self.listener else {
            std::thread::sleep(timeout);
            return Ok(());
        };
        match listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(BusError::Io {
                topic: self.topic.name,
                operation: "wait",
                reason: format!("{e:?}"),
            }),
        }
    }

    /// Consumes pending wake-ups (the samples stay in the queue).
    pub fn clear_wakeups(&self) {
        if let Some(listener) = &self.listener {
            let _ = listener.try_wait(|_| {});
        }
    }

    /// True when `message` is older than the topic's max age at `now_ns`, or stamped ahead of
    /// it by more than [`ipc_types::FUTURE_TOLERANCE_NS`] ([`ipc_types::is_fresh`]).
    pub fn is_stale(&self, message: &T, now_ns: u64) -> bool {
        !ipc_types::is_fresh(message.header().stamp_ns, now_ns, self.topic.qos.max_age_ns)
    }

    /// Waits up to `timeout_ns` for a sample; for tools and tests, not for loops.
    pub fn wait_for(&self, timeout_ns: u64) -> Result<Option<T>, BusError> {
        let deadline = monotonic_ns() + timeout_ns;
        loop {
            if let Some(sample) = self.receive()? {
                return Ok(Some(*sample));
            }
            let now = monotonic_ns();
            if now >= deadline {
                return Ok(None);
            }
            self.wait((deadline - now).min(50_000_000))?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::port_factory::PortFactory;
    use ipc_types::topics::TICK;

    fn holds_global_segment(domain: &Domain) -> bool {
        domain
            .resource_files()
            .iter()
            .any(|path| path.to_string_lossy().ends_with(".global_mgmt"))
    }

    /// iceoryx2 never removes a domain's node counter; the last of a domain's buses and ports
    /// to go does, and not before.
    #[test]
    fn the_last_bus_of_a_domain_to_go_removes_its_global_segment() {
        let domain = Domain::new(&format!("bus-segment-{}", std::process::id())).unwrap();
        let first = Bus::open(&domain, "first").unwrap();
        let second = Bus::open(&domain, "second").unwrap();
        assert!(
            holds_global_segment(&domain),
            "{:?}",
            domain.resource_files()
        );
        let publisher = first.publisher(TICK).unwrap();
        let subscriber = second.subscriber(TICK).unwrap();
        drop(first);
        drop(second);
        drop(subscriber);
        // The publisher keeps the first node alive.
        assert!(
            holds_global_segment(&domain),
            "{:?}",
            domain.resource_files()
        );
        drop(publisher);
        assert_eq!(domain.resource_files(), Vec::<std::path::PathBuf>::new());
    }

    /// A listener's wait swaps every event id's counter with zero, so each id beyond the one
    /// the bus notifies with is an atomic swap on every wake of every loop.
    #[test]
    fn a_topic_event_has_the_one_event_id_the_bus_notifies_with() {
        let domain = Domain::new(&format!("bus-event-ids-{}", std::process::id())).unwrap();
        let bus = Bus::open(&domain, "event-ids").unwrap();
        let created = bus.event(&TICK).unwrap();
        assert_eq!(created.static_config().event_id_max_value(), 0);
        // A publish notifies with that id (an id beyond the largest is an error) and the
        // subscriber gets the sample.
        let subscriber = bus.subscriber(TICK).unwrap();
        let mut publisher = bus.publisher(TICK).unwrap();
        publisher.publish(&ipc_types::Tick::default()).unwrap();
        subscriber.wait(2_000_000_000).unwrap();
        assert!(subscriber.receive().unwrap().is_some());
        drop((created, subscriber, publisher));
        let _ = domain.remove_dead_nodes();
    }
}
