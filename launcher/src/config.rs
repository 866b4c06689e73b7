//! The stack config: which services to run and how to supervise them (TOML).
//!
//! ```toml
//! [stack]
//! stop_grace_ms = 3000
//! priority = 30                 # the launcher's own SCHED_FIFO priority; absent: normal
//! cpu_wake_latency_us = 0       # held while the stack runs (/dev/cpu_dma_latency); absent: none
//!
//! [service.estimator]
//! binary = "auv-estimator"      # next to `auv`, else on PATH, else a path
//! args = ["--config", "configs/vehicle.toml"]
//! priority = 80                 # SCHED_FIFO 1-99; absent: normal scheduling
//! cpu = 1
//! mlockall = true
//! trigger = "sensor/imu"        # or period_us = 10000
//! deadline_us = 20000
//! prewake_us = 200              # triggered only: wake 200 µs before the input is due
//! heartbeat_timeout_ms = 500
//! ready_timeout_ms = 15000
//! restart = "always"            # always | on-failure | never
//! depends_on = ["imu"]
//! critical = true
//! ```
//!
//! Every mistake is reported with the file, the service and the field.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A config error: where it is and what is wrong.
#[derive(Debug, Error)]
#[error("{file}{line}: {place}{message}", line = line.map(|l| format!(":{l}")).unwrap_or_default(), place = place(service, field))]
pub struct ConfigError {
    pub file: PathBuf,
    pub line: Option<usize>,
    pub service: Option<String>,
    pub field: Option<String>,
    pub message: String,
}

fn place(service: &Option<String>, field: &Option<String>) -> String {
    match (service, field) {
        (Some(s), Some(f)) => format!("service `{s}`, field `{f}`: "),
        (Some(s), None) => format!("service `{s}`: "),
        (None, Some(f)) => format!("field `{f}`: "),
        (None, None) => String::new(),
    }
}

/// When to restart a service that ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Whatever the exit.
    Always,
    /// After a non-zero exit, a signal, or a hang; not after a clean exit.
    OnFailure,
    /// Never: the first end is final.
    Never,
}

/// Stack-wide settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StackSettings {
    /// After SIGTERM, how long a service has to exit before SIGKILL (ms).
    pub stop_grace_ms: u64,
    /// First restart delay (ms); doubles with each restart up to `backoff_max_ms`.
    pub backoff_initial_ms: u64,
    pub backoff_max_ms: u64,
    /// More than `max_restarts` restarts within `restart_window_ms` and the service is failed.
    pub max_restarts: u32,
    pub restart_window_ms: u64,
    /// A run that stayed up this long resets the backoff (ms).
    pub backoff_reset_ms: u64,
    /// SCHED_FIFO priority of the launcher itself (1-99), so it sees a death or a hang while
    /// the flight processes keep the CPUs busy; absent: normal scheduling. Its children start
    /// on normal scheduling whatever it runs at (SCHED_RESET_ON_FORK) and ask for their own.
    pub priority: Option<u8>,
    /// While the stack runs, no CPU may take longer than this to wake from idle (µs; the
    /// kernel's PM QoS request, `auv_runtime::rt::CpuWakeLatency`): each hop of the
    /// data-triggered chain wakes a sleeping process, and a CPU in a deep idle state (a halted
    /// vCPU) takes tens of microseconds to run it. 0 keeps idle CPUs polling, at the cost of
    /// their idle power. Absent: no request, the kernel's default.
    pub cpu_wake_latency_us: Option<u32>,
}

/// The longest duration (ms) any `_ms` field takes: a day. Far past anything sensible, and
/// far from where ms → ns (× 10^6) or the doubling backoff would overflow a u64.
pub const MAX_DURATION_MS: u64 = 86_400_000;

/// The longest `stop_grace_ms`: a stop waits this long per service, in reverse order.
pub const MAX_STOP_GRACE_MS: u64 = 60_000;

/// The most `max_restarts`: the tracker keeps one time per restart in the window.
pub const MAX_RESTARTS: u32 = 10_000;

/// The longest loop period, deadline or pre-wake a service takes (µs): a minute.
pub const MAX_LOOP_US: u64 = 60_000_000;

