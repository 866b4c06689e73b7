//! `auv-recorder`: records every topic of a domain (or those named) to MCAP files in a folder.
//!
//! A low-priority process: it runs on normal scheduling, drains its subscribers every cycle
//! (10 ms by default; a topic's subscriber buffer holds 40 ms or more of its samples), writes a
//! chunk to the file every `--flush-ms`, and on SIGTERM writes the file's summary and footer.
//! See `auv_recorder::writer` for what a SIGKILL loses.

use anyhow::Context;
use auv_recorder::tap::{Batch, open_taps};
use auv_recorder::writer::{LogOptions, McapLog, REALTIME_MINUS_MONOTONIC_KEY};
use auv_runtime::{CommonArgs, Service, monotonic_ns};
use clap::Parser;
use std::collections::BTreeMap;
use std::path::PathBuf;
use tracing::{info, warn};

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

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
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
    let bus_errors = service.counter("bus_err");
    let files = service.counter("files");
    let kib = service.counter("kib");
    let flush_ns = args.flush_ms.max(1) * 1_000_000;
    let mut batch = Batch::with_capacity(1 << 20, 4096);
    let mut last_flush_ns = monotonic_ns();
    let mut warned_write = false;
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
        if let Some(error) = error
            && !warned_write
        {
            warn!(%error, "cannot write the recording (counted in write_err; warned once)");
            warned_write = true;
        }
        status.set(gaps, taps.iter().map(|t| t.gaps()).sum());
    };

    service.run_periodic(period_ns, deadline_ns, |cycle| {
        drain(&mut batch, &mut log, cycle.status);
        if cycle.now_ns.saturating_sub(last_flush_ns) >= flush_ns {
            last_flush_ns = cycle.now_ns;
            if let Err(error) = log.flush() {
                cycle.status.count(write_errors);
                warn!(%error, "cannot flush the recording");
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
