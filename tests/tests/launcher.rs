//! The launcher against real processes: start order, restarts after a kill, hang detection,
//! backoff to `failed` with a latched abort, clean shutdown, and domains side by side.

use auv_tests::{Stack, bin, domain_files, process_exists, unique_domain, wait_until};
use std::process::Command;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(30);

fn pid_of(stack: &Stack, service: &str) -> u32 {
    stack
        .service(service)
        .and_then(|row| row["pid"].as_u64())
        .unwrap_or(0) as u32
}

/// Position in the launcher's log of the first line containing every one of `needles`.
fn log_position(log: &str, needles: &[&str]) -> Option<usize> {
    log.lines()
        .position(|line| needles.iter().all(|n| line.contains(n)))
}

#[test]
fn services_reach_ready_in_dependency_order() {
    let domain = unique_domain("order");
    // Declared out of order; each takes 300 ms to become ready, so a launcher that did not
    // wait would start the dependants early.
    let stack = Stack::up(
        &domain,
        r#"
        [service.c]
        binary = "auv-fixture"
        args = ["--ready-after-ms", "300"]
        depends_on = ["b"]
        [service.a]
        binary = "auv-fixture"
        args = ["--ready-after-ms", "300"]
        [service.b]
        binary = "auv-fixture"
        args = ["--ready-after-ms", "300"]
        depends_on = ["a"]
        "#,
    );
    assert!(
        stack.wait_ready(&["a", "b", "c"], LONG),
        "log:\n{}",
        stack.log()
    );
    let log = stack.log();
    let ready = |s: &str| log_position(&log, &["ready", &format!("service={s} ")]).expect(s);
    let started = |s: &str| log_position(&log, &["started", &format!("service={s} ")]).expect(s);
    assert!(
        ready("a") < started("b"),
        "b started before a was ready:\n{log}"
    );
    assert!(
        ready("b") < started("c"),
        "c started before b was ready:\n{log}"
    );
    let rows = stack.status().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["a", "b", "c"],
        "status lists services in start order"
    );
    for row in &rows {
        let fields: Vec<&str> = row
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut expected = [
            "name",
            "pid",
            "state",
            "restarts",
            "rt",
            "rate_hz",
            "wake_p99_us",
            "wake_max_us",
            "exec_p99_us",
            "deadline_misses",
            "note",
        ];
        expected.sort_unstable();
        let mut fields = fields;
        fields.sort_unstable();
        assert_eq!(fields, expected);
        assert!(row["pid"].as_u64().unwrap() > 0);
        assert_eq!(row["note"], "", "a healthy service has nothing to say");
        assert_eq!(
            row["rt"], "granted",
            "nothing was asked, so nothing was refused"
        );
    }
}

#[test]
fn a_killed_service_is_restarted_and_its_shared_memory_cleaned() {
    let domain = unique_domain("kill");
    let stack = Stack::up(
        &domain,
        r#"
        [service.clock]
        binary = "auv-fixture"
        args = ["--publish-ticks"]
        [service.relay]
        binary = "auv-fixture"
        args = ["--trigger-on-ticks"]
        depends_on = ["clock"]
        "#,
    );
    assert!(
        stack.wait_ready(&["clock", "relay"], LONG),
        "{}",
        stack.log()
    );
    std::thread::sleep(Duration::from_millis(300));
    let files_before = domain_files(&domain).len();
    let old_pid = pid_of(&stack, "relay");
    // SAFETY: SIGKILL to the fixture the launcher started.
    unsafe { libc::kill(old_pid as libc::pid_t, libc::SIGKILL) };
    assert!(
        wait_until(LONG, || {
            stack.service("relay").is_some_and(|row| {
                row["state"] == "ready" && row["pid"].as_u64() != Some(old_pid as u64)
            })
        }),
        "relay was not restarted:\n{}",
        stack.log()
    );
    let row = stack.service("relay").unwrap();
    assert_eq!(row["restarts"], 1);
    assert!(stack.log().contains("signal 9 (SIGKILL)"));
    // What the killed process left in shared memory was removed: the restarted stack holds
    // exactly as many files as before.
    assert!(
        wait_until(Duration::from_secs(5), || domain_files(&domain).len()
            == files_before),
        "{} files before the kill, {} after the restart",
        files_before,
        domain_files(&domain).len()
    );
    // The restarted relay is woken by the clock's ticks again.
    assert!(wait_until(LONG, || {
        stack
            .service("relay")
            .is_some_and(|r| r["rate_hz"].as_f64().unwrap_or(0.0) > 50.0)
    }));
}

