//! Logging for service processes: `tracing` to stderr, filtered by `AUV_LOG` (default `info`),
//! every line tagged with the service's name.
//!
//! `AUV_LOG` takes a level (`debug`) or comma-separated `target=level` directives
//! (`info,auv_estimator=debug`), as `RUST_LOG` does without span and field filters; those would
//! need `tracing-subscriber`'s regex-based `EnvFilter`, which adds about 0.5 MB to every service
//! binary, all of it locked in memory by `mlockall`.

pub use tracing_subscriber::filter::LevelFilter;
use tracing_subscriber::filter::Targets;
use tracing_subscriber::prelude::*;

/// The variable that sets the log filter.
pub const LOG_VARIABLE: &str = "AUV_LOG";

/// The filter `AUV_LOG` asks for: `info` when it is unset; when it cannot be parsed, `info` and
/// the reason, to be logged once the subscriber is up.
pub fn filter_from_env() -> (Targets, Option<String>) {
    filter_from_env_or(LevelFilter::INFO)
}

/// As [`filter_from_env`], with `level` when `AUV_LOG` is unset or cannot be parsed.
pub fn filter_from_env_or(level: LevelFilter) -> (Targets, Option<String>) {
    let default = Targets::new().with_default(level);
    match std::env::var(LOG_VARIABLE) {
        Err(_) => (default, None),
        Ok(text) => match text.parse::<Targets>() {
            Ok(targets) => (targets, None),
            Err(e) => (
                default,
                Some(format!(
                    "{LOG_VARIABLE}={text:?} is not a log filter ({e}); using {level}"
                )),
            ),
        },
    }
}

/// Installs a stderr subscriber with `AUV_LOG`'s filter; false when one was installed already.
pub fn install_stderr_subscriber() -> bool {
    install_stderr_subscriber_or(LevelFilter::INFO)
}

/// As [`install_stderr_subscriber`], logging at `level` when `AUV_LOG` is unset (a tool whose
/// output is its figures, running services in its own process).
pub fn install_stderr_subscriber_or(level: LevelFilter) -> bool {
    let (filter, problem) = filter_from_env_or(level);
    let stderr_layer = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false);
    let installed = tracing_subscriber::registry()
        .with(stderr_layer)
        .with(filter)
        .try_init()
        .is_ok();
    if let (true, Some(problem)) = (installed, problem) {
        tracing::warn!("{problem}");
    }
    installed
}

/// Installs the process's subscriber once; later calls do nothing.
pub fn init(service: &str) {
    if install_stderr_subscriber() {
        // Keep the service's name on every line: enter a span for the life of the process.
        let span = tracing::info_span!("svc", name = %service);
        std::mem::forget(span.entered());
    }
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing::Level;

    #[test]
    fn directives_parse_per_target_and_bad_ones_are_refused() {
        let targets: Targets = "warn,auv_estimator=debug".parse().unwrap();
        assert!(targets.would_enable("auv_estimator::filter", &Level::DEBUG));
        assert!(!targets.would_enable("auv_control", &Level::INFO));
        assert!(targets.would_enable("auv_control", &Level::WARN));
        assert!("auv_estimator=loud".parse::<Targets>().is_err());
    }
}
