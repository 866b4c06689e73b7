//! MCAP files written by `McapLog` and read back by `Recording`: whole, rotated, and cut off as a
//! SIGKILL would leave them.

use auv_recorder::writer::{LogOptions, METADATA_NAME, McapLog, REALTIME_MINUS_MONOTONIC_KEY};
use auv_recorder::{ChannelSpec, Recording};
use ipc_types::{Header, ImuSample, Message, Tick, json};
use std::collections::BTreeMap;
use std::path::PathBuf;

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