/// `Err((field, why))` unless `value` is in 1..=`max`.
fn positive_at_most<T: PartialOrd + Default + core::fmt::Display>(
    field: &'static str,
    value: T,
    max: T,
    unit: &str,
) -> Result<(), (&'static str, String)> {
    if value <= T::default() {
        Err((field, "must be positive".into()))
    } else if value > max {
        Err((field, format!("{value} {unit} is too long: at most {max}")))
    } else {
        Ok(())
    }
}

impl StackSettings {
    /// Checks every field: no zero (0 would turn off the backoff, the restart limit or the
    /// grace period), nothing absurd or that would overflow where it is used in ns.
    /// `Err((field, why))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        positive_at_most("stop_grace_ms", self.stop_grace_ms, MAX_STOP_GRACE_MS, "ms")?;
        positive_at_most(
            "backoff_initial_ms",
            self.backoff_initial_ms,
            MAX_DURATION_MS,
            "ms",
        )?;
        positive_at_most("backoff_max_ms", self.backoff_max_ms, MAX_DURATION_MS, "ms")?;
        if self.backoff_max_ms < self.backoff_initial_ms {
            return Err((
                "backoff_max_ms",
                format!(
                    "{} ms is less than `backoff_initial_ms` ({} ms)",
                    self.backoff_max_ms, self.backoff_initial_ms
                ),
            ));
        }
        if self.max_restarts == 0 {
            return Err((
                "max_restarts",
                "must be positive (a service that must not restart says `restart = \"never\"`)"
                    .into(),
            ));
        }
        positive_at_most("max_restarts", self.max_restarts, MAX_RESTARTS, "restarts")?;
        positive_at_most(
            "restart_window_ms",
            self.restart_window_ms,
            MAX_DURATION_MS,
            "ms",
        )?;
        positive_at_most(
            "backoff_reset_ms",
            self.backoff_reset_ms,
            MAX_DURATION_MS,
            "ms",
        )?;
        if let Some(priority) = self.priority
            && !(1..=99).contains(&priority)
        {
            return Err((
                "priority",
                format!("{priority} is not a SCHED_FIFO priority (1-99)"),
            ));
        }
        if let Some(limit) = self.cpu_wake_latency_us
            && limit > auv_runtime::rt::CPU_WAKE_LATENCY_MAX_US
        {
            return Err((
                "cpu_wake_latency_us",
                format!(
                    "{limit} µs is more than the kernel takes ({} µs)",
                    auv_runtime::rt::CPU_WAKE_LATENCY_MAX_US
                ),
            ));
        }
        Ok(())
    }
}

impl Default for StackSettings {
    fn default() -> Self {
        Self {
            stop_grace_ms: 3000,
            backoff_initial_ms: 100,
            backoff_max_ms: 5000,
            max_restarts: 5,
            restart_window_ms: 30_000,
            backoff_reset_ms: 10_000,
            priority: None,
            cpu_wake_latency_us: None,
        }
    }
}

/// One service, as written in the file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceConfig {
    pub binary: String,
    #[serde(default)]
    pub args: Vec<String>,
    /// SCHED_FIFO priority 1-99; absent: normal scheduling.
    pub priority: Option<u8>,
    pub cpu: Option<usize>,
    #[serde(default)]
    pub mlockall: bool,
    /// Periodic services: the loop period (µs).
    pub period_us: Option<u64>,
    /// Data-triggered services: the topic that wakes the loop.
    pub trigger: Option<String>,
    /// Loop deadline (µs); absent: the service's default.
    pub deadline_us: Option<u64>,
    /// Data-triggered services: wake this long (µs) before the next sample is due and sleep
    /// again, so the wake on it finds caches warm (`auv_runtime::Service::run_triggered`).
    pub prewake_us: Option<u64>,
    /// Health older than this is a hang: the service is killed and restarted (ms).
    #[serde(default = "default_heartbeat_timeout_ms")]
    pub heartbeat_timeout_ms: u64,
    /// From start to the first `ready` health (ms).
    #[serde(default = "default_ready_timeout_ms")]
    pub ready_timeout_ms: u64,
    #[serde(default = "default_restart")]
    pub restart: RestartPolicy,
    #[serde(default)]
    pub depends_on: Vec<String>,
    /// When it fails for good, the launcher latches `command/abort`.
    #[serde(default)]
    pub critical: bool,
}

