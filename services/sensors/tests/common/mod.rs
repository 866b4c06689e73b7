//! Helpers of the driver-process tests: the built binaries, unique domains, a driver process
//! that is always stopped, the device end of a pty, and the bus.

#![allow(dead_code)]

use auv_runtime::{Bus, Domain, Subscriber};
use auv_sim::pty::Pty;
use auv_wire::{Decoded, DecoderExt};
use ipc_types::topics::HEALTH;
use ipc_types::{Health, Message};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub use auv_tests::{unique_domain, wait_until};

pub const MS: u64 = 1_000_000;

/// The driver binaries of this package.
pub fn bin(name: &str) -> &'static str {
    match name {
        "auv-imu" => env!("CARGO_BIN_EXE_auv-imu"),
        "auv-dvl" => env!("CARGO_BIN_EXE_auv-dvl"),
        "auv-gps" => env!("CARGO_BIN_EXE_auv-gps"),
        "auv-depth" => env!("CARGO_BIN_EXE_auv-depth"),
        "auv-hull" => env!("CARGO_BIN_EXE_auv-hull"),
        "auv-sonar" => env!("CARGO_BIN_EXE_auv-sonar"),
        "auv-sonar-vertical" => env!("CARGO_BIN_EXE_auv-sonar-vertical"),
        other => panic!("no binary {other}"),
    }
}

/// A fresh directory for one test.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("auv-sensors-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A driver under test, connected: its folder, its domain and bus, the device's end of its
/// pty, and the process.
pub struct Bench {
    pub dir: PathBuf,
    pub domain: String,
    pub bus: TestBus,
    pub device: DeviceEnd,
    pub driver: Driver,
}

impl Bench {
    /// `binary` in a folder and a domain of its own for `tag`, on a pty named `port` there,
    /// with `config` as its drivers.toml and `extra` arguments; returns once the driver has
    /// the port open.
    pub fn start(tag: &str, binary: &str, port: &str, config: &str, extra: &[&str]) -> Self {
        let dir = temp_dir(tag);
        let link = dir.join(port);
        let domain = unique_domain(tag);
        let config_path = dir.join("drivers.toml");
        std::fs::write(&config_path, config).expect("the test's config is written");
        let bus = TestBus::open(&domain);
        let device = DeviceEnd::open(&link);
        let mut args = vec![
            "--port",
            link.to_str().expect("a UTF-8 path"),
            "--domain",
            &domain,
            "--config",
            config_path.to_str().expect("a UTF-8 path"),
        ];
        args.extend_from_slice(extra);
        let driver = Driver::spawn(binary, &args, &dir);
        assert!(
            device.wait_connected(Duration::from_secs(20)),
            "the driver never opened the port: {}",
            driver.log()
        );
        Self {
            dir,
            domain,
            bus,
            device,
            driver,
        }
    }
}

/// A driver process, stopped with SIGTERM (then SIGKILL) when dropped; its log in a file.
pub struct Driver {
    pub child: Child,
    pub log_path: PathBuf,
}

impl Driver {
    /// Starts `name` with `args`, in `cwd`.
    pub fn spawn(name: &str, args: &[&str], cwd: &Path) -> Self {
        let log_path = cwd.join(format!("{name}.log"));
        let log = std::fs::File::create(&log_path).expect("log file");
        let child = Command::new(bin(name))
            .args(args)
            .current_dir(cwd)
            .env("AUV_LOG", "info")
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("log fd"))
            .stderr(log)
            .spawn()
            .expect("the driver starts");
        Self { child, log_path }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log_path).unwrap_or_default()
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for the process to end by itself; its exit code (−1 for a signal).
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        auv_tests::wait_exit(&mut self.child, timeout).map(|s| s.code().unwrap_or(-1))
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            auv_tests::terminate(&mut self.child, Duration::from_secs(5));
        }
    }
}

/// The device end of a pty: what a sensor would do on its serial line.
pub struct DeviceEnd {
    pub pty: Pty,
    pub link: PathBuf,
    buffer: Vec<u8>,
}

impl DeviceEnd {
    pub fn open(link: &Path) -> Self {
        Self {
            pty: Pty::open(Some(link)).expect("pty"),
            link: link.to_owned(),
            buffer: vec![0; 8192],
        }
    }

    /// Waits until the driver has the port open.
    pub fn wait_connected(&self, timeout: Duration) -> bool {
        wait_until(timeout, || self.pty.connected())
    }

