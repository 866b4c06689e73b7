//! A stage gives the same output for the same inputs whether it runs in process (as the
//! scenario runner runs it, [`auv_runtime::stage::InProcess`]) or as its service's process on
//! the bus (`auv_runtime::host`): the estimator's `nav/state` and control's
//! `control/setpoint`, field for field, over an alignment at rest and a run along a line
//! with a mission.

use auv_control::stage::{ControlInput, ControlOptions, ControlStage};
use auv_estimator::stage::{EstimatorInput, EstimatorStage};
use auv_runtime::stage::{InProcess, NoOptions, StageConfig};
use auv_runtime::{Bus, Domain, Input, Subscriber, monotonic_ns};
use auv_synthetic::{
    DepthModel, DvlModel, DvlSpec, GpsModel, GpsSpec, ImuModel, ImuSpec, Lcg, Path,
};
use auv_tests::{bin, terminate, unique_domain, workspace_root};
use ipc_types::topics::{COMMAND, DEPTH, DVL, GPS, HEALTH, IMU, MISSION_PLAN, NAV_STATE, SETPOINT};
use ipc_types::{
    Command, CommandKind, GpsFixQuality, Header, MissionItem, MissionPlan, NavState, Setpoint,
    status,
};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

fn header(stamp_ns: u64) -> Header {
    Header {
        stamp_ns,
        origin_ns: stamp_ns,
        status: status::VALID,
        ..Header::default()
    }
}

/// One IMU step's bus samples: the aids due at it, then the IMU sample.
struct Step {
    aids: Vec<EstimatorInput>,
    imu: ipc_types::ImuSample,
}

