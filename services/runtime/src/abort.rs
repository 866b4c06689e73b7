//! The consumer side of the latched commands (safety chain step 5): once a process has seen an
//! active `command/abort` or `safety/override`, it keeps obeying it even if the process that
//! published it dies, until an inactive sample (an operator's clear).

use crate::bus::{Bus, Subscriber};
use crate::error::BusError;
use ipc_types::topics::{ABORT, SAFETY_OVERRIDE, Topic};
use ipc_types::{Abort, Message, SafetyOverride};

/// A message that latches while it says `active`.
pub trait Latchable: Message {
    /// The topic it comes on.
    const TOPIC: Topic<Self>;
    fn active(&self) -> bool;
}

impl Latchable for Abort {
    const TOPIC: Topic<Self> = ABORT;
    fn active(&self) -> bool {
        self.active
    }
}

impl Latchable for SafetyOverride {
    const TOPIC: Topic<Self> = SAFETY_OVERRIDE;
    fn active(&self) -> bool {
        self.active
    }
}

/// Watches a latched topic and remembers an active sample until an operator clears it.
#[derive(Debug)]
pub struct Latch<T: Latchable> {
    subscriber: Subscriber<T>,
    latched: Option<T>,
}

/// The latched abort's watcher.
pub type AbortLatch = Latch<Abort>;

/// The supervisor's override's watcher.
pub type OverrideLatch = Latch<SafetyOverride>;

impl<T: Latchable> Latch<T> {
    pub fn new(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self {
            subscriber: bus.subscriber(T::TOPIC)?,
            latched: None,
        })
    }

    /// Takes any new samples; returns the latched one, if any. An inactive sample (an
    /// operator's clear) releases the latch.
    pub fn poll(&mut self) -> Result<Option<&T>, BusError> {
        while let Some(sample) = self.subscriber.receive()? {
            self.latched = sample.active().then_some(*sample);
        }
        Ok(self.latched.as_ref())
    }

    /// Whether a sample is latched, after taking any new ones; `None` when the bus could not
    /// be read.
    pub fn holds(&mut self) -> Option<bool> {
        self.poll().ok().map(|latched| latched.is_some())
    }

    /// The latched sample, without reading the bus.
    pub fn latched(&self) -> Option<&T> {
        self.latched.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Domain;
    use ipc_types::{Header, Name32, Text96};

    #[test]
    fn an_abort_stays_latched_after_its_publisher_is_gone_until_cleared() {
        let domain = Domain::new(&format!("latch{}", std::process::id())).unwrap();
        let consumer_bus = Bus::open(&domain, "consumer").unwrap();
        let mut latch = AbortLatch::new(&consumer_bus).unwrap();
        assert!(latch.poll().unwrap().is_none());
        {
            let launcher_bus = Bus::open(&domain, "launcher").unwrap();
            let mut publisher = launcher_bus.publisher(ABORT).unwrap();
            publisher
                .publish(&Abort {
                    header: Header::default(),
                    active: true,
                    reserved: [0; 7],
                    issuer: Name32::new("estimator"),
                    reason: Text96::new("critical service failed"),
                })
                .unwrap();
            assert_eq!(latch.poll().unwrap().unwrap().issuer.as_str(), "estimator");
        }
        // The publisher (and its node) are gone; the latch holds.
        for _ in 0..3 {
            assert!(latch.poll().unwrap().is_some());
        }
        let operator_bus = Bus::open(&domain, "operator").unwrap();
        let mut clear = operator_bus.publisher(ABORT).unwrap();
        clear.publish(&Abort::default()).unwrap();
        assert!(
            latch.poll().unwrap().is_none(),
            "an inactive abort clears the latch"
        );
    }
}
