//! `auv-bench all --quick` (loop, ipc, e2e against the whole simulated stack, spin-then-sleep): the harness
//! runs every case and writes its JSON, its markdown report and its plots; the e2e part sees
//! whole IMU → actuator chains in both phases; and no flight service allocates on the heap in
//! its loop, publishing included (see services/runtime/tests/zero_alloc.rs). No timing is
//! asserted.

use auv_tests::{bin, workspace_root};
use std::process::Command;

/// The flight services checked: the data-triggered chain, the IMU driver at its head, the
/// mass-shifter servo and the ground link.
const FLIGHT_SERVICES: [&str; 6] = [
    "estimator",
    "control",
    "actuators",
    "mass-shifter",
    "imu",
    "telemetry",
];

/// The JSON a bench run wrote to `path`, once it has exited successfully (its output shown
/// otherwise).
fn json_of_successful_run(
    output: &std::process::Output,
    path: &std::path::Path,
) -> serde_json::Value {
    assert!(
        output.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_quick_bench_runs_every_case_and_the_flight_loops_allocate_nothing() {
    let dir = std::env::temp_dir().join(format!("auv-bench-all-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let report = dir.join("bench.json");
    let markdown = dir.join("bench.md");
    let output = Command::new(bin("auv-bench"))
        .arg("--json")
        .arg(&report)
        .args(["all", "--quick", "--report"])
        .arg(&markdown)
        .env(
            "AUV_STATE_DIR",
            std::env::temp_dir().join("auv-bench-e2e-state"),
        )
        .current_dir(workspace_root())
        .output()
        .expect("auv-bench runs");
    let json = json_of_successful_run(&output, &report);

    // The machine, and every loop and IPC case with its percentiles in order.
    let machine = &json["machine"];
    assert!(machine["cores"].as_u64().unwrap() >= 1, "{machine}");
    assert!(!machine["kernel"].as_str().unwrap().is_empty(), "{machine}");
    assert!(machine["sched_fifo_granted"].is_boolean(), "{machine}");
    // Every IPC case ran where it was pinned. Until the CPU count came from the machine rather
    // than the pinned process's own mask, every peer inherited the bench's CPU and stayed on it.
    let placement = machine["placement"].as_str().unwrap();
    if machine["pinning_granted"] == true {
        assert!(
            !placement.contains("NOT as asked"),
            "the IPC cases did not run where they were pinned: {placement}"
        );
    }
    let cases = json["cases"].as_array().unwrap();
    let group = |g: &str| cases.iter().filter(|c| c["group"] == g).count();
    // 3 rates × 2 loops × (normal, FIFO where granted) × (idle, loaded); 10 transports (three
    // polled, five sleeping, the pipe and futex floors) × 3 sizes less the floors' four, plus
    // the crossbeam channel and the cache-line floor beside each size's polled cases.
    let policies = if machine["sched_fifo_granted"] == true {
        2
    } else {
        1
    };
    // cyclictest (rt-tests), where it is installed: one row per rate and load, FIFO only.
    let cyclictest_installed = std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|dir| dir.join("cyclictest").is_file())
    });
    let cyclictest_rows = if cyclictest_installed && policies == 2 {
        6
    } else {
        0
    };
    assert_eq!(group("loop"), 12 * policies + cyclictest_rows, "{cases:?}");
    assert_eq!(
        cases
            .iter()
            .filter(|c| c["name"].as_str().unwrap().starts_with("cyclictest"))
            .count(),
        cyclictest_rows,
        "{cases:?}"
    );
    assert!(group("ipc") >= 28, "{cases:?}");
    // The sleeping cases again under configs/sim.toml's wake-up latency limit (0 µs), where
    // it may be held (root): the three iceoryx2 events at each size and the two bare wakes;
    // where it was refused, none, and the report says why.
    let held = &json["sleeping_held"];
    assert_eq!(held["limit_us"], 0, "{held}");
    if held["refused"].is_null() {
        assert_eq!(group("ipc-held"), 11, "{cases:?}");
        assert!(
            cases.iter().any(|c| c["name"]
                == "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping, 64 B, CPUs' wake-up latency held at 0 µs"),
            "{cases:?}"
        );
    } else {
        assert_eq!(group("ipc-held"), 0, "{cases:?}");
    }
    for polled in [
        "iceoryx2 pub-sub used directly (its own service, no bus), receiver polling, 64 B",
        "Unix datagram socket, receiver polling, 64 B",
        "UDP loopback, receiver polling, 64 B",
        "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping, 64 B",
        "iceoryx2 pub-sub + iceoryx2's socket event, receiver sleeping, 64 B",
        "iceoryx2 pub-sub + iceoryx2's semaphore event, receiver sleeping, 64 B",
        "floor: futex wake, shared word (sleeping), 64 B",
    ] {
        assert!(
            cases.iter().any(|c| c["name"] == polled),
            "no {polled:?} in {cases:?}"
        );
    }
    // The event wait, four spin margins, two early wakes, the event wait again.
    assert_eq!(group("spin"), 8, "{cases:?}");
    for c in cases {
        let p = |k: &str| c[k].as_u64().unwrap();
        assert!(p("samples") > 0, "{c}");
        assert!(
            p("p50_ns") <= p("p99_ns")
                && p("p99_ns") <= p("p999_ns")
                && p("p999_ns") <= p("max_ns"),
            "{c}"
        );
        if c["group"] == "loop" {
            assert!(
                c["cycles"].as_u64().unwrap() > 0 && c["deadline_misses"].is_u64(),
                "{c}"
            );
        }
    }
    assert!(cases.iter().any(|c| c["size_bytes"] == 65536), "{cases:?}");

    // The report, with ratios against the baselines, and its three plots.
    let md = std::fs::read_to_string(&markdown).unwrap();
    for section in [
        "## Targets",
        "bus chain p99 ≤",
        "(iceoryx2 used directly, without the bus: ",
        "iceoryx2 + the bus's futex event p99 ≤ 1.2 × the bare wake's",
        "early wake missed",
        "zero heap allocations per cycle",
        "under 10 MB resident",
        "## Loops",
        "## IPC",
        "## End to end",
        "÷ reference",
        "÷ floor",
        "÷ bare hop",
        "## Spin-then-sleep",
        "÷ event",
    ] {
        assert!(md.contains(section), "no {section:?} in the report:\n{md}");
    }
    for plot in [
        "bench-loop.svg",
        "bench-ipc.svg",
        "bench-e2e.svg",
        "bench-spin.svg",
    ] {
        let svg = std::fs::read_to_string(dir.join(plot)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("<polyline"),
            "{plot}"
        );
        assert!(md.contains(plot), "the report does not show {plot}");
    }
    let _ = std::fs::remove_dir_all(&dir);

    // Spinning costs CPU the event wait does not: with a 2 ms margin at 100 Hz the receiver
    // spins up to 2 ms of every 10 ms, against a few µs per sample to wake and take one.
    let spin = json["spin"].as_array().unwrap();
    let cpu = |margin: Option<u64>| {
        spin.iter()
            .find(|c| c["margin_us"].as_u64() == margin)
            .and_then(|c| c["cpu_us_per_sample"].as_f64())
            .unwrap()
    };
    assert!(
        cpu(Some(2000)) > cpu(None),
        "spinning 2 ms per sample cost {} µs of CPU, the event wait {} µs: {spin:?}",
        cpu(Some(2000)),
        cpu(None)
    );
    for c in spin {
        assert!(c["fallbacks"].is_u64() && c["cpu_percent"].is_f64(), "{c}");
    }

    // The chain's baselines: the bare hop between CPUs, on the chain's CPU, and there with
    // the caches flushed before each round trip.
    for baseline in [
        "bare_event_hop",
        "bare_event_hop_same_cpu",
        "bare_event_hop_cold",
    ] {
        let row = &json["e2e"][baseline];
        assert!(row["samples"].as_u64().unwrap() >= 100, "{baseline}: {row}");
        assert!(row["p50_us"].as_f64().unwrap() > 0.0, "{baseline}: {row}");
    }
    assert!(json["e2e"]["cold_flush_bytes"].as_u64().unwrap() >= 8 << 20);
    let phases = json["e2e"]["phases"].as_array().unwrap();
    let names: Vec<&str> = phases.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names.first(), Some(&"idle"), "{names:?}");
    assert_eq!(names.last(), Some(&"loaded"), "{names:?}");
    assert!(
        names.iter().any(|n| n.contains("polled when idle")),
        "{names:?}"
    );
    for phase in phases {
        let name = phase["name"].as_str().unwrap();
        // The idle pollers ran, on the CPUs named, and used CPU: a spinner that failed to start
        // would leave the phase an idle one under another name. (Under SCHED_IDLE a spinner
        // gets almost nothing beside a busy normal task, which another test may run: 1 %.)
        let pollers = &phase["idle_pollers"];
        if name.contains("polled when idle") {
            let cpus = pollers["cpus"].as_array().unwrap();
            assert!(!cpus.is_empty(), "{name}: {pollers}");
            let percent = pollers["cpu_percent"].as_f64().unwrap();
            assert!(
                percent > 1.0,
                "{name}: the spinners used {percent:.1} % of a CPU"
            );
        } else {
            assert!(pollers.is_null(), "{name}: {pollers}");
        }
        // 5 s of a 100 Hz chain: 500; a loaded VM may lose some, never most.
        let chains = phase["chains"].as_u64().unwrap();
        assert!(chains >= 200, "{name}: {chains} whole chains");
        for hop in phase["hops"].as_array().unwrap() {
            assert!(hop["samples"].as_u64().unwrap() >= 200, "{name}: {hop}");
            let (p50, p99) = (
                hop["p50_us"].as_f64().unwrap(),
                hop["p99_us"].as_f64().unwrap(),
            );
            assert!(p50 > 0.0 && p50 <= p99, "{name}: {hop}");
        }
        let services = phase["services"].as_array().unwrap();
        for service in FLIGHT_SERVICES {
            let row = services
                .iter()
                .find(|s| s["name"] == service)
                .unwrap_or_else(|| panic!("{name}: no {service} in {services:?}"));
            let allocs = row["allocs_per_cycle"]
                .as_f64()
                .unwrap_or_else(|| panic!("{name}: {service} reports no allocations: {row}"));
            let (rss, pss) = (
                row["rss_kib"].as_u64().unwrap(),
                row["pss_kib"].as_u64().unwrap(),
            );
            assert!(
                pss > 0 && pss <= rss,
                "{name}: {service}: RSS {rss} KiB, PSS {pss} KiB"
            );
            // None at all in steady state; 0.05 per cycle of slack for a log line or a
            // reconnect in the window, far below the one per publish that iceoryx2's own
            // `ipc::Service` costs. (This check found the serial link's empty reads allocating:
            // the servo at 1.03-1.31.)
            assert!(
                allocs < 0.05,
                "{name}: {service} allocates {allocs:.3} per cycle"
            );
        }
    }
}

