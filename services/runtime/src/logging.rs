//! Logging for service processes: `tracing` to stderr, filtered by `AUV_LOG` (default `info`),
//! every line tagged with the service's name.

use tracing_subscriber::EnvFilter;

/// Installs the process's subscriber once; later calls do nothing.
pub fn init(service: &str) {
    let filter = EnvFilter::try_from_env("AUV_LOG").unwrap_or_else(|_| EnvFilter::new("info"));
    let installed = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init()
        .is_ok();
    if installed {
        // Keep the service's name on every line: enter a span for the life of the process.
        let span = tracing::info_span!("svc", name = %service);
        std::mem::forget(span.entered());
    }
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}
