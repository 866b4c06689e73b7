//! `auv replay`: plays a recording back onto the bus with its original timing (or faster), so
//! the estimator or control can be re-run on recorded data.
//!
//! Timing. Messages go out in file order at their log time (when they were published in the
//! recorded run) relative to the first one, divided by `--speed`. Stamps are moved, not scaled:
//! every `stamp_ns` and `origin_ns` gets the same offset, so that at speed 1 a message is as
//! fresh against the clock as it was when recorded, and the spacing of stamps (which the
//! estimator integrates over) is the recorded one at any speed. At speed > 1 stamps run ahead
//! of the clock. `seq` and `sent_ns` are set anew by the publisher.
//!
//! Safety. A replay publishes as if it were the vehicle's own processes, so it never drives a
//! live vehicle by accident: it refuses a domain where a launcher runs (the launcher's node
//! `auv-launcher` is alive, as `auv up` itself checks) unless `--into-live-domain` says so, and
//! by default it plays only the sensor topics ([`SENSOR_TOPICS`]), never setpoints, aborts,
//! mission plans, commands or parameter sets; `--topics a,b` or `--all-topics` ask for more.

use auv_recorder::Recording;
use auv_runtime::shutdown::Shutdown;
use auv_runtime::{Bus, BusError, Domain, Publisher, monotonic_ns};
use ipc_types::topics::{self, TopicVisitor};
use ipc_types::{Message, Topic};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The topics a replay plays when none are named: what the sensor drivers publish, so that
/// the estimator (and what follows it) can be re-run, and nothing that commands the vehicle.
pub const SENSOR_TOPICS: &[&str] = &[
    topics::IMU.name,
    topics::DVL.name,
    topics::GPS.name,
    topics::DEPTH.name,
    topics::HULL.name,
    topics::SONAR.name,
    topics::SONAR_VERTICAL.name,
];

/// Which recorded topics to play.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum TopicSelection {
    /// [`SENSOR_TOPICS`] only.
    #[default]
    Sensors,
    /// Exactly these (`--topics`).
    Named(Vec<String>),
    /// Every recorded topic (`--all-topics`): setpoints, aborts, plans and parameter sets too.
    All,
}

impl TopicSelection {
    /// From the command line: `--all-topics` wins over nothing, `--topics` over the default;
    /// both at once is refused by the caller.
    pub fn from_args(topics: Vec<String>, all_topics: bool) -> Self {
        match (all_topics, topics.is_empty()) {
            (true, _) => Self::All,
            (false, true) => Self::Sensors,
            (false, false) => Self::Named(topics),
        }
    }

    /// True when a recorded message of `topic` is played.
    pub fn wants(&self, topic: &str) -> bool {
        match self {
            Self::Sensors => SENSOR_TOPICS.contains(&topic),
            Self::Named(names) => names.iter().any(|t| t == topic),
            Self::All => true,
        }
    }

    fn describe(&self) -> String {
        match self {
            Self::Sensors => format!("the sensor topics ({})", SENSOR_TOPICS.join(", ")),
            Self::Named(names) => names.join(", "),
            Self::All => "any topic".into(),
        }
    }
}

/// What to play.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub file: PathBuf,
    /// Playback speed; `None`: as fast as possible.
    pub speed: Option<f64>,
    /// Which recorded topics to play.
    pub topics: TopicSelection,
    /// Skip this much of the recording's start (s).
    pub from_s: f64,
    /// Play into a domain where a launcher runs (a live stack); refused otherwise.
    pub into_live_domain: bool,
}

/// Refuses `domain` when a launcher runs in it, unless `into_live_domain`.
pub fn check_domain(domain: &Domain, into_live_domain: bool) -> anyhow::Result<()> {
    let Some(pid) = crate::supervisor::running_launcher(domain) else {
        return Ok(());
    };
    if into_live_domain {
        tracing::warn!(%domain, launcher_pid = pid, "replaying into a domain with a running launcher (--into-live-domain)");
        return Ok(());
    }
    anyhow::bail!(
        "domain `{domain}` has a running launcher (pid {pid}): a replay there would drive its \
         stack as if the recording were live. Replay into another --domain (auv up --domain NAME \
         for the services to re-run), or pass --into-live-domain if that stack is meant to take it"
    )
}

