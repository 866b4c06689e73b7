//! The bus side of the recorder: a subscriber per topic, drained each cycle into one batch
//! that is written in publish order.

use crate::writer::{ChannelSpec, McapLog, WriteError};
use auv_runtime::{Bus, BusError, Subscriber};
use ipc_types::topics::{self, TopicVisitor};
use ipc_types::{Message, Topic};

/// One topic's subscriber, type erased.
pub trait Tap {
    /// Moves every waiting sample into `batch`; returns how many.
    fn drain(&mut self, batch: &mut Batch) -> Result<usize, BusError>;
    fn topic(&self) -> &'static str;
    /// Samples missing between consecutive sequence numbers (lost to a full buffer), on
    /// topics with one publisher.
    fn gaps(&self) -> u64;
}

/// The messages of one cycle, across topics: JSON bytes in one buffer, entries sorted by the
/// time they were published. Reused every cycle, so steady state allocates nothing.
#[derive(Default)]
pub struct Batch {
    bytes: Vec<u8>,
    entries: Vec<Entry>,
}

#[derive(Clone, Copy)]
struct Entry {
    sent_ns: u64,
    channel: usize,
    sequence: u32,
    start: usize,
    end: usize,
}

/// What a [`Batch::write_to`] did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Written {
    pub messages: u64,
    /// Writes that failed (each starts or prolongs a pause of the log).
    pub errors: u64,
    /// Messages not recorded: failed, or refused while the log is paused.
    pub dropped: u64,
}

impl Batch {
    pub fn with_capacity(bytes: usize, messages: usize) -> Self {
        Self {
            bytes: Vec::with_capacity(bytes),
            entries: Vec::with_capacity(messages),
        }
    }

    fn push<T: Message>(&mut self, channel: usize, message: &T) {
        let start = self.bytes.len();
        if serde_json::to_writer(&mut self.bytes, message).is_err() {
            self.bytes.truncate(start);
            return;
        }
        self.entries.push(Entry {
            sent_ns: message.header().sent_ns,
            channel,
            sequence: message.header().seq as u32,
            start,
            end: self.bytes.len(),
        });
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Writes the batch in publish order with log time = publish time on the realtime clock,
    /// and empties it. The first error of the batch (not `Paused`) is returned with the counts.
    pub fn write_to(
        &mut self,
        log: &mut McapLog,
        realtime_minus_monotonic_ns: i64,
    ) -> (Written, Option<WriteError>) {
        self.entries.sort_unstable_by_key(|e| e.sent_ns);
        let mut written = Written::default();
        let mut first_error = None;
        for entry in &self.entries {
            let log_time_ns = (entry.sent_ns as i128 + realtime_minus_monotonic_ns as i128)
                .clamp(0, u64::MAX as i128) as u64;
            match log.write(
                entry.channel,
                entry.sequence,
                log_time_ns,
                &self.bytes[entry.start..entry.end],
            ) {
                Ok(()) => written.messages += 1,
                Err(WriteError::Paused) => written.dropped += 1,
                Err(error) => {
                    written.errors += 1;
                    written.dropped += 1;
                    first_error.get_or_insert(error);
                }
            }
        }
        self.entries.clear();
        self.bytes.clear();
        (written, first_error)
    }
}

struct TopicTap<T: Message> {
    subscriber: Subscriber<T>,
    channel: usize,
    last_seq: Option<u64>,
    count_gaps: bool,
    gaps: u64,
}

impl<T: Message> Tap for TopicTap<T> {
    fn drain(&mut self, batch: &mut Batch) -> Result<usize, BusError> {
        let mut n = 0;
        while let Some(sample) = self.subscriber.receive()? {
            let seq = sample.header().seq;
            if self.count_gaps
                && let Some(last) = self.last_seq
                && seq > last + 1
            {
                self.gaps += seq - last - 1;
            }
            // A restarted publisher starts again at 1.
            self.last_seq = Some(seq);
            batch.push(self.channel, &*sample);
            n += 1;
        }
        Ok(n)
    }

    fn topic(&self) -> &'static str {
        self.subscriber.topic().name
    }

    fn gaps(&self) -> u64 {
        self.gaps
    }
}

struct Open<'a> {
    bus: &'a Bus,
    channel: usize,
}

impl TopicVisitor for Open<'_> {
    type Output = Result<(Box<dyn Tap>, ChannelSpec), BusError>;

    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Output {
        let subscriber = self.bus.recording_subscriber(topic)?;
        let spec = ChannelSpec {
            topic: topic.name.to_owned(),
            schema_name: T::schema_name().to_owned(),
            schema: ipc_types::json::schema::<T>().to_string().into_bytes(),
        };
        let tap = TopicTap {
            subscriber,
            channel: self.channel,
            last_seq: None,
            count_gaps: topic.qos.max_publishers <= 2,
            gaps: 0,
        };
        Ok((Box::new(tap), spec))
    }
}

/// What [`open_taps`] could not do.
#[derive(Debug, thiserror::Error)]
pub enum TapError {
    #[error("no topic `{0}` in the topic table (see `auv topics`)")]
    UnknownTopic(String),
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// One tap per topic, and their channels in the same order.
pub type Taps = (Vec<Box<dyn Tap>>, Vec<ChannelSpec>);

/// A tap and a channel for each of `names` (every topic when empty), in the same order.
pub fn open_taps(bus: &Bus, names: &[String]) -> Result<Taps, TapError> {
    let names: Vec<String> = if names.is_empty() {
        topics::ALL.iter().map(|t| t.name.to_owned()).collect()
    } else {
        names.to_vec()
    };
    let mut taps = Vec::with_capacity(names.len());
    let mut specs = Vec::with_capacity(names.len());
    for (channel, name) in names.iter().enumerate() {
        let (tap, spec) = topics::visit(name, Open { bus, channel })
            .ok_or_else(|| TapError::UnknownTopic(name.clone()))??;
        taps.push(tap);
        specs.push(spec);
    }
    Ok((taps, specs))
}