#[test]
fn a_hung_service_is_caught_by_its_stale_heartbeat_and_restarted() {
    let domain = unique_domain("hang");
    let stack = Stack::up(
        &domain,
        r#"
        [service.sleepy]
        binary = "auv-fixture"
        args = ["--hang-after-ms", "700"]
        heartbeat_timeout_ms = 300
        "#,
    );
    assert!(stack.wait_ready(&["sleepy"], LONG), "{}", stack.log());
    let first_pid = pid_of(&stack, "sleepy");
    assert!(
        wait_until(LONG, || {
            stack.service("sleepy").is_some_and(|row| {
                row["restarts"].as_u64().unwrap_or(0) >= 1
                    && row["pid"]
                        .as_u64()
                        .is_some_and(|p| p != first_pid as u64 && p != 0)
            })
        }),
        "the hang was not caught:\n{}",
        stack.log()
    );
    assert!(
        !process_exists(first_pid),
        "the hung process was not killed"
    );
    let log = stack.log();
    assert!(log.contains("hang: no health for"), "{log}");
    assert!(log.contains("heartbeat time-out 300 ms"), "{log}");
}

#[test]
fn a_service_failing_at_start_backs_off_fails_and_latches_the_abort() {
    let domain = unique_domain("panic");
    let stack = Stack::up(
        &domain,
        r#"
        [stack]
        backoff_initial_ms = 50
        max_restarts = 3

        [service.steady]
        binary = "auv-fixture"

        [service.broken]
        binary = "auv-fixture"
        args = ["--panic-at-start"]
        critical = true
        "#,
    );
    assert!(
        wait_until(LONG, || stack
            .service("broken")
            .is_some_and(|row| row["state"] == "failed")),
        "{}",
        stack.log()
    );
    let row = stack.service("broken").unwrap();
    assert_eq!(row["restarts"], 3);
    assert_eq!(row["pid"], 0);
    let log = stack.log();
    for delay in ["restart_in_ms=50", "restart_in_ms=100", "restart_in_ms=200"] {
        assert!(log.contains(delay), "missing {delay}:\n{log}");
    }
    assert!(
        log.contains("restart intensity exceeded: 3 restarts"),
        "{log}"
    );
    // The abort is latched: a subscriber that connects now still gets it.
    let aborts = stack.echo("command/abort", 1, 10.0);
    assert_eq!(aborts.len(), 1, "no latched abort:\n{log}");
    assert_eq!(aborts[0]["active"], true);
    assert_eq!(aborts[0]["issuer"], "broken");
    assert!(
        aborts[0]["reason"]
            .as_str()
            .unwrap()
            .contains("critical service `broken` failed")
    );
    // The healthy service is untouched.
    assert_eq!(stack.service("steady").unwrap()["state"], "ready");
}

#[test]
fn a_non_critical_failure_latches_no_abort() {
    let domain = unique_domain("noabort");
    let stack = Stack::up(
        &domain,
        r#"
        [stack]
        backoff_initial_ms = 20
        max_restarts = 1
        [service.flaky]
        binary = "auv-fixture"
        args = ["--crash-after-ms", "50", "--exit-code", "3"]
        "#,
    );
    assert!(wait_until(LONG, || stack
        .service("flaky")
        .is_some_and(|row| row["state"] == "failed")));
    assert!(stack.log().contains("exit code 3"));
    assert!(stack.echo("command/abort", 1, 1.0).is_empty());
}

#[test]
fn sigterm_stops_every_child_and_leaves_no_shared_memory() {
    let domain = unique_domain("term");
    let mut stack = Stack::up(
        &domain,
        r#"
        [stack]
        stop_grace_ms = 500
        [service.clock]
        binary = "auv-fixture"
        args = ["--publish-ticks"]
        [service.relay]
        binary = "auv-fixture"
        args = ["--trigger-on-ticks"]
        depends_on = ["clock"]
        [service.stubborn]
        # Hangs (and ignores SIGTERM) soon after start; its heartbeat time-out is long, so it is
        # still running when the stack is stopped and must be killed after the grace period.
        binary = "auv-fixture"
        args = ["--hang-after-ms", "400"]
        heartbeat_timeout_ms = 60000
        "#,
    );
    assert!(
        stack.wait_ready(&["clock", "relay", "stubborn"], LONG),
        "{}",
        stack.log()
    );
    let pids: Vec<u32> = ["clock", "relay", "stubborn"]
        .iter()
        .map(|s| pid_of(&stack, s))
        .collect();
    assert!(!domain_files(&domain).is_empty());
    std::thread::sleep(Duration::from_millis(600));
    let code = stack.terminate(LONG);
    let log = stack.log();
    assert_eq!(code, Some(0), "the launcher did not exit cleanly:\n{log}");
    for pid in pids {
        assert!(!process_exists(pid), "child {pid} outlived the launcher");
    }
    assert!(
        log.contains("did not stop within the grace period; killed"),
        "{log}"
    );
    // Reverse dependency order: relay stops before clock.
    let relay = log_position(&log, &["stopped", "service=relay"]).unwrap();
    let clock = log_position(&log, &["stopped", "service=clock"]).unwrap();
    assert!(relay < clock, "{log}");
    assert_eq!(domain_files(&domain), Vec::<std::path::PathBuf>::new());
}