/// What was played; printed as JSON at the end.
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    pub file: PathBuf,
    pub published: u64,
    pub by_topic: BTreeMap<String, u64>,
    /// Messages not played: of a topic this build does not have, of another schema version,
    /// or whose JSON did not parse.
    pub skipped: u64,
    /// Why the file ended early (a recorder killed in flight); null for a closed file.
    pub truncated: Option<String>,
    /// Added to every `stamp_ns` and `origin_ns` (ns).
    pub stamp_offset_ns: i64,
    /// Recorded time span played (s).
    pub span_s: f64,
    /// Wall time it took (s).
    pub wall_s: f64,
    pub stopped_early: bool,
}

/// One topic's publisher, type erased.
trait Player {
    /// Parses `json`, moves its stamps by `offset_ns` and publishes it.
    fn play(&mut self, json: &[u8], offset_ns: i64) -> Result<(), String>;
    fn schema_name(&self) -> &'static str;
}

struct TopicPlayer<T: Message> {
    publisher: Publisher<T>,
}

fn shifted(stamp_ns: u64, offset_ns: i64) -> u64 {
    if stamp_ns == 0 {
        return 0;
    }
    (stamp_ns as i128 + offset_ns as i128).clamp(1, u64::MAX as i128) as u64
}

impl<T: Message> Player for TopicPlayer<T> {
    fn play(&mut self, json: &[u8], offset_ns: i64) -> Result<(), String> {
        let mut message: T = ipc_types::json::from_json(json).map_err(|e| e.to_string())?;
        let header = message.header_mut();
        header.stamp_ns = shifted(header.stamp_ns, offset_ns);
        header.origin_ns = shifted(header.origin_ns, offset_ns);
        self.publisher.publish(&message).map_err(|e| e.to_string())
    }

    fn schema_name(&self) -> &'static str {
        T::schema_name()
    }
}

struct OpenPlayer<'a>(&'a Bus);

impl TopicVisitor for OpenPlayer<'_> {
    type Output = Result<Box<dyn Player>, BusError>;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Output {
        Ok(Box::new(TopicPlayer {
            publisher: self.0.publisher(topic)?,
        }))
    }
}

/// Lets subscribers connect to the new publishers before the first message goes out.
const CONNECT_NS: u64 = 300_000_000;