/// The processes whose command line holds every one of `words`.
fn processes_with(words: &[&str]) -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
        .filter(|pid| {
            let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
                return false;
            };
            let args: Vec<String> = raw
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            words.iter().all(|w| args.iter().any(|a| a == w))
        })
        .collect()
}

/// Starts `auv-bench ARGS` in a process group of its own, waits until it printed its table's
/// header (it is measuring), then `until` holds, then sends `signal` to the bench alone or to
/// its whole group (a Ctrl-C at a terminal); returns its exit status and stderr, or fails if it
/// was still running `within_s` seconds after the signal (it is killed then).
fn interrupt_bench(
    args: &[&str],
    until: impl Fn(u32) -> bool,
    signal: i32,
    whole_group: bool,
    within_s: u64,
) -> (std::process::ExitStatus, String) {
    use std::io::{BufRead, BufReader, Read};
    use std::os::unix::process::CommandExt;
    use std::time::{Duration, Instant};
    let mut child = Command::new(bin("auv-bench"))
        .args(args)
        .current_dir(workspace_root())
        .process_group(0)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("auv-bench starts");
    let pid = child.id();
    // The readers hand their text over a channel: a process that outlived the bench (a peer it
    // left behind) keeps the pipes open, and the test must not wait for them for ever.
    let mut stderr = child.stderr.take().unwrap();
    let (stderr_tx, stderr_text) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        let _ = stderr_tx.send(text);
    });
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut printed = String::new();
    loop {
        let mut line = String::new();
        if stdout.read_line(&mut line).unwrap_or(0) == 0 {
            panic!("auv-bench ended before measuring: {printed}");
        }
        printed.push_str(&line);
        if line.starts_with("case ") {
            break;
        }
    }
    let (stdout_tx, stdout_rest) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = stdout.read_to_string(&mut rest);
        let _ = stdout_tx.send(rest);
    });
    let output_of = |channel: &std::sync::mpsc::Receiver<String>| {
        channel
            .recv_timeout(Duration::from_secs(5))
            .unwrap_or_else(|_| "(still open: a process outlived the bench)".to_owned())
    };
    let started = Instant::now();
    while !until(pid) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "auv-bench never got to the point to interrupt: {printed}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));
    let target = if whole_group {
        -(pid as i32)
    } else {
        pid as i32
    };
    // SAFETY: a signal to our own child (or its process group).
    unsafe { libc::kill(target, signal) };
    let signalled = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if signalled.elapsed() > Duration::from_secs(within_s) {
            // SAFETY: as above; the whole group, so no peer is left behind.
            unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
            let _ = child.wait();
            panic!(
                "auv-bench was still running {within_s} s after the signal:\n{printed}{}",
                output_of(&stdout_rest)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    (status, output_of(&stderr_text))
}

/// SIGTERM to the bench alone, in the middle of a polled IPC case whose peer spins: the bench
/// stops the peer, writes nothing and exits with 130. (A bench killed outright would leave its
/// peer spinning on a CPU for good.)
#[test]
fn sigterm_stops_the_ipc_bench_and_its_peer_and_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("auv-bench-sigterm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("ipc.json");
    let json_arg = json.to_str().unwrap().to_owned();
    let peer_of = |pid: u32| processes_with(&["ipc-peer", "iox2-polling", &pid.to_string()]);
    let bench_pid = std::sync::Mutex::new(0u32);
    let (status, stderr) = interrupt_bench(
        &[
            "--json",
            &json_arg,
            "ipc",
            "--round-trips",
            "1000000000",
            "--sizes",
            "64",
            "--polling-seconds",
            "600",
        ],
        |pid| {
            *bench_pid.lock().unwrap() = pid;
            !peer_of(pid).is_empty()
        },
        libc::SIGTERM,
        false,
        30,
    );
    let pid = *bench_pid.lock().unwrap();
    // The peer is gone too (it may take a moment to be reaped by init if it was orphaned).
    let mut left = peer_of(pid);
    for _ in 0..50 {
        if left.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
        left = peer_of(pid);
    }
    for peer in &left {
        // SAFETY: a leftover peer of this test's bench: do not leave it spinning.
        unsafe { libc::kill(*peer, libc::SIGKILL) };
    }
    assert!(left.is_empty(), "the IPC peer outlived the bench: {left:?}");
    assert_eq!(status.code(), Some(130), "{status:?}\n{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(
        !json.exists(),
        "an interrupted run wrote {}",
        json.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C (SIGINT to the whole process group, as a terminal sends it) during `loop`: the
/// bench stops within seconds, the reference loop too, not only the runtime's loop in it.
#[test]
fn ctrl_c_stops_the_loop_bench() {
    let (status, stderr) = interrupt_bench(
        &["loop", "--seconds", "60", "--rates", "100,500"],
        |_| true,
        libc::SIGINT,
        true,
        30,
    );
    assert_eq!(status.code(), Some(130), "{status:?}\n{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
}

/// `ipc --cases` runs the cases named and no other, for every size asked (the floors and the
/// in-process cases once); a name that is not a case is refused with the list of cases.
#[test]
fn ipc_runs_only_the_cases_named() {
    let dir = std::env::temp_dir().join(format!("auv-bench-cases-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("ipc.json");
    let output = Command::new(bin("auv-bench"))
        .arg("--json")
        .arg(&json)
        .args(["ipc", "--round-trips", "200", "--sizes", "64,1024"])
        .args(["--cases", "iox2-event,futex-wake,cache-line"])
        .output()
        .expect("auv-bench runs");
    let rows = json_of_successful_run(&output, &json);
    let cases: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|row| row["case"].as_str().unwrap())
        .collect();
    assert_eq!(
        cases,
        [
            "floor: shared cache line, two threads polling (beside the 64 B cases)",
            "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping, 64 B",
            "floor: futex wake, shared word (sleeping), 64 B",
            "floor: shared cache line, two threads polling (beside the 1024 B cases)",
            "iceoryx2 pub-sub + event (the bus's futex), receiver sleeping, 1024 B",
        ]
    );
    for row in rows.as_array().unwrap() {
        assert!(row["samples"].as_u64().unwrap() >= 200, "{row}");
    }

    let refused = Command::new(bin("auv-bench"))
        .args(["ipc", "--cases", "iox2-event,carrier-pigeon"])
        .output()
        .expect("auv-bench runs");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        stderr.contains("carrier-pigeon") && stderr.contains("futex-wake"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