#[test]
fn two_stacks_in_two_domains_do_not_see_each_other() {
    let config = r#"
        [service.clock]
        binary = "auv-fixture"
        args = ["--publish-ticks"]
        "#;
    let (domain_a, domain_b) = (unique_domain("side-a"), unique_domain("side-b"));
    let a = Stack::up(&domain_a, config);
    let b = Stack::up(&domain_b, config);
    assert!(a.wait_ready(&["clock"], LONG), "{}", a.log());
    assert!(b.wait_ready(&["clock"], LONG), "{}", b.log());
    let (pid_a, pid_b) = (pid_of(&a, "clock"), pid_of(&b, "clock"));
    assert_ne!(pid_a, pid_b);
    for (stack, own, other) in [(&a, pid_a, pid_b), (&b, pid_b, pid_a)] {
        let health = stack.echo("health", 10, 10.0);
        assert_eq!(health.len(), 10);
        for sample in &health {
            assert_eq!(
                sample["pid"].as_u64(),
                Some(own as u64),
                "crosstalk from {other}"
            );
        }
        assert_eq!(stack.status().unwrap().len(), 1);
    }
}

#[test]
fn a_second_launcher_in_the_same_domain_is_refused() {
    let domain = unique_domain("twice");
    let config = "[service.clock]\nbinary = \"auv-fixture\"\n";
    let first = Stack::up(&domain, config);
    assert!(first.wait_ready(&["clock"], LONG), "{}", first.log());
    let output = Command::new(bin("auv"))
        .args(["up", "--domain", &domain, "--config"])
        .arg(&first.config_path)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("already has a running launcher"),
        "{stderr}"
    );
    assert_eq!(first.service("clock").unwrap()["state"], "ready");
}