    /// Writes all of `bytes` (retrying short writes).
    pub fn write(&self, bytes: &[u8]) {
        let mut rest = bytes;
        let start = Instant::now();
        while !rest.is_empty() && start.elapsed() < Duration::from_secs(5) {
            let n = self.pty.write(rest);
            rest = &rest[n..];
            if n == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    /// Every frame the driver sent since the last call, decoded with `decoder`.
    pub fn requests<D: DecoderExt>(&mut self, decoder: &mut D) -> Vec<D::Frame> {
        let mut out = Vec::new();
        loop {
            let n = self.pty.read(&mut self.buffer);
            if n == 0 {
                break;
            }
            decoder.feed(&self.buffer[..n], |r| {
                if let Decoded::Frame(f) = r {
                    out.push(f)
                }
            });
        }
        out
    }

    /// Closes the pty (the port vanishes) and opens a new one at the same link.
    pub fn replug(&mut self, gone_for: Duration) {
        let link = self.link.clone();
        // The old pty goes first: its drop removes the link.
        let old = std::mem::replace(&mut self.pty, {
            // A placeholder pty without a link while the old one is closed.
            Pty::open(None).expect("pty")
        });
        drop(old);
        std::thread::sleep(gone_for);
        self.pty = Pty::open(Some(&link)).expect("pty");
    }

    /// [`Self::replug`], then asserts that `driver` opens the new port within 20 s.
    pub fn replug_and_reconnect(&mut self, gone_for: Duration, driver: &Driver) {
        self.replug(gone_for);
        assert!(
            self.wait_connected(Duration::from_secs(20)),
            "the port was not opened again: {}",
            driver.log()
        );
    }
}

/// The test's connection to the bus of `domain`.
pub struct TestBus {
    pub bus: Bus,
    pub health: Subscriber<Health>,
}

impl TestBus {
    pub fn open(domain: &str) -> Self {
        let bus = Bus::open(&Domain::new(domain).expect("domain"), "sensor-test").expect("bus");
        let health = bus.subscriber(HEALTH).expect("health subscriber");
        Self { bus, health }
    }

    /// The newest `Health` of process `pid`, waiting up to `timeout` for one to arrive.
    pub fn health_of(&self, pid: u32, timeout: Duration) -> Option<Health> {
        let mut newest = None;
        let start = Instant::now();
        loop {
            while let Ok(Some(h)) = self.health.receive() {
                if h.pid == pid {
                    newest = Some(*h);
                }
            }
            if newest.is_some() || start.elapsed() > timeout {
                return newest;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits until `pid`'s health satisfies `condition`; the last health seen.
    pub fn wait_health(
        &self,
        pid: u32,
        timeout: Duration,
        mut condition: impl FnMut(&Health) -> bool,
    ) -> Option<Health> {
        let start = Instant::now();
        let mut last = None;
        while start.elapsed() < timeout {
            if let Some(h) = self.health_of(pid, Duration::from_millis(200)) {
                if condition(&h) {
                    return Some(h);
                }
                last = Some(h);
            }
        }
        last
    }

    /// Asserts that `driver` reports having reopened its port exactly once (after a replug).
    pub fn assert_reopened_once(&self, driver: &Driver) {
        let health = self
            .wait_health(driver.pid(), Duration::from_secs(10), |h| {
                counter(h, "reopened") >= 1
            })
            .expect("a health report");
        assert_eq!(
            counter(&health, "reopened"),
            1,
            "{:?}\n{}",
            health.counters(),
            driver.log()
        );
    }
}

/// Everything waiting on `subscriber`, copied.
pub fn drain<T: Message>(subscriber: &Subscriber<T>, into: &mut Vec<(T, u64)>) {
    while let Ok(Some(sample)) = subscriber.receive() {
        into.push((*sample, auv_runtime::monotonic_ns()));
    }
}

/// A counter of a health report (0 if absent).
pub fn counter(health: &Health, name: &str) -> u64 {
    health.counter(name).unwrap_or(0)
}

/// Asserts that the stamps increase, that `origin_ns` equals `stamp_ns`, and that each sample
/// was stamped before it was sent and received.
pub fn check_stamps<T: Message>(samples: &[(T, u64)]) {
    for pair in samples.windows(2) {
        assert!(
            pair[1].0.header().stamp_ns > pair[0].0.header().stamp_ns,
            "stamps must increase: {:?} then {:?}",
            pair[0].0.header(),
            pair[1].0.header()
        );
    }
    for (s, received_ns) in samples {
        let h = s.header();
        assert_eq!(
            h.origin_ns, h.stamp_ns,
            "a raw sample's origin is its own stamp"
        );
        assert!(
            h.stamp_ns <= h.sent_ns && h.sent_ns <= *received_ns,
            "{h:?} received at {received_ns}"
        );
    }
}