/// In a service's `args`: the run folder (`auv run`'s, or `auv up --run-dir`).
pub const RUN_DIR: &str = "{run_dir}";

/// In a service's `args`: the folder where the services of the domain keep what outlives a
/// restart of the process or of the vehicle (their parameter files); see [`state_dir`].
pub const STATE_DIR: &str = "{state_dir}";

/// The state folder of `domain`: `$AUV_STATE_DIR` when set (taken as it is), else
/// `$XDG_STATE_HOME/auv/<domain>`, else `$HOME/.local/state/auv/<domain>`, else
/// `/var/tmp/auv/<domain>`.
pub fn state_dir(domain: &str) -> std::path::PathBuf {
    let set = |name| std::env::var_os(name).filter(|v| !v.is_empty());
    if let Some(dir) = set("AUV_STATE_DIR") {
        return dir.into();
    }
    let base = set("XDG_STATE_HOME")
        .map(std::path::PathBuf::from)
        .or_else(|| set("HOME").map(|h| std::path::PathBuf::from(h).join(".local/state")));
    match base {
        Some(base) => base.join("auv").join(domain),
        None => std::path::PathBuf::from("/var/tmp/auv").join(domain),
    }
}

impl ServiceConfig {
    /// True when an argument names the run folder: the service runs only when there is one.
    pub fn writes_run_dir(&self) -> bool {
        self.args.iter().any(|a| a.contains(RUN_DIR))
    }
}

fn default_heartbeat_timeout_ms() -> u64 {
    500
}
fn default_ready_timeout_ms() -> u64 {
    10_000
}
fn default_restart() -> RestartPolicy {
    RestartPolicy::Always
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLayout {
    #[serde(default)]
    stack: StackSettings,
    #[serde(default)]
    service: BTreeMap<String, ServiceConfig>,
}

/// A validated stack config.
#[derive(Debug, Clone)]
pub struct StackConfig {
    pub file: PathBuf,
    pub settings: StackSettings,
    /// Services in start order: every service after everything it depends on.
    pub services: Vec<(String, ServiceConfig)>,
}

impl StackConfig {
    /// Reads and validates `file`.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(file).map_err(|e| ConfigError {
            file: file.to_owned(),
            line: None,
            service: None,
            field: None,
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(file, &text)
    }

    /// Parses and validates `text` as if read from `file`.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ConfigError> {
        let layout = parse_layout(file, text)?;
        let error = |service: &str, field: &str, message: String| ConfigError {
            file: file.to_owned(),
            line: find_line(text, service, field),
            service: Some(service.to_owned()),
            field: Some(field.to_owned()),
            message,
        };
        if layout.service.is_empty() {
            return Err(ConfigError {
                file: file.to_owned(),
                line: None,
                service: None,
                field: None,
                message: "no services: add at least one [service.NAME] table".into(),
            });
        }
        layout
            .stack
            .validate()
            .map_err(|(field, message)| ConfigError {
                file: file.to_owned(),
                line: find_line_in(text, "stack", field),
                service: None,
                field: Some(format!("stack.{field}")),
                message,
            })?;
        for (name, service) in &layout.service {
            validate_service(name, service, &layout.service)
                .map_err(|(field, message)| error(name, field, message))?;
        }
        let order = start_order(&layout.service)
            .map_err(|(name, message)| error(&name, "depends_on", message))?;
        let mut services = Vec::with_capacity(order.len());
        for name in order {
            let service = layout.service[&name].clone();
            services.push((name, service));
        }
        Ok(Self {
            file: file.to_owned(),
            settings: layout.stack,
            services,
        })
    }

    /// Puts `run_dir` where a service's arguments say `{run_dir}`; with none (`auv up` without
    /// `--run-dir`), the services that write into it (the recorder) are left out, and their
    /// names returned.
    pub fn with_run_dir(&mut self, run_dir: Option<&Path>) -> Vec<String> {
        match run_dir {
            Some(dir) => {
                let dir = dir.display().to_string();
                for (_, service) in &mut self.services {
                    for arg in &mut service.args {
                        *arg = arg.replace(RUN_DIR, &dir);
                    }
                }
                Vec::new()
            }
            None => {
                let left_out: Vec<String> = self
                    .services
                    .iter()
                    .filter(|(_, s)| s.writes_run_dir())
                    .map(|(n, _)| n.clone())
                    .collect();
                self.services.retain(|(_, s)| !s.writes_run_dir());
                left_out
            }
        }
    }

    pub fn service(&self, name: &str) -> Option<&ServiceConfig> {
        self.services
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, s)| s)
    }
}