#[test]
fn a_bad_config_is_refused_naming_the_file_the_service_and_the_field() {
    let dir = std::env::temp_dir().join(unique_domain("badcfg"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        "[service.imu]\nbinary = \"auv-fixture\"\nrestart = \"sometimes\"\n",
    )
    .unwrap();
    let output = Command::new(bin("auv"))
        .args(["up", "--domain", &unique_domain("badcfg"), "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains(&format!(
            "{}:3: service `imu`, field `restart`",
            path.display()
        )),
        "{stderr}"
    );

    std::fs::write(&path, "[service.imu]\nbinary = \"no-such-binary\"\n").unwrap();
    let output = Command::new(bin("auv"))
        .args(["up", "--domain", &unique_domain("badcfg"), "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("service `imu`, field `binary`"), "{stderr}");
}

#[test]
fn what_crashed_processes_left_in_shared_memory_is_cleaned_at_the_next_start() {
    let domain = unique_domain("stale");
    let config = "[service.clock]\nbinary = \"auv-fixture\"\nargs = [\"--publish-ticks\"]\n";
    let mut first = Stack::up(&domain, config);
    assert!(first.wait_ready(&["clock"], LONG), "{}", first.log());
    std::thread::sleep(Duration::from_millis(300));
    let files_of_a_running_stack = domain_files(&domain).len();
    // Kill everything at once with SIGKILL: nobody gets to clean up.
    let clock = pid_of(&first, "clock");
    // SAFETY: signalling processes this test started.
    unsafe {
        libc::kill(clock as libc::pid_t, libc::SIGKILL);
        libc::kill(first.pid() as libc::pid_t, libc::SIGKILL);
    }
    let mut child = first.child.take().unwrap();
    child.wait().unwrap();
    assert!(wait_until(LONG, || !process_exists(clock)));
    let left_by_the_crash = domain_files(&domain).len();
    assert!(left_by_the_crash > 0, "the crash left nothing to clean");

    // The second stack starts on top of the first one's remains and cleans them: once it runs,
    // the domain holds exactly what one running stack holds.
    let mut second = Stack::up(&domain, config);
    assert!(second.wait_ready(&["clock"], LONG), "{}", second.log());
    assert!(
        wait_until(Duration::from_secs(5), || domain_files(&domain).len()
            == files_of_a_running_stack),
        "{} files left by the crash, {} with the second stack running, {} expected",
        left_by_the_crash,
        domain_files(&domain).len(),
        files_of_a_running_stack
    );
    assert_eq!(second.terminate(LONG), Some(0));
    assert_eq!(domain_files(&domain), Vec::<std::path::PathBuf>::new());
}

#[test]
fn a_refused_real_time_request_leaves_the_service_running_and_reported_degraded() {
    let domain = unique_domain("rt");
    let stack = Stack::up(
        &domain,
        r#"
        [service.pinned]
        binary = "auv-fixture"
        cpu = 4095
        "#,
    );
    assert!(stack.wait_ready(&["pinned"], LONG), "{}", stack.log());
    assert!(wait_until(LONG, || stack
        .service("pinned")
        .is_some_and(|row| row["rt"] == "degraded")));
    let log = stack.log();
    assert!(log.contains("CPU affinity refused"), "{log}");
    assert!(log.contains("Fix: set `cpu` in the stack config"), "{log}");
    let health = stack.echo("health", 1, 10.0);
    assert_eq!(health[0]["rt"]["affinity_requested"], true);
    assert_eq!(health[0]["rt"]["affinity_granted"], false);
}

#[test]
fn a_tool_whose_reader_went_away_exits_quietly() {
    // `auv topics | head -1` where `head` has already gone: the first write fails with EPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let output = Command::new(bin("auv"))
        .arg("topics")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{:?}: {stderr}", output.status);
    assert!(!stderr.contains("Error"), "{stderr}");
    // Other errors still fail, with their message.
    let output = Command::new(bin("auv"))
        .args(["echo", "no/such/topic", "--domain", &unique_domain("pipe")])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("Error: no topic `no/such/topic`"),
        "{stderr}"
    );
}

/// Whether process `pid` has the kernel's wake-up latency request open.
fn holds_wake_latency_request(pid: u32) -> bool {
    let device = std::path::Path::new(auv_runtime::rt::CPU_WAKE_LATENCY_DEVICE);
    std::fs::read_dir(format!("/proc/{pid}/fd")).is_ok_and(|fds| {
        fds.flatten()
            .any(|fd| std::fs::read_link(fd.path()).is_ok_and(|target| target == device))
    })
}

/// `[stack] cpu_wake_latency_us`: the launcher holds the kernel's request (so the limit is in
/// force) while the stack runs, and none of its children inherits it; where the device is
/// refused (not root), it says so and the stack runs on.
#[test]
fn the_launcher_holds_the_cpu_wake_latency_limit_while_the_stack_runs() {
    let domain = unique_domain("wake-latency");
    let mut stack = Stack::up(
        &domain,
        r#"
        [stack]
        stop_grace_ms = 500
        cpu_wake_latency_us = 5
        [service.clock]
        binary = "auv-fixture"
        args = ["--publish-ticks"]
        "#,
    );
    assert!(stack.wait_ready(&["clock"], LONG), "{}", stack.log());
    let log = stack.log();
    let writable = std::fs::OpenOptions::new()
        .write(true)
        .open(auv_runtime::rt::CPU_WAKE_LATENCY_DEVICE)
        .is_ok();
    if writable {
        assert!(holds_wake_latency_request(stack.pid()), "{log}");
        assert!(
            log.contains("holding the CPUs' wake-up latency to 5 µs"),
            "{log}"
        );
        // The lowest of every request: other stacks running beside this test can only lower it.
        let now = auv_runtime::rt::cpu_wake_latency_now_us().expect("readable");
        assert!(now <= 5, "the kernel's limit is {now} µs");
    } else {
        assert!(!holds_wake_latency_request(stack.pid()));
        assert!(
            log.contains("cannot hold the CPUs' wake-up latency to 5 µs"),
            "{log}"
        );
    }
    let clock = pid_of(&stack, "clock");
    assert!(!holds_wake_latency_request(clock), "the child inherited it");
    assert_eq!(stack.service("clock").unwrap()["state"], "ready");
    assert_eq!(stack.terminate(LONG), Some(0), "{}", stack.log());
}

#[test]
fn a_flight_service_that_fails_after_its_start_says_why_in_the_status() {
    // Designed gains without the plant's models: the file parses and checks, and the autopilot
    // cannot be built; control has started (the launcher sees it), so it reports the reason.
    let dir = std::env::temp_dir().join(unique_domain("failnote"));
    std::fs::create_dir_all(&dir).unwrap();
    let control = dir.join("control.toml");
    std::fs::write(&control, "[autopilot]\ngains = \"designed\"\n").unwrap();
    let domain = unique_domain("failnote");
    let stack = Stack::up(
        &domain,
        &format!(
            "[stack]\nbackoff_initial_ms = 50\nmax_restarts = 2\n\n[service.control]\nbinary = \
             \"auv-control\"\nargs = [\"--config\", \"{}\"]\n",
            control.display()
        ),
    );
    let mut note = String::new();
    let said = wait_until(LONG, || {
        note = stack
            .service("control")
            .and_then(|row| row["note"].as_str().map(str::to_owned))
            .unwrap_or_default();
        note.contains("designed")
    });
    assert!(said, "status note {note:?}:\n{}", stack.log());
    let _ = std::fs::remove_dir_all(&dir);
}
