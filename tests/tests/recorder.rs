//! The flight recorder as a supervised process: what it records from a live bus, and what a
//! SIGKILL leaves of its file.

use auv_recorder::Recording;
use auv_tests::{Stack, unique_domain, wait_until};
use ipc_types::{Health, Tick, json};
use std::time::{Duration, Instant};

/// A 100 Hz tick publisher and the recorder, on normal scheduling.
const STACK: &str = r#"
[stack]
stop_grace_ms = 3000

[service.clock]
binary = "auv-fixture"
args = ["--publish-ticks"]
period_us = 10000

[service.recorder]
binary = "auv-recorder"
args = ["--output-dir", "{run_dir}/recording", "--flush-ms", "500"]
period_us = 10000
"#;

fn recordings(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.sort();
    files
}

#[test]
fn a_sigkilled_recording_stays_readable_and_the_restarted_recorder_starts_a_new_file() {
    let domain = unique_domain("recorder-kill");
    let run_dir = std::env::temp_dir().join(format!("auv-test-{domain}-run"));
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut stack = Stack::up_with_run_dir(&domain, STACK, &run_dir);
    assert!(
        stack.wait_ready(&["clock", "recorder"], Duration::from_secs(30)),
        "{}",
        stack.log()
    );
    // Three seconds of ticks, then a SIGKILL between two flushes.
    std::thread::sleep(Duration::from_millis(3250));
    let recorder = stack.service("recorder").expect("recorder row");
    let pid = recorder["pid"].as_u64().unwrap() as i32;
    let killed_at = Instant::now();
    // SAFETY: SIGKILL to the recorder process the stack started.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let dir = run_dir.join("recording");
    assert!(
        wait_until(Duration::from_secs(20), || recordings(&dir).len() >= 2
            && stack.service("recorder").is_some_and(
                |r| r["state"] == "ready" && r["pid"].as_u64() != Some(pid as u64)
            )),
        "the recorder was not restarted into a second file: {:?}\n{}",
        recordings(&dir),
        stack.log()
    );
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        stack.terminate(Duration::from_secs(20)),
        Some(0),
        "{}",
        stack.log()
    );

    let files = recordings(&dir);
    assert_eq!(files.len(), 2, "{files:?}");
    // The killed file: cut short, readable up to its last whole chunk.
    let killed = Recording::open(&files[0]).unwrap();
    assert!(!killed.is_complete());
    let contents = killed.contents().unwrap();
    assert!(contents.truncated.is_some());
    let ticks: Vec<Tick> = contents
        .messages
        .iter()
        .filter(|m| m.topic == "diag/tick")
        .map(|m| json::from_json(&m.data).unwrap())
        .collect();
    // 3.25 s at 100 Hz, flushed every 0.5 s: at least 2.5 s of it is in the file.
    assert!(
        ticks.len() >= 250,
        "{} ticks in the killed file",
        ticks.len()
    );
    assert!(
        ticks.len() <= 400,
        "{} ticks in the killed file",
        ticks.len()
    );
    // None lost between the recorder's start and its last flush: consecutive counters.
    for pair in ticks.windows(2) {
        assert_eq!(
            pair[1].header.seq,
            pair[0].header.seq + 1,
            "a gap in the recording"
        );
    }
    assert!(
        contents
            .messages
            .iter()
            .any(|m| m.topic == "health" && json::from_json::<Health>(&m.data).is_ok())
    );

    // The restarted recorder's file was closed by SIGTERM: whole, with a footer.
    let second = Recording::open(&files[1]).unwrap();
    assert!(second.is_complete());
    let contents = second.contents().unwrap();
    assert!(contents.truncated.is_none(), "{:?}", contents.truncated);
    let tick_count = contents
        .messages
        .iter()
        .filter(|m| m.topic == "diag/tick")
        .count();
    let span_s = (contents.messages.last().unwrap().log_time_ns - contents.messages[0].log_time_ns)
        as f64
        / 1e9;
    let rate = tick_count as f64 / span_s;
    assert!(
        (90.0..=110.0).contains(&rate),
        "{tick_count} ticks over {span_s:.2} s"
    );
    assert!(killed_at.elapsed() < Duration::from_secs(40));
    let _ = std::fs::remove_dir_all(&run_dir);
}