/// Plays `options.file` onto `domain` until its end or a shutdown signal.
pub fn replay(domain: &Domain, options: &ReplayOptions) -> anyhow::Result<ReplaySummary> {
    if let Some(speed) = options.speed
        && !(speed.is_finite() && speed > 0.0)
    {
        anyhow::bail!("--speed must be a positive number, not {speed}");
    }
    if let TopicSelection::Named(names) = &options.topics {
        if names.is_empty() {
            anyhow::bail!("--topics names no topic");
        }
        for name in names {
            if !topics::ALL.iter().any(|t| t.name == name) {
                let known: Vec<&str> = topics::ALL.iter().map(|t| t.name).collect();
                anyhow::bail!("no topic `{name}`; the topics are {}", known.join(", "));
            }
        }
    }
    check_domain(domain, options.into_live_domain)?;
    let recording = Recording::open(&options.file)?;
    let realtime_minus_monotonic_ns = recording.realtime_minus_monotonic_ns()?;
    let contents = recording.contents()?;
    if let Some(reason) = &contents.truncated {
        tracing::warn!(file = %options.file.display(), %reason, "the recording ends early; playing what it holds");
    }
    if !(options.from_s.is_finite() && options.from_s >= 0.0) {
        anyhow::bail!(
            "--from-s must be a number of seconds ≥ 0, not {}",
            options.from_s
        );
    }
    let recording_start_ns = contents.messages.first().map_or(0, |m| m.log_time_ns);
    let from_ns = recording_start_ns + (options.from_s * 1e9) as u64;
    let messages: Vec<_> = contents
        .messages
        .iter()
        .filter(|m| m.log_time_ns >= from_ns && options.topics.wants(&m.topic))
        .collect();
    if messages.is_empty() {
        anyhow::bail!(
            "{}: no messages on {}",
            options.file.display(),
            options.topics.describe()
        );
    }

    let bus = Bus::open(domain, "auv-replay")?;
    let mut players: BTreeMap<&str, Option<Box<dyn Player>>> = BTreeMap::new();
    for message in &messages {
        if players.contains_key(message.topic.as_str()) {
            continue;
        }
        let player = match topics::visit(&message.topic, OpenPlayer(&bus)) {
            Some(player) => {
                let player = player?;
                if player.schema_name() != message.schema_name {
                    tracing::warn!(
                        topic = %message.topic,
                        recorded = %message.schema_name,
                        this_build = player.schema_name(),
                        "recorded with another schema version; not played"
                    );
                    None
                } else {
                    Some(player)
                }
            }
            None => {
                tracing::warn!(topic = %message.topic, "no such topic in this build; not played");
                None
            }
        };
        players.insert(message.topic.as_str(), player);
    }

    let shutdown = Shutdown::install()?;
    let first_log_ns = messages[0].log_time_ns;
    let start_ns = monotonic_ns() + CONNECT_NS;
    // The recorded monotonic time of the first message is its log time less the clock offset.
    let first_monotonic_ns = first_log_ns as i128 - realtime_minus_monotonic_ns as i128;
    let stamp_offset_ns = (start_ns as i128 - first_monotonic_ns) as i64;
    let mut summary = ReplaySummary {
        file: options.file.clone(),
        published: 0,
        by_topic: BTreeMap::new(),
        skipped: 0,
        truncated: contents.truncated.clone(),
        stamp_offset_ns,
        span_s: 0.0,
        wall_s: 0.0,
        stopped_early: false,
    };
    let mut warned = 0u32;
    for message in &messages {
        if shutdown.requested() {
            summary.stopped_early = true;
            break;
        }
        let since_first_ns = message.log_time_ns.saturating_sub(first_log_ns);
        let due_ns = match options.speed {
            Some(speed) => start_ns + (since_first_ns as f64 / speed) as u64,
            None => start_ns,
        };
        auv_runtime::clock::sleep_until_ns(due_ns);
        let Some(Some(player)) = players.get_mut(message.topic.as_str()) else {
            summary.skipped += 1;
            continue;
        };
        match player.play(&message.data, stamp_offset_ns) {
            Ok(()) => {
                summary.published += 1;
                *summary.by_topic.entry(message.topic.clone()).or_default() += 1;
                summary.span_s = since_first_ns as f64 / 1e9;
            }
            Err(error) => {
                summary.skipped += 1;
                if warned < 10 {
                    warned += 1;
                    tracing::warn!(topic = %message.topic, %error, "message not played");
                }
            }
        }
    }
    summary.wall_s = monotonic_ns().saturating_sub(start_ns) as f64 / 1e9;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn by_default_only_sensor_topics_are_played() {
        let default = TopicSelection::from_args(Vec::new(), false);
        assert_eq!(default, TopicSelection::Sensors);
        for topic in [
            "sensor/imu",
            "sensor/dvl",
            "sensor/gps",
            "sensor/depth",
            "sensor/hull",
            "sensor/sonar",
            "sensor/sonar-vertical",
        ] {
            assert!(default.wants(topic), "{topic} is a sensor topic");
        }
        // Everything that commands the vehicle, and everything else that is not sensor data.
        for info in topics::ALL {
            let sensor = info.name.starts_with("sensor/");
            assert_eq!(default.wants(info.name), sensor, "{}", info.name);
        }
        for topic in [
            "control/setpoint",
            "command/abort",
            "command",
            "mission/plan",
            "param/set",
            "param/table",
            "launcher/status",
            "fault/injected",
            "sim/fault",
        ] {
            assert!(!default.wants(topic), "{topic} is played by default");
        }
        let named = TopicSelection::from_args(vec!["control/setpoint".into()], false);
        assert!(named.wants("control/setpoint") && !named.wants("sensor/imu"));
        let all = TopicSelection::from_args(vec!["sensor/imu".into()], true);
        assert!(all.wants("command/abort") && all.wants("sensor/imu"));
    }
}