/// 12 s at rest at 2 m (the alignment), then 25 m north at 1 m/s: IMU at 100 Hz, GPS at 5 Hz
/// (at rest only: the antenna is under water after), DVL at 5 Hz, depth at 20 Hz.
fn steps(base_ns: u64) -> Vec<Step> {
    let path = Path::new([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([25.0, 0.0, 2.0], 1.0, 2.0);
    let mut noise = Lcg(7);
    let mut imu = ImuModel::new(ImuSpec::default());
    let mut gps = GpsModel::new(GpsSpec::default(), &mut noise);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let count = (path.duration_s() * 100.0) as u64;
    (0..count)
        .map(|k| {
            let t_s = k as f64 * 0.01;
            let m = path.motion(t_s);
            let stamp_ns = base_ns + k * 10_000_000;
            let mut aids = Vec::new();
            if k % 20 == 0 && t_s < 12.0 {
                let fix = gps.sample(&m, stamp_ns, &mut noise);
                aids.push(EstimatorInput::Gps(ipc_types::GpsFix {
                    header: header(stamp_ns),
                    position_ned_m: fix.position_ned_m,
                    velocity_ned_mps: fix.velocity_ned_mps.unwrap_or([f64::NAN; 3]),
                    fix_quality: GpsFixQuality::Gps,
                    ..ipc_types::GpsFix::default()
                }));
            }
            if k % 20 == 10 {
                let s = dvl.sample(&m, 8.0, stamp_ns, &mut noise);
                aids.push(EstimatorInput::Dvl(ipc_types::DvlSample {
                    header: header(stamp_ns),
                    velocity_body_mps: s.velocity_mps,
                    altitude_m: s.altitude_m.unwrap_or(f64::NAN),
                    velocity_valid: s.valid,
                    altitude_valid: s.altitude_m.is_some(),
                    ..ipc_types::DvlSample::default()
                }));
            }
            if k % 5 == 0 {
                let s = depth.sample(&m, stamp_ns, &mut noise);
                aids.push(EstimatorInput::Depth(ipc_types::DepthSample {
                    header: header(stamp_ns),
                    depth_m: s.depth_m,
                    ..ipc_types::DepthSample::default()
                }));
            }
            let s = imu.sample(&m, stamp_ns, 0.01, &mut noise);
            Step {
                aids,
                imu: ipc_types::ImuSample {
                    header: header(stamp_ns),
                    angular_rate_radps: s.angular_rate_radps,
                    specific_force_mps2: s.specific_force_mps2,
                    magnetic_field_ut: s.magnetic_field_ut,
                    ..ipc_types::ImuSample::default()
                },
            }
        })
        .collect()
}

/// The service `binary` on `domain` with the workspace's `config`, its subscribers open.
fn start(binary: &str, domain: &str, config: &str, bus: &Bus) -> Child {
    let health: Subscriber<ipc_types::Health> = bus.subscriber(HEALTH).unwrap();
    let child = Process::new(bin(binary))
        .args(["--domain", domain, "--config"])
        .arg(workspace_root().join(config))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the service starts");
    let started = wait_for(Duration::from_secs(30), || {
        health.receive().ok().flatten().map(|_| ())
    });
    assert!(started.is_some(), "{binary} sent no health");
    // Its ports open right after its first health report.
    std::thread::sleep(Duration::from_millis(500));
    child
}

fn wait_for<T>(timeout: Duration, mut poll: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(value) = poll() {
            return Some(value);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    None
}

fn config<C: StageConfig>(file: &str) -> C {
    let text = std::fs::read_to_string(workspace_root().join(file)).unwrap();
    C::parse(&text).unwrap()
}

/// The fields of `nav/state` the filter computes.
fn nav_fields(nav: &NavState) -> impl PartialEq + std::fmt::Debug {
    (
        nav.header.stamp_ns,
        nav.header.origin_ns,
        nav.header.status,
        nav.mode,
        nav.position_ned_m,
        nav.velocity_ned_mps,
        nav.attitude_q,
        nav.covariance_diag,
        nav.aids.map(|a| (a.accepted, a.rejected)),
    )
}

fn setpoint_fields(s: &Setpoint) -> impl PartialEq + std::fmt::Debug {
    (
        s.header.stamp_ns,
        s.header.origin_ns,
        s.header.status,
        s.mission_id,
        s.rudder_rad,
        s.thrust_n,
        s.mass_position_m,
        s.mode,
    )
}

/// Runs `steps` through the estimator's stage in process: the states it publishes.
fn estimator_in_process(steps: &[Step]) -> Vec<NavState> {
    let mut estimator =
        InProcess::<EstimatorStage>::new(config("configs/estimator.toml"), &NoOptions {}).unwrap();
    steps
        .iter()
        .map(|step| {
            for aid in &step.aids {
                estimator.push(*aid);
            }
            estimator
                .cycle(step.imu.header.stamp_ns, Input::Sample(&step.imu))
                .expect("a state for every IMU sample")
        })
        .collect()
}

/// On the bus an aid may arrive while the estimator is still fusing the step before its own
/// (a test, or a driver, publishing right after a `nav/state`): it must wait for the step of
/// its time, or the process's states depend on that race. Here every aid is handed over one
/// step early, before the previous IMU sample's cycle.
#[test]
fn an_aid_that_arrives_a_step_early_is_fused_at_the_step_of_its_time() {
    let steps = steps(1_000_000_000);
    let expected = estimator_in_process(&steps);
    let mut estimator =
        InProcess::<EstimatorStage>::new(config("configs/estimator.toml"), &NoOptions {}).unwrap();
    for aid in &steps[0].aids {
        estimator.push(*aid);
    }
    for (k, step) in steps.iter().enumerate() {
        if let Some(next) = steps.get(k + 1) {
            for aid in &next.aids {
                estimator.push(*aid);
            }
        }
        let got = estimator
            .cycle(step.imu.header.stamp_ns, Input::Sample(&step.imu))
            .expect("a state for every IMU sample");
        assert_eq!(
            nav_fields(&got),
            nav_fields(&expected[k]),
            "IMU sample {k}: an aid handed over early changed the state"
        );
    }
}

#[test]
fn the_estimator_stage_gives_the_same_states_in_process_and_on_the_bus() {
    let domain = unique_domain("stage-estimator");
    let bus = Bus::open(&Domain::new(&domain).unwrap(), "stage-test").unwrap();
    let nav_in = bus.subscriber(NAV_STATE).unwrap();
    let mut estimator = start("auv-estimator", &domain, "configs/estimator.toml", &bus);
    let mut imu_out = bus.publisher(IMU).unwrap();
    let mut gps_out = bus.publisher(GPS).unwrap();
    let mut dvl_out = bus.publisher(DVL).unwrap();
    let mut depth_out = bus.publisher(DEPTH).unwrap();
    let steps = steps(monotonic_ns());
    let expected = estimator_in_process(&steps);
    for (k, step) in steps.iter().enumerate() {
        for aid in &step.aids {
            match aid {
                EstimatorInput::Gps(fix) => gps_out.publish(fix).unwrap(),
                EstimatorInput::Dvl(s) => dvl_out.publish(s).unwrap(),
                EstimatorInput::Depth(s) => depth_out.publish(s).unwrap(),
                EstimatorInput::Command(_) => unreachable!("no commands in this run"),
            }
        }
        imu_out.publish(&step.imu).unwrap();
        // The process's state for this sample (its time-outs, flagged DEGRADED, are not).
        let got = wait_for(Duration::from_secs(5), || {
            while let Ok(Some(nav)) = nav_in.receive() {
                if nav.header.origin_ns == step.imu.header.origin_ns
                    && !nav.header.has(status::DEGRADED)
                {
                    return Some(*nav);
                }
            }
            None
        })
        .unwrap_or_else(|| panic!("no nav/state from the estimator for IMU sample {k}"));
        assert_eq!(
            nav_fields(&got),
            nav_fields(&expected[k]),
            "IMU sample {k}: the process and the stage in process differ"
        );
    }
    let last = expected.last().unwrap();
    assert_eq!(
        last.mode,
        ipc_types::NavMode::Navigating,
        "the run navigates"
    );
    assert!(
        (last.position_ned_m[0] - 25.0).abs() < 3.0,
        "the run ends near 25 m north: {:?}",
        last.position_ned_m
    );
    assert_eq!(terminate(&mut estimator, Duration::from_secs(10)), Some(0));
}

const MISSION_ID: u32 = 0x5eed;

fn mission() -> MissionPlan {
    let mut plan = MissionPlan {
        header: header(monotonic_ns()),
        mission_id: MISSION_ID,
        count: 2,
        ..MissionPlan::default()
    };
    for (i, north_m) in [12.0, 25.0].into_iter().enumerate() {
        plan.items[i] = MissionItem {
            north_m,
            east_m: 2.0,
            depth_m: 2.5,
            altitude_m: f64::NAN,
            speed_mps: 1.0,
            acceptance_radius_m: 3.0,
            ..MissionItem::default()
        };
    }
    plan
}

/// Control's stage in process, run through every cycle the process ran, in its order and at
/// its times (the setpoint's stamp is its cycle's time).
struct Mirror {
    stage: InProcess<ControlStage>,
    /// Side inputs published since the process's last cycle: its next cycle takes them.
    pending: Vec<ControlInput>,
    /// The last `nav/state` sent.
    sent: Option<NavState>,
    cycles: usize,
    timeouts: usize,
}

impl Mirror {
    fn follow(&mut self, got: &Setpoint) {
        for input in self.pending.drain(..) {
            self.stage.push(input);
        }
        let input = match &self.sent {
            Some(nav) if nav.header.origin_ns == got.header.origin_ns => Input::Sample(nav),
            _ => {
                self.timeouts += 1;
                Input::Timeout { quiet_ns: 0 }
            }
        };
        let expected = self
            .stage
            .cycle(got.header.stamp_ns, input)
            .expect("a setpoint every cycle");
        assert_eq!(
            setpoint_fields(got),
            setpoint_fields(&expected),
            "cycle {}: the process and the stage in process differ",
            self.cycles
        );
        self.cycles += 1;
    }

    /// Follows every setpoint queued; whether one answered `origin_ns`.
    fn drain(&mut self, setpoints: &Subscriber<Setpoint>, origin_ns: u64) -> bool {
        let mut answered = false;
        while let Ok(Some(got)) = setpoints.receive() {
            self.follow(&got);
            answered |= got.header.origin_ns == origin_ns;
        }
        answered
    }
}

#[test]
fn the_control_stage_gives_the_same_setpoints_in_process_and_on_the_bus() {
    let domain = unique_domain("stage-control");
    let bus = Bus::open(&Domain::new(&domain).unwrap(), "stage-test").unwrap();
    let navigation = estimator_in_process(&steps(monotonic_ns()));
    // Every cycle of the process is followed in process, its time-outs before the first
    // navigation included: the subscriber is there before the process, and drained at once.
    let setpoints = bus.recording_subscriber(SETPOINT).unwrap();
    let mut mirror = Mirror {
        stage: InProcess::new(
            config("configs/control.toml"),
            &ControlOptions {
                limits: workspace_root().join("configs/limits.toml"),
            },
        )
        .unwrap(),
        pending: Vec::new(),
        sent: None,
        cycles: 0,
        timeouts: 0,
    };
    let mut control = Process::new(bin("auv-control"))
        .args(["--domain", &domain, "--config"])
        .arg(workspace_root().join("configs/control.toml"))
        .arg("--limits")
        .arg(workspace_root().join("configs/limits.toml"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("auv-control starts");
    let started = wait_for(Duration::from_secs(30), || {
        (mirror.drain(&setpoints, 0) || mirror.cycles > 0).then_some(())
    });
    assert!(started.is_some(), "no setpoint from auv-control");
    let mut nav_out = bus.publisher(NAV_STATE).unwrap();
    let mut plans = bus.publisher(MISSION_PLAN).unwrap();
    let mut commands = bus.publisher(COMMAND).unwrap();
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        mirror.drain(&setpoints, 0);
    }

    let plan = mission();
    let resume = Command {
        header: header(monotonic_ns()),
        kind: CommandKind::ResumeMission,
        ..Command::default()
    };
    // Only the states after the alignment: control flies on them.
    for (i, nav) in navigation.iter().skip(1200).enumerate() {
        if i == 100 {
            // Between two cycles: the next one takes them, in process as on the bus.
            mirror.drain(&setpoints, 0);
            commands.publish(&resume).unwrap();
            plans.publish(&plan).unwrap();
            mirror.pending.push(ControlInput::Mission(plan));
            mirror.pending.push(ControlInput::Command(resume));
        }
        let mut nav = *nav;
        let now = monotonic_ns();
        nav.header.stamp_ns = now;
        nav.header.origin_ns = now;
        nav_out.publish(&nav).unwrap();
        mirror.sent = Some(nav);
        let answered = wait_for(Duration::from_secs(5), || {
            mirror.drain(&setpoints, now).then_some(())
        });
        assert!(answered.is_some(), "no setpoint for nav/state {i}");
    }
    let autopilot = mirror.stage.stage().autopilot();
    let progress = autopilot.progress(MISSION_ID);
    println!(
        "{} cycles followed ({} time-outs); waypoint {} of the mission",
        mirror.cycles, mirror.timeouts, progress.waypoint_index
    );
    assert!(mirror.cycles > 2000, "{} cycles followed", mirror.cycles);
    assert!(
        progress.waypoints_reached >= 1,
        "the mission flew: {progress:?}"
    );
    assert_eq!(terminate(&mut control, Duration::from_secs(10)), Some(0));
}