fn parse_layout(file: &Path, text: &str) -> Result<FileLayout, ConfigError> {
    auv_runtime::config::parse_toml(text).map_err(|e| {
        let (service, field) = match e.path.as_slice() {
            [top, name, field, ..] if top == "service" => (Some(name.clone()), Some(field.clone())),
            [top, name] if top == "service" => (Some(name.clone()), None),
            [] => (None, None),
            other => (None, Some(other.join("."))),
        };
        ConfigError {
            file: file.to_owned(),
            line: e.line,
            service,
            field,
            message: e.message,
        }
    })
}

fn validate_service(
    name: &str,
    service: &ServiceConfig,
    all: &BTreeMap<String, ServiceConfig>,
) -> Result<(), (&'static str, String)> {
    let valid_name = !name.is_empty()
        && name.len() <= ipc_types::Name32::CAPACITY
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if !valid_name {
        return Err((
            "name",
            "service names are 1-32 characters of letters, digits, '-' and '_'".into(),
        ));
    }
    if service.binary.trim().is_empty() {
        return Err(("binary", "must name an executable".into()));
    }
    if let Some(priority) = service.priority
        && !(1..=99).contains(&priority)
    {
        return Err((
            "priority",
            format!("{priority} is not a SCHED_FIFO priority (1-99)"),
        ));
    }
    match (&service.period_us, &service.trigger) {
        (Some(_), Some(_)) => {
            return Err((
                "trigger",
                "give either `period_us` (periodic loop) or `trigger` (data-triggered), not both"
                    .into(),
            ));
        }
        (Some(period), None) => positive_at_most("period_us", *period, MAX_LOOP_US, "µs")?,
        (None, Some(topic)) if !ipc_types::topics::ALL.iter().any(|t| t.name == topic) => {
            let known: Vec<&str> = ipc_types::topics::ALL.iter().map(|t| t.name).collect();
            return Err((
                "trigger",
                format!("no topic `{topic}`; the topics are {}", known.join(", ")),
            ));
        }
        _ => {}
    }
    if let Some(deadline) = service.deadline_us {
        positive_at_most("deadline_us", deadline, MAX_LOOP_US, "µs")?;
    }
    if let Some(prewake) = service.prewake_us {
        positive_at_most("prewake_us", prewake, MAX_LOOP_US, "µs")?;
    }
    match (service.prewake_us, &service.trigger) {
        (Some(_), None) => {
            return Err((
                "prewake_us",
                "only a data-triggered service (`trigger`) wakes ahead of its input".into(),
            ));
        }
        (Some(prewake), Some(_)) if service.deadline_us.is_some_and(|d| prewake >= d) => {
            return Err((
                "prewake_us",
                format!("{prewake} µs is not shorter than the deadline (`deadline_us`)"),
            ));
        }
        _ => {}
    }
    positive_at_most(
        "heartbeat_timeout_ms",
        service.heartbeat_timeout_ms,
        MAX_DURATION_MS,
        "ms",
    )?;
    positive_at_most(
        "ready_timeout_ms",
        service.ready_timeout_ms,
        MAX_DURATION_MS,
        "ms",
    )?;
    if service.writes_run_dir() {
        if service.critical {
            return Err((
                "critical",
                format!(
                    "a service that writes into {RUN_DIR} runs only when there is a run folder, \
                     so it cannot be critical"
                ),
            ));
        }
        if let Some((dependent, _)) = all
            .iter()
            .find(|(_, s)| s.depends_on.iter().any(|d| d == name))
        {
            return Err((
                "args",
                format!(
                    "`{dependent}` depends on this service, which writes into {RUN_DIR} and runs \
                     only when there is a run folder"
                ),
            ));
        }
    }
    for dependency in &service.depends_on {
        if dependency == name {
            return Err(("depends_on", "a service cannot depend on itself".into()));
        }
        if !all.contains_key(dependency) {
            return Err((
                "depends_on",
                format!("no service `{dependency}` in this config"),
            ));
        }
    }
    Ok(())
}

