//! `auv replay` against a real launcher: a domain where one runs is refused, and told to go
//! on anyway it plays only the sensor topics of a recording that also holds setpoints and an
//! abort. Self-contained: the launcher supervises a shell script, so no other crate's binary
//! is needed.

use auv_recorder::ChannelSpec;
use auv_recorder::writer::{LogOptions, McapLog, REALTIME_MINUS_MONOTONIC_KEY};
use auv_runtime::Domain;
use ipc_types::{Abort, ImuSample, Message, Setpoint, json};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const AUV: &str = env!("CARGO_BIN_EXE_auv");

fn spec<T: Message>(topic: &str) -> ChannelSpec {
    ChannelSpec {
        topic: topic.into(),
        schema_name: T::schema_name().into(),
        schema: json::schema::<T>().to_string().into_bytes(),
    }
}

/// A recording of 20 IMU samples, 20 setpoints and a latched abort, as a live run leaves.
fn write_recording_with_commands(dir: &Path) -> PathBuf {
    let options = LogOptions {
        dir: dir.to_owned(),
        prefix: "recording".into(),
        chunk_bytes: 64 * 1024,
        compress: false,
        rotate_bytes: None,
        rotate_ns: None,
        metadata: std::collections::BTreeMap::from([(
            REALTIME_MINUS_MONOTONIC_KEY.to_owned(),
            "0".to_owned(),
        )]),
        retry_min_ns: LogOptions::RETRY_MIN_NS,
        retry_max_ns: LogOptions::RETRY_MAX_NS,
    };
    let specs = vec![
        spec::<ImuSample>("sensor/imu"),
        spec::<Setpoint>("control/setpoint"),
        spec::<Abort>("command/abort"),
    ];
    let mut log = McapLog::create(options, specs).unwrap();
    for seq in 1..=20u32 {
        let t_ns = u64::from(seq) * 10_000_000;
        let mut imu = ImuSample::default();
        imu.header.stamp_ns = t_ns;
        log.write(0, seq, t_ns, &json::to_json(&imu)).unwrap();
        let mut setpoint = Setpoint::default();
        setpoint.header.stamp_ns = t_ns;
        log.write(1, seq, t_ns, &json::to_json(&setpoint)).unwrap();
    }
    let mut abort = Abort::default();
    abort.header.stamp_ns = 210_000_000;
    abort.active = true;
    log.write(2, 1, 210_000_000, &json::to_json(&abort))
        .unwrap();
    log.finish().unwrap().remove(0)
}

/// `auv up` in a domain, stopped (SIGTERM, then SIGKILL) when dropped.
struct Launcher(Child);

impl Drop for Launcher {
    fn drop(&mut self) {
        // SAFETY: SIGTERM to the launcher this test started.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn replay(file: &Path, domain: &str, extra: &[&str]) -> Output {
    Command::new(AUV)
        .arg("replay")
        .arg(file)
        .args(["--domain", domain, "--as-fast-as-possible"])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn replay_refuses_a_domain_with_a_running_launcher_and_plays_only_sensor_topics() {
    let name = format!("r{}-live", std::process::id());
    let dir = std::env::temp_dir().join(format!("auv-launcher-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = write_recording_with_commands(&dir.join("recording"));
    // The launcher supervises a script that never reports health (and is killed as not ready
    // only after a minute): what matters is that a launcher runs in the domain.
    let script = dir.join("sleeper.sh");
    std::fs::write(&script, "#!/bin/sh\nexec sleep 120\n").unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let config = dir.join("stack.toml");
    std::fs::write(
        &config,
        format!(
            "[service.sleeper]\nbinary = \"{}\"\nready_timeout_ms = 60000\n",
            script.display()
        ),
    )
    .unwrap();
    let launcher = Launcher(
        Command::new(AUV)
            .args(["up", "--domain", &name, "--config"])
            .arg(&config)
            .env("AUV_STATE_DIR", dir.join("state"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let domain = Domain::new(&name).unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !domain
        .live_nodes()
        .iter()
        .any(|(pid, node)| node == "auv-launcher" && *pid == launcher.0.id())
    {
        assert!(Instant::now() < deadline, "the launcher did not come up");
        std::thread::sleep(Duration::from_millis(50));
    }

    let refused = replay(&file, &name, &[]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success(),
        "auv replay played into a domain with a running launcher: {}",
        String::from_utf8_lossy(&refused.stdout)
    );
    assert!(
        stderr.contains("has a running launcher") && stderr.contains("--into-live-domain"),
        "{stderr}"
    );

    // Told to, it plays into the live domain, and by default only the sensor topics.
    let played = replay(&file, &name, &["--into-live-domain"]);
    assert!(
        played.status.success(),
        "{}",
        String::from_utf8_lossy(&played.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&played.stdout).unwrap();
    assert_eq!(
        summary["by_topic"],
        serde_json::json!({ "sensor/imu": 20 }),
        "{summary}"
    );

    // `--all-topics` asks for the rest; `--topics` with it is a usage error.
    let all = replay(&file, &name, &["--into-live-domain", "--all-topics"]);
    assert!(
        all.status.success(),
        "{}",
        String::from_utf8_lossy(&all.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&all.stdout).unwrap();
    assert_eq!(
        summary["by_topic"],
        serde_json::json!({ "sensor/imu": 20, "control/setpoint": 20, "command/abort": 1 }),
        "{summary}"
    );
    let both = replay(&file, &name, &["--all-topics", "--topics", "sensor/imu"]);
    assert!(!both.status.success());

    drop(launcher);
    let _ = std::fs::remove_dir_all(&dir);
}
