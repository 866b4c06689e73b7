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
    stack.stop_cleanly();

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

/// A size-limited tmpfs of the test's own, mounted at `dir` and unmounted (then removed) when
/// dropped: a full disk that fills in milliseconds and never touches the machine's own disk.
struct SmallDisk {
    dir: std::path::PathBuf,
}

impl SmallDisk {
    /// Mounts a tmpfs of `size_kib` at `dir` (created); `Err` with the reason where mounting
    /// is not allowed (not root, or a container without CAP_SYS_ADMIN).
    fn mount(dir: &std::path::Path, size_kib: u64) -> Result<Self, String> {
        use std::ffi::CString;
        use std::os::unix::ffi::OsStrExt;
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let target = CString::new(dir.as_os_str().as_bytes()).map_err(|e| e.to_string())?;
        let options = CString::new(format!("size={size_kib}k")).map_err(|e| e.to_string())?;
        // SAFETY: NUL-terminated strings that outlive the call.
        let rc = unsafe {
            libc::mount(
                c"tmpfs".as_ptr(),
                target.as_ptr(),
                c"tmpfs".as_ptr(),
                0,
                options.as_ptr().cast(),
            )
        };
        if rc != 0 {
            return Err(format!(
                "cannot mount a tmpfs at {}: {}",
                dir.display(),
                std::io::Error::last_os_error()
            ));
        }
        Ok(Self {
            dir: dir.to_owned(),
        })
    }

    /// Fills the file system with `filler` (64 KiB at a time, until the kernel says it is full)
    /// and returns its path.
    fn fill(&self) -> std::path::PathBuf {
        use std::io::Write;
        let path = self.dir.join("filler");
        let mut file = std::fs::File::create(&path).expect("create the filler");
        let block = vec![0x5a_u8; 64 * 1024];
        // A 2 MiB file system is full after 32 blocks; the bound only keeps the loop finite.
        for _ in 0..10_000 {
            match file.write(&block) {
                Ok(0) => break,
                Ok(_) => {}
                Err(error) => {
                    assert_eq!(
                        error.kind(),
                        std::io::ErrorKind::StorageFull,
                        "filling the small disk: {error}"
                    );
                    break;
                }
            }
        }
        path
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        use std::os::unix::ffi::OsStrExt;
        if let Ok(target) = std::ffi::CString::new(self.dir.as_os_str().as_bytes()) {
            // SAFETY: a NUL-terminated path; MNT_DETACH so a leftover open file cannot keep it.
            unsafe { libc::umount2(target.as_ptr(), libc::MNT_DETACH) };
        }
        let _ = std::fs::remove_dir(&self.dir);
    }
}

/// The ticks in `files` published after `realtime_ns`.
fn ticks_after(files: &[std::path::PathBuf], realtime_ns: u64) -> usize {
    files
        .iter()
        .filter_map(|f| Recording::open(f).ok()?.contents().ok())
        .flat_map(|c| c.messages)
        .filter(|m| m.topic == "diag/tick" && m.log_time_ns > realtime_ns)
        .count()
}

fn realtime_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[test]
fn on_a_full_disk_the_recorder_backs_off_reports_degraded_and_resumes() {
    let domain = unique_domain("recorder-full");
    let run_dir = std::env::temp_dir().join(format!("auv-test-{domain}-run"));
    let _ = std::fs::remove_dir_all(&run_dir);
    let dir = run_dir.join("recording");
    // Declared before the stack, so it is unmounted after the stack has stopped.
    let disk = match SmallDisk::mount(&dir, 2048) {
        Ok(disk) => disk,
        Err(reason) => {
            // The writer's own test (services/recorder/tests/files.rs) covers the same
            // behaviour with an injected ENOSPC where no file system can be mounted.
            eprintln!("skipped: {reason}");
            return;
        }
    };
    let config = STACK.replace(r#""500""#, r#""200""#);
    let mut stack = Stack::up_with_run_dir(&domain, &config, &run_dir);
    assert!(
        stack.wait_ready(&["clock", "recorder"], Duration::from_secs(30)),
        "{}",
        stack.log()
    );
    std::thread::sleep(Duration::from_millis(1500));
    let before = recordings(&dir);
    assert_eq!(before.len(), 1, "{before:?}");

    // The disk fills: the recorder stops writing, says so, and makes no more files.
    let filler = disk.fill();
    let degraded = wait_until(Duration::from_secs(10), || {
        stack
            .service("recorder")
            .is_some_and(|r| r["state"] == "degraded")
    });
    std::thread::sleep(Duration::from_secs(5));
    let while_full: Vec<_> = recordings(&dir)
        .into_iter()
        .filter(|p| p != &filler)
        .collect();
    let row = stack.service("recorder").expect("recorder row");
    eprintln!(
        "disk full for 5 s: {} files (1 before), recorder {} restarts {}, note {:?}",
        while_full.len(),
        row["state"],
        row["restarts"],
        row["note"]
    );
    assert!(
        degraded
            && while_full.len() <= before.len() + 1
            && row["state"] == "degraded"
            && row["note"]
                .as_str()
                .is_some_and(|n| n.contains("disk full")),
        "with the disk full for 5 s: {} files (first {:?}, last {:?}), recorder {}, note {}",
        while_full.len(),
        while_full.first(),
        while_full.last(),
        row["state"],
        row["note"]
    );

    // Space returns: the recorder writes again and is ready, with no note.
    std::fs::remove_file(&filler).expect("remove the filler");
    let space_back_ns = realtime_ns();
    let back = Instant::now();
    let resumed = wait_until(Duration::from_secs(45), || {
        stack
            .service("recorder")
            .is_some_and(|r| r["state"] == "ready" && r["note"] == "")
    });
    let row = stack.service("recorder").expect("recorder row");
    assert!(
        resumed,
        "{:.1} s after space returned: recorder {}, note {}",
        back.elapsed().as_secs_f64(),
        row["state"],
        row["note"]
    );
    eprintln!(
        "ready again {:.1} s after space returned",
        back.elapsed().as_secs_f64()
    );
    assert_eq!(row["restarts"], 0, "{}", stack.log());
    std::thread::sleep(Duration::from_secs(1));
    stack.stop_cleanly();

    let files = recordings(&dir);
    // Every file holds messages (no header-only files), the first one up to the full disk.
    for file in &files {
        let contents = Recording::open(file).unwrap().contents().unwrap();
        assert!(
            contents.messages.iter().any(|m| m.topic == "diag/tick"),
            "{} holds no ticks",
            file.display()
        );
    }
    let recorded_after = ticks_after(&files, space_back_ns);
    assert!(
        recorded_after >= 50,
        "{recorded_after} ticks recorded after space returned"
    );
    let last = Recording::open(files.last().unwrap()).unwrap();
    assert!(last.is_complete(), "{}", files.last().unwrap().display());
    let health = last
        .contents()
        .unwrap()
        .last_health("recorder")
        .expect("the recorder's health in its recording");
    eprintln!(
        "{} files; {recorded_after} ticks after space returned; recorder counters {:?}",
        files.len(),
        health
            .counters()
            .iter()
            .map(|c| (c.name.as_str().to_owned(), c.value))
            .collect::<Vec<_>>()
    );
    assert!(health.counter("dropped").is_some_and(|n| n > 0));
    drop(stack);
    drop(disk);
    let _ = std::fs::remove_dir_all(&run_dir);
}