/// Topological order (Kahn), ties broken by name so the order is stable.
fn start_order(all: &BTreeMap<String, ServiceConfig>) -> Result<Vec<String>, (String, String)> {
    let mut order: Vec<String> = Vec::with_capacity(all.len());
    while order.len() < all.len() {
        let next = all.iter().find(|(name, service)| {
            !order.contains(name) && service.depends_on.iter().all(|d| order.contains(d))
        });
        match next {
            Some((name, _)) => order.push(name.clone()),
            None => {
                let stuck: Vec<&String> = all.keys().filter(|n| !order.contains(n)).collect();
                return Err((
                    stuck[0].clone(),
                    format!(
                        "dependency cycle among {}",
                        stuck
                            .iter()
                            .map(|s| format!("`{s}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
    }
    Ok(order)
}

/// The line of `field` inside `[service.NAME]`, for errors found after parsing.
fn find_line(text: &str, service: &str, field: &str) -> Option<usize> {
    find_line_in(text, &format!("service.{service}"), field)
}

/// The line (1-based) of `field` in the table `table` (`stack`); with `field` = "name", the
/// table's header line.
fn find_line_in(text: &str, table: &str, field: &str) -> Option<usize> {
    if field == "name" {
        let header = format!("[{table}]");
        return text
            .lines()
            .position(|line| line.trim() == header)
            .map(|index| index + 1);
    }
    auv_runtime::config::find_line(text, table, field)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<StackConfig, ConfigError> {
        StackConfig::parse(Path::new("configs/test.toml"), text)
    }

    #[test]
    fn orders_services_after_their_dependencies() {
        let config = parse(
            r#"
            [service.c]
            binary = "auv-fixture"
            depends_on = ["b"]
            [service.a]
            binary = "auv-fixture"
            [service.b]
            binary = "auv-fixture"
            depends_on = ["a"]
            restart = "on-failure"
            period_us = 5000
            critical = true
            "#,
        )
        .unwrap();
        let names: Vec<&str> = config.services.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["a", "b", "c"]);
        let b = config.service("b").unwrap();
        assert_eq!(b.restart, RestartPolicy::OnFailure);
        assert_eq!(b.period_us, Some(5000));
        assert!(b.critical);
        assert_eq!(config.service("a").unwrap().heartbeat_timeout_ms, 500);
        assert_eq!(config.settings, StackSettings::default());
    }

    #[test]
    fn the_shipped_stack_configs_are_valid() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        for (file, services) in [("sim.toml", 15), ("hardware.toml", 14), ("fixture.toml", 3)] {
            let config = StackConfig::load(&root.join(file)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(config.services.len(), services, "{file}");
            for (index, (name, service)) in config.services.iter().enumerate() {
                for dependency in &service.depends_on {
                    let at = config
                        .services
                        .iter()
                        .position(|(n, _)| n == dependency)
                        .unwrap();
                    assert!(at < index, "{file}: {name} starts before {dependency}");
                }
            }
        }
    }

    #[test]
    fn services_that_write_into_the_run_folder_run_only_with_one() {
        let text = "[service.a]\nbinary = \"x\"\n[service.rec]\nbinary = \"r\"\nargs = [\"--output-dir\", \"{run_dir}/recording\"]\n";
        let mut with = parse(text).unwrap();
        assert!(with.with_run_dir(Some(Path::new("/runs/run-1"))).is_empty());
        assert_eq!(
            with.service("rec").unwrap().args,
            ["--output-dir", "/runs/run-1/recording"]
        );
        let mut without = parse(text).unwrap();
        assert_eq!(without.with_run_dir(None), ["rec"]);
        assert!(without.service("rec").is_none());
        assert!(without.service("a").is_some());
    }

    #[test]
    fn errors_name_the_file_the_service_and_the_field() {
        let cases = [
            (
                "[service.imu]\nbinary = \"x\"\nrestart = \"sometimes\"\n",
                "configs/test.toml:3: service `imu`, field `restart`: unknown variant `sometimes`",
            ),
            (
                "[service.imu]\nbinary = \"x\"\npriority = \"high\"\n",
                "configs/test.toml:3: service `imu`, field `priority`: invalid type",
            ),
            (
                "[service.imu]\nbinary = \"x\"\nprio = 3\n",
                "service `imu`, field `prio`: unknown field `prio`",
            ),
            (
                "[service.imu]\nargs = []\n",
                "service `imu`: missing field `binary`",
            ),
            (
                "[stack]\ncpu_wake_latency_us = 3000000000\n[service.imu]\nbinary = \"x\"\n",
                "configs/test.toml:2: field `stack.cpu_wake_latency_us`: 3000000000 µs is more than the kernel takes",
            ),
            (
                "[stack]\ncpu_wake_latency_us = -1\n[service.imu]\nbinary = \"x\"\n",
                "field `stack.cpu_wake_latency_us`: invalid value",
            ),
            (
                "[service.imu]\nbinary = \"x\"\npriority = 120\n",
                "configs/test.toml:3: service `imu`, field `priority`: 120 is not a SCHED_FIFO priority",
            ),
            (
                "[service.imu]\nbinary = \"x\"\ndepends_on = [\"gps\"]\n",
                "configs/test.toml:3: service `imu`, field `depends_on`: no service `gps`",
            ),
            (
                "[service.a]\nbinary = \"x\"\ndepends_on = [\"b\"]\n[service.b]\nbinary = \"x\"\ndepends_on = [\"a\"]\n",
                "service `a`, field `depends_on`: dependency cycle among `a`, `b`",
            ),
            (
                "[service.a]\nbinary = \"x\"\nperiod_us = 10\ntrigger = \"sensor/imu\"\n",
                "service `a`, field `trigger`: give either",
            ),
            (
                "[service.a]\nbinary = \"x\"\ntrigger = \"sensor/imuu\"\n",
                "service `a`, field `trigger`: no topic `sensor/imuu`",
            ),
            (
                "[service.a]\nbinary = \"x\"\nperiod_us = 10000\nprewake_us = 200\n",
                "configs/test.toml:4: service `a`, field `prewake_us`: only a data-triggered service",
            ),
            (
                "[service.a]\nbinary = \"x\"\ntrigger = \"sensor/imu\"\nprewake_us = 0\n",
                "service `a`, field `prewake_us`: must be positive",
            ),
            (
                "[service.a]\nbinary = \"x\"\ntrigger = \"sensor/imu\"\ndeadline_us = 500\nprewake_us = 500\n",
                "service `a`, field `prewake_us`: 500 µs is not shorter than the deadline",
            ),
            (
                "[service.rec]\nbinary = \"x\"\nargs = [\"{run_dir}/r\"]\ncritical = true\n",
                "service `rec`, field `critical`: a service that writes into {run_dir}",
            ),
            (
                "[service.rec]\nbinary = \"x\"\nargs = [\"{run_dir}\"]\n[service.b]\nbinary = \"x\"\ndepends_on = [\"rec\"]\n",
                "service `rec`, field `args`: `b` depends on this service",
            ),
            (
                "[stack]\ngrace = 1\n[service.a]\nbinary = \"x\"\n",
                "field `stack.grace`: unknown field",
            ),
            ("[service.a\nbinary = 1", "configs/test.toml:1: "),
            ("", "no services"),
        ];
        for (text, expected) in cases {
            let message = parse(text).expect_err(text).to_string();
            assert!(
                message.contains(expected),
                "for {text:?}\n  got      {message}\n  expected {expected}"
            );
        }
    }
    #[test]
    fn every_numeric_field_refuses_zero_overflow_and_absurd_values_naming_it() {
        // (field, bad value, what the message says); each in a [stack] table or a service.
        let stack_cases = [
            ("stop_grace_ms", "0", "must be positive"),
            ("stop_grace_ms", "18446744073709551615", "at most"),
            ("stop_grace_ms", "60001", "at most"),
            ("backoff_initial_ms", "0", "must be positive"),
            ("backoff_initial_ms", "18446744073709551615", "at most"),
            ("backoff_max_ms", "0", "must be positive"),
            ("backoff_max_ms", "18446744073709551615", "at most"),
            ("max_restarts", "0", "must be positive"),
            ("max_restarts", "4294967295", "at most"),
            (
                "backoff_max_ms",
                "50",
                "less than `backoff_initial_ms` (100 ms)",
            ),
            ("restart_window_ms", "0", "must be positive"),
            ("restart_window_ms", "18446744073709551615", "at most"),
            ("backoff_reset_ms", "0", "must be positive"),
            ("backoff_reset_ms", "18446744073709551615", "at most"),
            ("priority", "0", "not a SCHED_FIFO priority"),
            ("priority", "100", "not a SCHED_FIFO priority"),
            ("priority", "300", "invalid value"),
            ("cpu_wake_latency_us", "4294967296", "invalid value"),
        ];
        for (field, value, expected) in stack_cases {
            let text = format!("[stack]\n{field} = {value}\n[service.a]\nbinary = \"x\"\n");
            let result = std::panic::catch_unwind(|| parse(&text));
            let message = match result {
                Ok(Err(e)) => e.to_string(),
                Ok(Ok(_)) => panic!("[stack] {field} = {value} was accepted"),
                Err(_) => panic!("[stack] {field} = {value} panicked"),
            };
            assert!(
                message.contains(&format!("field `stack.{field}`")) && message.contains(expected),
                "[stack] {field} = {value}\n  got      {message}\n  expected field `stack.{field}`: …{expected}"
            );
        }
        let service_cases = [
            ("heartbeat_timeout_ms", "0", "must be positive"),
            ("heartbeat_timeout_ms", "18446744073709551615", "at most"),
            ("ready_timeout_ms", "0", "must be positive"),
            ("ready_timeout_ms", "18446744073709551615", "at most"),
            ("period_us", "0", "must be positive"),
            ("period_us", "18446744073709551615", "at most"),
            ("deadline_us", "0", "must be positive"),
            ("deadline_us", "18446744073709551615", "at most"),
            ("prewake_us", "18446744073709551615", "at most"),
        ];
        for (field, value, expected) in service_cases {
            let text = format!("[service.a]\nbinary = \"x\"\n{field} = {value}\n");
            let result = std::panic::catch_unwind(|| parse(&text));
            let message = match result {
                Ok(Err(e)) => e.to_string(),
                Ok(Ok(_)) => panic!("service {field} = {value} was accepted"),
                Err(_) => panic!("service {field} = {value} panicked"),
            };
            assert!(
                message.contains(&format!(
                    "configs/test.toml:3: service `a`, field `{field}`"
                )) && message.contains(expected),
                "{field} = {value}\n  got      {message}\n  expected service `a`, field `{field}`: …{expected}"
            );
        }
    }
    #[test]
    fn the_largest_accepted_values_do_not_overflow_where_the_launcher_uses_them() {
        // What the limits let through stays clear of overflow where the launcher computes
        // with it (ms → ns, doubling backoff).
        let text = format!(
            "[stack]\nstop_grace_ms = {}\nbackoff_initial_ms = {m}\nbackoff_max_ms = {m}\n\
             restart_window_ms = {m}\nbackoff_reset_ms = {m}\nmax_restarts = {}\n\
             [service.a]\nbinary = \"x\"\nheartbeat_timeout_ms = {m}\nready_timeout_ms = {m}\n",
            MAX_STOP_GRACE_MS,
            MAX_RESTARTS,
            m = MAX_DURATION_MS
        );
        let config = parse(&text).unwrap_or_else(|e| panic!("{e}"));
        let mut tracker = crate::restart::RestartTracker::new(&config.settings);
        let at = tracker.on_end(u64::MAX / 2, 0, true, RestartPolicy::Always);
        assert!(
            matches!(at, crate::restart::Decision::RestartAt(_)),
            "{at:?}"
        );
    }
}
