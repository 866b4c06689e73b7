//! `auv-recorder`: records every topic of a domain (or those named) to MCAP files in a folder.
//!
//! A low-priority process: it runs on normal scheduling, drains its subscribers every cycle
//! (10 ms by default; a topic's subscriber buffer holds 40 ms or more of its samples), writes a
//! chunk to the file every `--flush-ms`, syncs the file to disk every `--fsync-ms`, and on
//! SIGTERM writes the file's summary and footer. See `auv_recorder::writer` for what a SIGKILL
//! or a power cut loses. On a full disk it pauses (state degraded, note "disk full: …"), drops
//! and counts what it cannot write (`dropped`), and resumes into a new file when space returns.

use anyhow::Context;
use auv_recorder::tap::{Batch, open_taps};
use auv_recorder::writer::{Cadence, LogOptions, McapLog, REALTIME_MINUS_MONOTONIC_KEY};
use auv_runtime::{CommonArgs, Service, Status, monotonic_ns};
use clap::Parser;
use ipc_types::ServiceState;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tracing::{debug, info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "Record the bus of a domain to MCAP")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Folder the files go to (`recording-000.mcap`, …); created if missing.
    #[arg(long)]
    output_dir: PathBuf,
    /// File name prefix.
    #[arg(long, default_value = "recording")]
    prefix: String,
    /// Write the open chunk to the file this often: what a SIGKILL can lose at most.
    #[arg(long, default_value_t = 1000)]
    flush_ms: u64,
    /// Sync the file to disk (`fdatasync`) this often: what a power cut can lose at most.
    /// At least `--flush-ms`, at most 600000.
    #[arg(long, default_value_t = 5000)]
    fsync_ms: u64,
    /// Close a chunk once it holds this many uncompressed KiB.
    #[arg(long, default_value_t = 4096)]
    chunk_kib: u64,
    /// Start a new file once the current one has this many MiB.
    #[arg(long)]
    rotate_mib: Option<u64>,
    /// Start a new file once the current one spans this many seconds.
    #[arg(long)]
    rotate_s: Option<u64>,
    /// Store chunks uncompressed (default: LZ4).
    #[arg(long)]
    no_compression: bool,
    /// Record only these topics (comma separated; default: every topic of the table).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
}

fn realtime_minus_monotonic_ns() -> i64 {
    let realtime = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    realtime - monotonic_ns() as i64
}

/// The note while the recording is paused after a failed write (`auv status`, the ground link).
fn outage_note(disk_full: bool) -> &'static str {
    if disk_full {
        "disk full: recording paused, retrying"
    } else {
        "write failed: recording paused, retrying"
    }
}

/// Shows the log's pause in the health: degraded with a note while paused, ready again (note
/// cleared) once it writes. Only on a change, so the note is not re-sent every cycle.
fn report_outage(log: &McapLog, status: &mut Status, dropped: auv_runtime::CounterId) {
    match (log.outage(), status.state()) {
        (Some(outage), state) if state != ServiceState::Degraded => {
            status.set_state(ServiceState::Degraded);
            status.set_note(outage_note(outage.disk_full));
        }
        (Some(outage), _) => status.set_note(outage_note(outage.disk_full)),
        (None, ServiceState::Degraded) => {
            status.set_state(ServiceState::Ready);
            status.clear_note();
            info!(
                dropped_total = status.get(dropped),
                "recording resumed into a new file"
            );
        }
        (None, _) => {}
    }
}

/// Logs a failed write: a warning when it pauses the recording, a debug line for a failed
/// retry (one per back-off, up to 5 s apart, while the disk stays full).
fn write_failed(error: &auv_recorder::WriteError, status: &Status) {
    if status.state() == ServiceState::Degraded {
        debug!(%error, "the recording is still paused");
    } else {
        warn!(%error, "cannot write the recording: paused, retrying with back-off (dropped counts what is lost)");
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cadence = Cadence::new(args.flush_ms, args.fsync_ms)?;
    let mut service = Service::start("auv-recorder", &args.common)?;
    let (mut taps, specs) = open_taps(service.bus(), &args.topics)?;
    let clock_offset_ns = realtime_minus_monotonic_ns();
    let metadata = BTreeMap::from([
        (
            "domain".to_owned(),
            service.bus().domain().name().to_owned(),
        ),
        (
            REALTIME_MINUS_MONOTONIC_KEY.to_owned(),
            clock_offset_ns.to_string(),
        ),
        (
            "recorder".to_owned(),
            concat!("auv-recorder ", env!("CARGO_PKG_VERSION")).to_owned(),
        ),
    ]);
    let options = LogOptions {
        dir: args.output_dir.clone(),
        prefix: args.prefix.clone(),
        chunk_bytes: args.chunk_kib.max(1) * 1024,
        compress: !args.no_compression,
        rotate_bytes: args.rotate_mib.map(|m| m.max(1) << 20),
        rotate_ns: args.rotate_s.map(|s| s.max(1) * 1_000_000_000),
        metadata,
        retry_min_ns: LogOptions::RETRY_MIN_NS,
        retry_max_ns: LogOptions::RETRY_MAX_NS,
    };
    let mut log = McapLog::create(options, specs).context("cannot start the recording")?;
    info!(
        dir = %args.output_dir.display(),
        topics = taps.len(),
        "recording"
    );

    let recorded = service.counter("recorded");
    let gaps = service.counter("gaps");
    let write_errors = service.counter("write_err");
    let dropped = service.counter("dropped");
    let bus_errors = service.counter("bus_err");
    let files = service.counter("files");
    let kib = service.counter("kib");
    let mut batch = Batch::with_capacity(1 << 20, 4096);
    let mut last_flush_ns = monotonic_ns();
    let mut last_sync_ns = last_flush_ns;
    let period_ns = service.period_ns(10_000_000);
    let deadline_ns = service.deadline_ns(100_000_000);

    let mut drain = |batch: &mut Batch, log: &mut McapLog, status: &mut auv_runtime::Status| {
        for tap in &mut taps {
            if let Err(error) = tap.drain(batch) {
                status.count(bus_errors);
                warn!(topic = tap.topic(), %error, "cannot receive");
            }
        }
        let (written, error) = batch.write_to(log, clock_offset_ns);
        status.add(recorded, written.messages);
        status.add(write_errors, written.errors);
        status.add(dropped, written.dropped);
        if let Some(error) = error {
            write_failed(&error, status);
        }
        report_outage(log, status, dropped);
        status.set(gaps, taps.iter().map(|t| t.gaps()).sum());
    };

    service.run_periodic(period_ns, deadline_ns, |cycle| {
        drain(&mut batch, &mut log, cycle.status);
        let sync_due = cycle.now_ns.saturating_sub(last_sync_ns) >= cadence.fsync_ns;
        if sync_due || cycle.now_ns.saturating_sub(last_flush_ns) >= cadence.flush_ns {
            last_flush_ns = cycle.now_ns;
            let result = if sync_due {
                last_sync_ns = cycle.now_ns;
                log.sync()
            } else {
                log.flush()
            };
            if let Err(error) = result {
                cycle.status.count(write_errors);
                write_failed(&error, cycle.status);
                report_outage(&log, cycle.status, dropped);
            }
            cycle.status.set(files, log.files().len() as u64);
            cycle.status.set(kib, log.bytes() / 1024);
        }
    })?;
    drain(&mut batch, &mut log, service.status_mut());
    let messages = log.messages();
    let files = log.finish().context("cannot close the recording")?;
    info!(messages, files = ?files, "recording closed");
    Ok(())
}
