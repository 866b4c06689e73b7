//! MCAP files written by `McapLog` and read back by `Recording`: whole, rotated, cut off as a
//! SIGKILL would leave them, and on a disk that fills up and frees again.

use auv_recorder::writer::{
    LogOptions, METADATA_NAME, McapLog, OpenSink, REALTIME_MINUS_MONOTONIC_KEY, SegmentSink,
};
use auv_recorder::{ChannelSpec, Recording, WriteError};
use ipc_types::{Header, ImuSample, Message, Tick, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("auv-recorder-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn specs() -> Vec<ChannelSpec> {
    vec![
        ChannelSpec {
            topic: "sensor/imu".into(),
            schema_name: ImuSample::schema_name().into(),
            schema: json::schema::<ImuSample>().to_string().into_bytes(),
        },
        ChannelSpec {
            topic: "diag/tick".into(),
            schema_name: Tick::schema_name().into(),
            schema: json::schema::<Tick>().to_string().into_bytes(),
        },
    ]
}

fn options(dir: &std::path::Path) -> LogOptions {
    LogOptions {
        dir: dir.to_owned(),
        prefix: "recording".into(),
        chunk_bytes: 64 * 1024,
        compress: true,
        rotate_bytes: None,
        rotate_ns: None,
        metadata: BTreeMap::from([(REALTIME_MINUS_MONOTONIC_KEY.to_owned(), "42".to_owned())]),
        retry_min_ns: LogOptions::RETRY_MIN_NS,
        retry_max_ns: LogOptions::RETRY_MAX_NS,
    }
}

fn imu(seq: u64) -> ImuSample {
    ImuSample {
        header: Header {
            seq,
            stamp_ns: 1_000_000 * seq,
            ..Header::default()
        },
        angular_rate_radps: [0.01 * seq as f64, f64::NAN, -1.0 / 3.0],
        ..ImuSample::default()
    }
}

#[test]
fn a_closed_file_holds_every_message_with_its_schema_and_clock() {
    let dir = temp_dir("closed");
    let mut log = McapLog::create(options(&dir), specs()).unwrap();
    for seq in 1..=500u64 {
        log.write(0, seq as u32, 10 * seq, &json::to_json(&imu(seq)))
            .unwrap();
        if seq % 10 == 0 {
            let tick = Tick {
                counter: seq,
                ..Tick::default()
            };
            log.write(1, seq as u32, 10 * seq, &json::to_json(&tick))
                .unwrap();
        }
    }
    let files = log.finish().unwrap();
    assert_eq!(files.len(), 1);
    let recording = Recording::open(&files[0]).unwrap();
    assert!(recording.is_complete());
    assert_eq!(recording.realtime_minus_monotonic_ns().unwrap(), 42);
    let contents = recording.contents().unwrap();
    assert!(contents.truncated.is_none(), "{:?}", contents.truncated);
    let imus: Vec<_> = contents
        .messages
        .iter()
        .filter(|m| m.topic == "sensor/imu")
        .collect();
    let ticks = contents
        .messages
        .iter()
        .filter(|m| m.topic == "diag/tick")
        .count();
    assert_eq!(imus.len(), 500);
    assert_eq!(ticks, 50);
    assert_eq!(imus[0].schema_name, ImuSample::schema_name());
    let back: ImuSample = json::from_json(&imus[499].data).unwrap();
    assert_eq!(back.header.seq, 500);
    assert!(back.angular_rate_radps[1].is_nan());
    assert_eq!(
        back.angular_rate_radps[0].to_bits(),
        (0.01 * 500.0f64).to_bits()
    );
    // Compressed: well under the JSON it holds.
    let json_bytes: usize = contents.messages.iter().map(|m| m.data.len()).sum();
    let file_bytes = std::fs::metadata(&files[0]).unwrap().len() as usize;
    assert!(
        file_bytes < json_bytes / 2,
        "{file_bytes} B of file for {json_bytes} B of JSON"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn what_was_flushed_survives_a_writer_that_never_closes() {
    let dir = temp_dir("killed");
    let mut log = McapLog::create(options(&dir), specs()).unwrap();
    for seq in 1..=300u64 {
        log.write(0, seq as u32, seq, &json::to_json(&imu(seq)))
            .unwrap();
    }
    log.flush().unwrap();
    // Written but not flushed: in the open chunk in memory, as at a SIGKILL.
    for seq in 301..=350u64 {
        log.write(0, seq as u32, seq, &json::to_json(&imu(seq)))
            .unwrap();
    }
    let path = log.files()[0].clone();
    // Read the file as the writer left it, then drop the writer without closing it.
    let recording = Recording::open(&path).unwrap();
    std::mem::forget(log);
    assert!(!recording.is_complete());
    let contents = recording.contents().unwrap();
    assert!(contents.truncated.is_some());
    assert_eq!(contents.messages.len(), 300);
    let last: ImuSample = json::from_json(&contents.messages[299].data).unwrap();
    assert_eq!(last.header.seq, 300);
    assert_eq!(recording.metadata()[REALTIME_MINUS_MONOTONIC_KEY], "42");
    let _ = METADATA_NAME;
    // A torn last chunk (killed during the write) reads as far as the whole ones.
    let bytes = std::fs::read(&path).unwrap();
    let torn = dir.join("torn.mcap");
    let mut cut = bytes.clone();
    let mut log2 = McapLog::create(
        LogOptions {
            prefix: "second".into(),
            ..options(&dir)
        },
        specs(),
    )
    .unwrap();
    for seq in 1..=100u64 {
        log2.write(0, seq as u32, seq, &json::to_json(&imu(seq)))
            .unwrap();
    }
    log2.flush().unwrap();
    let whole = std::fs::read(&log2.files()[0]).unwrap();
    std::mem::forget(log2);
    // The first file's bytes followed by half of another chunk.
    let tail = &whole[whole.len() / 2..];
    cut.extend_from_slice(tail);
    std::fs::write(&torn, &cut).unwrap();
    let contents = Recording::open(&torn).unwrap().contents().unwrap();
    assert!(contents.truncated.is_some());
    assert_eq!(contents.messages.len(), 300);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn files_rotate_by_size_and_each_is_whole() {
    let dir = temp_dir("rotate");
    let mut options = options(&dir);
    options.rotate_bytes = Some(20 * 1024);
    options.chunk_bytes = 8 * 1024;
    let mut log = McapLog::create(options, specs()).unwrap();
    for seq in 1..=2000u64 {
        log.write(0, seq as u32, seq, &json::to_json(&imu(seq)))
            .unwrap();
    }
    let files = log.finish().unwrap();
    assert!(files.len() >= 3, "{files:?}");
    let mut seqs = Vec::new();
    for file in &files {
        let recording = Recording::open(file).unwrap();
        assert!(recording.is_complete(), "{}", file.display());
        let contents = recording.contents().unwrap();
        assert!(contents.truncated.is_none());
        for message in contents.messages {
            seqs.push(
                json::from_json::<ImuSample>(&message.data)
                    .unwrap()
                    .header
                    .seq,
            );
        }
        // Not far past the limit: rotation happens at the first message over it.
        assert!(std::fs::metadata(file).unwrap().len() < 64 * 1024);
    }
    assert_eq!(seqs, (1..=2000).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn not_an_mcap_file_is_a_clear_error() {
    let dir = temp_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("notes.mcap");
    std::fs::write(&path, b"hello").unwrap();
    let error = Recording::open(&path).err().unwrap().to_string();
    assert!(error.contains("not an MCAP file"), "{error}");
    let error = Recording::open(&dir.join("missing.mcap"))
        .err()
        .unwrap()
        .to_string();
    assert!(error.contains("cannot read"), "{error}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The fake clock of the full-disk tests (ns): they move it, so the back-off is exact and the
/// tests take no time waiting.
static FAKE_NOW_NS: AtomicU64 = AtomicU64::new(0);

fn fake_now_ns() -> u64 {
    FAKE_NOW_NS.load(Ordering::Relaxed)
}

/// A disk with `free` bytes left, shared by every file a log opens on it: real files in the
/// test's folder, but a write past the free space is cut short and the next one fails with
/// ENOSPC, as on a full file system. Creating a file always works (as on tmpfs, whose inodes
/// are not its data). Counts the syncs asked of it.
#[derive(Clone, Default)]
struct FakeDisk {
    free: Arc<AtomicU64>,
    syncs: Arc<AtomicU64>,
}

/// ENOSPC on Linux.
const ENOSPC: i32 = 28;

struct FakeFile {
    file: std::fs::File,
    disk: FakeDisk,
}

impl FakeDisk {
    fn with_free(bytes: u64) -> Self {
        let disk = Self::default();
        disk.free.store(bytes, Ordering::Relaxed);
        disk
    }

    fn opener(&self) -> OpenSink {
        let disk = self.clone();
        Box::new(move |path| {
            let file = std::fs::File::create(path)?;
            Ok(Box::new(FakeFile {
                file,
                disk: disk.clone(),
            }) as Box<dyn SegmentSink>)
        })
    }
}

impl Write for FakeFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let free = self.disk.free.load(Ordering::Relaxed);
        if free == 0 && !buf.is_empty() {
            return Err(std::io::Error::from_raw_os_error(ENOSPC));
        }
        let n = buf.len().min(usize::try_from(free).unwrap_or(usize::MAX));
        let n = self.file.write(&buf[..n])?;
        self.disk.free.fetch_sub(n as u64, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl SegmentSink for FakeFile {
    fn sync(&mut self) -> std::io::Result<()> {
        self.disk.syncs.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

fn mcap_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
}

/// What writing at 100 Hz for a while did.
#[derive(Debug, Default)]
struct Tally {
    written: u64,
    paused: u64,
    failed: u64,
}

/// Writes an IMU sample every 10 ms of the fake clock for `duration_ns`, flushing every 0.2 s,
/// as the recorder does.
fn write_for(log: &mut McapLog, seq: &mut u64, duration_ns: u64) -> Tally {
    let mut tally = Tally::default();
    let end_ns = fake_now_ns() + duration_ns;
    while fake_now_ns() < end_ns {
        let now_ns = FAKE_NOW_NS.fetch_add(10_000_000, Ordering::Relaxed) + 10_000_000;
        *seq += 1;
        match log.write(0, *seq as u32, now_ns, &json::to_json(&imu(*seq))) {
            Ok(()) => tally.written += 1,
            Err(WriteError::Paused) => tally.paused += 1,
            Err(_) => tally.failed += 1,
        }
        if seq.is_multiple_of(20) && log.flush().is_err() {
            tally.failed += 1;
        }
    }
    tally
}

#[test]
fn on_a_full_disk_the_log_pauses_makes_no_empty_files_and_resumes() {
    let dir = temp_dir("full");
    let disk = FakeDisk::with_free(1 << 20);
    let mut options = options(&dir);
    options.retry_min_ns = 100_000_000;
    options.retry_max_ns = 1_000_000_000;
    let mut log = McapLog::create_with(options, specs(), disk.opener(), fake_now_ns).unwrap();
    let mut seq = 0;
    let before = write_for(&mut log, &mut seq, 2_000_000_000);
    assert_eq!((before.written, before.failed), (200, 0), "{before:?}");
    assert!(log.outage().is_none());

    // The disk fills: 10 s at 100 Hz.
    disk.free.store(0, Ordering::Relaxed);
    let full = write_for(&mut log, &mut seq, 10_000_000_000);
    let files = mcap_files(&dir);
    let outage = log.outage().copied();
    eprintln!(
        "disk full for 10 s: {full:?}, {} files, outage {outage:?}",
        files.len()
    );
    assert_eq!(
        files.len(),
        1,
        "files made while the disk was full for 10 s: {} ({:?} … {:?})",
        files.len(),
        files.first(),
        files.last()
    );
    let outage = outage.expect("the log is paused");
    assert!(outage.disk_full, "{outage:?}");
    // Retries 0.1, 0.3, 0.7, 1.5, 2.5 … 9.5 s after the failure: a dozen failures, not 1000.
    assert!(
        (5..=15).contains(&full.failed),
        "{} failed writes in 10 s",
        full.failed
    );
    assert!(full.paused >= 950, "{full:?}");
    assert_eq!(outage.dropped, full.paused);
    // The first file still reads up to its last whole chunk.
    let first = Recording::open(&files[0]).unwrap().contents().unwrap();
    assert!(first.messages.len() >= 180, "{}", first.messages.len());

    // Space returns: within the longest back-off (1 s) the log writes again, to a new file.
    disk.free.store(u64::MAX / 2, Ordering::Relaxed);
    let back = write_for(&mut log, &mut seq, 1_000_000_000);
    assert!(log.outage().is_none(), "{:?}", log.outage());
    assert!(back.written >= 1, "{back:?}");
    let after = write_for(&mut log, &mut seq, 1_000_000_000);
    assert_eq!((after.written, after.failed), (100, 0), "{after:?}");
    let files = log.finish().unwrap();
    assert_eq!(files, mcap_files(&dir));
    assert_eq!(files.len(), 2, "{files:?}");
    let second = Recording::open(&files[1]).unwrap();
    assert!(second.is_complete());
    let count = second.contents().unwrap().messages.len() as u64;
    assert_eq!(count, back.written + after.written);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sync_reaches_the_disk_and_a_finished_file_is_synced() {
    let dir = temp_dir("sync");
    let disk = FakeDisk::with_free(u64::MAX / 2);
    let mut log = McapLog::create_with(options(&dir), specs(), disk.opener(), fake_now_ns).unwrap();
    for seq in 1..=50u64 {
        log.write(0, seq as u32, seq, &json::to_json(&imu(seq)))
            .unwrap();
    }
    log.flush().unwrap();
    assert_eq!(
        disk.syncs.load(Ordering::Relaxed),
        0,
        "a flush does not sync"
    );
    log.sync().unwrap();
    assert_eq!(disk.syncs.load(Ordering::Relaxed), 1);
    // What the sync covered is in the file: the 50 messages.
    let contents = Recording::open(&log.files()[0])
        .unwrap()
        .contents()
        .unwrap();
    assert_eq!(contents.messages.len(), 50);
    log.finish().unwrap();
    assert_eq!(
        disk.syncs.load(Ordering::Relaxed),
        2,
        "finish syncs the closed file"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
