//! Issue 5's navigation experiments (dissertation chapter 4): the simulator's sensor models
//! (`crate::sensors`, the dissertation's specs) carried along a prescribed trajectory, as the
//! dissertation's gimbal, cart and tank rig carried the real sensors, into the filter library;
//! and a long lawn-mower flown by the plant under the whole stack.
//!
//! The trajectories are `auv_synthetic::Path`s (closed-form motion: position,
//! velocity, acceleration, attitude, body rate); the sensors are the simulator's, drawn from
//! the scenario's seed. Figures: error range (max − min, the dissertation's measure) and RMS of
//! roll, pitch and yaw; position errors against the truth.

use super::plot::{Panel, Series, svg};
use super::stack::{SensorSpecs, Stack, StackSetup};
use super::{Options, Report, ScenarioError, json_number};
use crate::plant::{Environment, Seafloor};
use crate::sensors::{DepthModel, DvlModel, GRAVITY_MPS2, GpsModel, ImuModel, Noise};
use auv_control::{Command, Mission, Mode as ControlMode, SpeedRef, VerticalRef, Waypoint};
use auv_estimator::math::wrap_pi;
use auv_estimator::metrics::ErrorStats;
use auv_estimator::{Aid, Estimator, NavOutput};
use auv_synthetic::{Motion, Path, RockAxis, tank_run};
use ipc_types::SimTruth;
use serde_json::json;

/// The truth a sensor model sees for a prescribed motion.
fn truth_of(m: &Motion, altitude_m: f64, antenna_dry: bool) -> SimTruth {
    let f = m.specific_force_body();
    let v = m.velocity_body();
    SimTruth {
        sim_time_s: m.t_s,
        position_ned_m: m.position_ned_m.into(),
        euler_rad: m.euler_rad.into(),
        velocity_body_mps: v.into(),
        velocity_ned_mps: m.velocity_ned_mps.into(),
        body_rate_radps: m.body_rate_radps.into(),
        specific_force_body_mps2: f.into(),
        altitude_m,
        nearest_obstacle_m: f64::INFINITY,
        gps_antenna_dry: antenna_dry,
        ..SimTruth::default()
    }
}

/// The sensors on the rig (IMU always; GPS, DVL, depth as the case needs), seeded like the
/// device simulator's (one stream per device).
struct Rig {
    imu: ImuModel,
    gps: Option<GpsModel>,
    dvl: Option<DvlModel>,
    depth: Option<DepthModel>,
    specs: SensorSpecs,
    altitude_m: f64,
}

impl Rig {
    fn new(seed: u64, gps: bool, dvl: bool, depth: bool, altitude_m: f64) -> Self {
        let specs = SensorSpecs::default();
        let noise = |s| Noise::new(seed, s);
        Self {
            imu: ImuModel::new(specs.imu.clone(), noise(0)),
            gps: gps.then(|| GpsModel::new(specs.gps.clone(), noise(1))),
            dvl: dvl.then(|| DvlModel::new(specs.dvl.clone(), noise(2))),
            depth: depth.then(|| DepthModel::new(specs.depth.clone(), noise(3))),
            specs,
            altitude_m,
        }
    }

    /// The same rig with the GPS antenna at `antenna_body_m` (body axes, m).
    fn with_gps_antenna(mut self, antenna_body_m: [f64; 3]) -> Self {
        self.gps = self.gps.map(|g| g.with_antenna(antenna_body_m));
        self
    }

    /// The same rig with the GPS receiver's slow error switched off (white noise only).
    fn without_gps_slow_error(mut self) -> Self {
        self.specs.gps.position_drift_m = 0.0;
        self.gps = self.gps.map(GpsModel::without_slow_error);
        self
    }

    /// The noise settings, for the report.
    fn settings(&self) -> serde_json::Value {
        let s = &self.specs;
        json!({
            "imu": {
                "rate_hz": s.imu.rate_hz,
                "gyro_noise_dps": s.imu.gyro_noise_dps,
                "gyro_bias_dps": s.imu.gyro_bias_dps,
                "gyro_bias_walk_dps_per_sqrt_s": s.imu.gyro_bias_walk_dps_per_sqrt_s,
                "accel_noise_mg": s.imu.accel_noise_mg,
                "accel_bias_mps2": s.imu.accel_bias_mps2,
                "mag_noise_mgauss": s.imu.mag_noise_mgauss,
                "magnetic_field_ned_ut": s.imu.magnetic_field_ned_ut,
            },
            "gps": self.gps.as_ref().map(|_| json!({
                "rate_hz": s.gps.rate_hz,
                "position_noise_m": s.gps.position_noise_m,
                "position_drift_m": s.gps.position_drift_m,
                "position_drift_tau_s": s.gps.position_drift_tau_s,
                "velocity_noise_mps": s.gps.velocity_noise_mps,
            })),
            "dvl": self.dvl.as_ref().map(|_| json!({
                "rate_hz": s.dvl.rate_hz,
                "scale_noise": s.dvl.scale_noise,
                "offset_noise_mps": s.dvl.offset_noise_mps,
                "altitude_m": self.altitude_m,
            })),
            "depth": self.depth.as_ref().map(|_| json!({
                "rate_hz": s.depth.rate_hz,
                "sigma_pa": s.depth.accuracy_fraction_of_full_scale * s.depth.full_scale_bar * 1e5,
            })),
        })
    }
}

/// One IMU step of a prescribed run.
struct Step<'a> {
    t_s: f64,
    truth: &'a Motion,
    out: &'a NavOutput,
    /// When a GPS fix was fused in this step: its horizontal distance from the estimate just
    /// before (the innovation, m).
    gps_innovation_m: Option<f64>,
}

/// Feeds `path` through `rig` into `filter` at the sensors' rates (IMU 100 Hz, GPS and DVL
/// 5 Hz, depth 20 Hz), the GPS only while `gps_on(t)`; `each` after every IMU step.
fn drive(
    filter: &mut Estimator,
    path: &Path,
    rig: &mut Rig,
    gps_on: impl Fn(f64) -> bool,
    mut each: impl FnMut(&Step<'_>),
) {
    let steps = (path.duration_s() * 100.0).round() as u64;
    let origin = rig.specs.gps.origin();
    for k in 0..=steps {
        let stamp = k * 10_000_000;
        let t = k as f64 * 0.01;
        let motion = path.motion(t);
        let truth = truth_of(&motion, rig.altitude_m, true);
        let r = rig.imu.measure(&truth, 0.01);
        let _ = filter.process_imu(&auv_estimator::ImuSample {
            stamp_ns: stamp,
            angular_rate_radps: r.angular_rate_radps,
            specific_force_mps2: r.specific_force_mps2,
            magnetic_field_ut: r.magnetic_field_ut,
        });
        let mut gps_innovation_m = None;
        if let Some(gps) = &mut rig.gps
            && k % 20 == 0
            && let Some(fix) = gps.measure(&truth, 0.2)
            && gps_on(t)
        {
            let fix_ned = origin.to_ned(fix.latitude_deg, fix.longitude_deg, fix.altitude_m);
            let before = filter.output().position_ned_m;
            gps_innovation_m = Some((fix_ned[0] - before[0]).hypot(fix_ned[1] - before[1]));
            filter.update_gps(&auv_estimator::GpsFix {
                stamp_ns: stamp,
                position_ned_m: fix_ned,
                velocity_ned_mps: Some(fix.velocity_ned_mps),
                quality: None,
            });
        }
        if let Some(dvl) = &mut rig.dvl
            && k % 20 == 10
        {
            let d = dvl.measure(&truth);
            filter.update_dvl(&auv_estimator::DvlSample {
                stamp_ns: stamp,
                velocity_mps: d.velocity_body_mps,
                valid: d.bottom_lock,
                altitude_m: d.bottom_lock.then_some(d.altitude_m),
            });
        }
        if let Some(depth) = &mut rig.depth
            && k % 5 == 0
        {
            let p = depth.measure(&truth).pressure_pa;
            let s = &rig.specs.depth;
            filter.update_depth(&auv_estimator::DepthSample {
                stamp_ns: stamp,
                depth_m: (p - s.atmospheric_pa) / (s.water_density_kgpm3 * GRAVITY_MPS2),
            });
        }
        let out = filter.output();
        each(&Step {
            t_s: t,
            truth: &motion,
            out: &out,
            gps_innovation_m,
        });
    }
}

fn attitude_error_deg(out: &NavOutput, truth: &Motion) -> [f64; 3] {
    [0, 1, 2].map(|i| wrap_pi(out.euler_rad[i] - truth.euler_rad[i]).to_degrees())
}

fn horizontal_error_m(out: &NavOutput, truth: &Motion) -> f64 {
    (out.position_ned_m[0] - truth.position_ned_m.x)
        .hypot(out.position_ned_m[1] - truth.position_ned_m.y)
}

/// Attitude error panels (estimate − truth, degrees) over time.
fn attitude_plot(title: &str, t: &[f64], errors: &[[f64; 3]]) -> String {
    let names = ["roll", "pitch", "yaw"];
    let colours = ["#c0392b", "#2471a3", "#1e8449"];
    let panels: Vec<Panel> = (0..3)
        .map(|i| {
            Panel::new(
                &format!("{title}: {} error (estimate − truth)", names[i]),
                "t (s)",
                "error (°)",
            )
            .with(Series::line(
                names[i],
                colours[i],
                t.iter().zip(errors).map(|(t, e)| [*t, e[i]]).collect(),
            ))
        })
        .collect();
    svg(&panels, 250.0)
}

fn ahrs(
    name: &str,
    options: &Options,
    path: &Path,
    from_s: f64,
    published: [f64; 3],
    description: &str,
) -> Result<Report, ScenarioError> {
    let mut filter = Estimator::new(options.configs.estimator)
        .map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut rig = Rig::new(options.seed, false, false, false, 10.0);
    let mut stats = [ErrorStats::new(); 3];
    let (mut t, mut e) = (Vec::new(), Vec::new());
    let to_s = path.duration_s();
    drive(
        &mut filter,
        path,
        &mut rig,
        |_| false,
        |s| {
            let err = attitude_error_deg(s.out, s.truth);
            if s.t_s >= from_s && s.t_s <= to_s {
                for (stat, e) in stats.iter_mut().zip(err) {
                    stat.push(e);
                }
            }
            if s.t_s >= 10.0 && ((s.t_s * 100.0).round() as u64).is_multiple_of(5) {
                t.push(s.t_s);
                e.push(err);
            }
        },
    );
    let mut r = Report::new(name, options, description);
    r.number("roll_err_range_deg", stats[0].range());
    r.number("pitch_err_range_deg", stats[1].range());
    r.number("yaw_err_range_deg", stats[2].range());
    r.number("roll_rms_deg", stats[0].rms());
    r.number("pitch_rms_deg", stats[1].rms());
    r.number("yaw_rms_deg", stats[2].rms());
    r.number("measured_from_s", from_s);
    r.number("measured_to_s", to_s);
    for (i, axis) in ["roll", "pitch", "yaw"].iter().enumerate() {
        r.check(
            &format!("{axis}_err_range_deg"),
            "<",
            published[i],
            Some(&format!("{:.2}°", published[i])),
        );
    }
    r.settings = rig.settings();
    r.plots.push((name.to_owned(), attitude_plot(name, &t, &e)));
    Ok(r)
}

/// `ahrs-static`: still at roll 3°, pitch −2°, heading 140° for 75 s; 10 s alignment, 5 s
/// settling, the error measured over the last 60 s.
pub fn ahrs_static(options: &Options) -> Result<Report, ScenarioError> {
    let hold = options.scaled(60.0, 10.0);
    let path = Path::new([0.0; 3], [3.0, -2.0, 140.0]).hold(15.0 + hold);
    ahrs(
        "ahrs-static",
        options,
        &path,
        15.0,
        [0.25, 0.20, 0.50],
        "still (roll 3°, pitch −2°, heading 140°); error over 60 s after 10 s alignment and 5 s settling",
    )
}

/// `ahrs-rotation`: after alignment, ±25° about x (period 4 s, peak 39 °/s) three times, a
/// pause, the same about y; measured from the first motion to the end.
pub fn ahrs_rotation(options: &Options) -> Result<Report, ScenarioError> {
    let cycles = if options.length < 1.0 { 1 } else { 3 };
    let path = Path::new([0.0; 3], [0.0, 0.0, -60.0])
        .hold(15.0)
        .rock(RockAxis::Roll, 25.0, 4.0, cycles)
        .hold(2.0)
        .rock(RockAxis::Pitch, 25.0, 4.0, cycles)
        .hold(5.0);
    ahrs(
        "ahrs-rotation",
        options,
        &path,
        15.0,
        [0.45, 0.60, 0.80],
        "rocked ±25° about x (4 s period, peak 39 °/s), then about y, after 10 s alignment",
    )
}

/// `gps-ins-walk`: a cart between A (0, 0) and B (0, 18.5) at 1.2 m/s, stopping at each end;
/// A→B, B→A with the GPS on, then A→B with the GPS off (the "5th step"), then still with it on.
pub fn gps_ins_walk(options: &Options) -> Result<Report, ScenarioError> {
    let a = [0.0, 0.0, 0.0];
    let b = [0.0, 18.5, 0.0];
    let mut marks: Vec<(&str, f64)> = Vec::new();
    let mut path = Path::new(a, [0.0, 0.0, 90.0])
        .hold(20.0)
        .line_to(b, 1.2, 2.0);
    marks.push(("B", path.duration_s()));
    path = path
        .hold(3.0)
        .turn(180.0, 3.0)
        .hold(4.0)
        .line_to(a, 1.2, 2.0);
    marks.push(("A", path.duration_s()));
    path = path.hold(3.0).turn(-180.0, 3.0).hold(4.0);
    let off_from = path.duration_s();
    path = path.line_to(b, 1.2, 2.0);
    let off_to = path.duration_s();
    marks.push(("B (GPS off)", off_to));
    let path = path.hold(15.0);
    let mut filter = Estimator::new(options.configs.estimator)
        .map_err(|e| ScenarioError::Setup(e.to_string()))?;
    // The fixes are of the antenna, where the vehicle carries it; the estimator's config
    // (configs/estimator.toml) removes the same lever arm.
    let antenna = options.configs.vehicle.rigid_body.gps_antenna_body_m;
    let mut rig = Rig::new(options.seed, true, false, false, 10.0).with_gps_antenna(antenna);
    let gps_on = |t: f64| !(off_from..off_to).contains(&t);
    // The figures "with the GPS on": before the GPS-off leg, and 3 s after it (the filter
    // catching up).
    let scored_gps_on = |t: f64| t < off_from || t > off_to + 3.0;
    let (mut max_on, mut err_at_off, mut err_end_off, mut max_off, mut max_after) =
        (0f64, 0.0, 0.0, 0f64, 0f64);
    // The estimate against the receiver's own fixes, where the error against the truth is
    // taken: the only reference a cart test with a 1.7 m GPS has.
    let mut max_innovation = 0f64;
    // The error against the horizontal σ the filter reports, GPS on: is it honest?
    let mut max_err_over_sigma = 0f64;
    let mut at_marks = Vec::new();
    let mut sigma_end_off = 0.0;
    let (mut track_t, mut track_e, mut track_truth, mut track_est) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    drive(&mut filter, &path, &mut rig, gps_on, |s| {
        if s.t_s < 20.0 {
            return;
        }
        let err = horizontal_error_m(s.out, s.truth);
        if scored_gps_on(s.t_s) {
            let sigma = s.out.position_sigma_m();
            max_err_over_sigma = max_err_over_sigma.max(err / sigma[0].hypot(sigma[1]));
        }
        if let Some(innovation) = s.gps_innovation_m
            && scored_gps_on(s.t_s)
        {
            max_innovation = max_innovation.max(innovation);
        }
        if s.t_s < off_from {
            max_on = max_on.max(err);
            err_at_off = err;
        } else if s.t_s < off_to {
            max_off = max_off.max(err);
            err_end_off = err;
            let sg = s.out.position_sigma_m();
            sigma_end_off = sg[0].hypot(sg[1]);
        } else if s.t_s > off_to + 3.0 {
            max_after = max_after.max(err);
            max_on = max_on.max(err);
        }
        if marks.iter().any(|m| (m.1 - s.t_s).abs() < 0.005) {
            at_marks.push(err);
        }
        if ((s.t_s * 100.0).round() as u64).is_multiple_of(10) {
            track_t.push(s.t_s);
            track_e.push(err);
            track_truth.push([s.truth.position_ned_m.y, s.truth.position_ned_m.x]);
            track_est.push([s.out.position_ned_m[1], s.out.position_ned_m[0]]);
        }
    });
    let mut r = Report::new(
        "gps-ins-walk",
        options,
        "cart A(0,0) ↔ B(0,18.5) at 1.2 m/s, GPS 5 Hz; GPS off for the third leg",
    );
    r.number("max_pos_err_m", max_on);
    r.figure(
        "pos_err_at_waypoints_m",
        at_marks.iter().map(|e| json_number(*e)).collect::<Vec<_>>(),
    );
    r.figure("waypoints", marks.iter().map(|m| m.0).collect::<Vec<_>>());
    r.number("gps_off_drift_m", err_end_off - err_at_off);
    r.number("gps_off_max_err_m", max_off);
    r.number("gps_off_sigma_m", sigma_end_off);
    r.number("gps_off_duration_s", off_to - off_from);
    r.number("max_err_after_gps_back_m", max_after);
    r.number("max_gps_innovation_m", max_innovation);
    r.number("max_err_over_sigma", max_err_over_sigma);
    // The settings the figures above were taken with (the white-only run below differs).
    r.settings = rig.settings();
    // The same walk with a receiver whose error is white only (its slow part switched off,
    // everything else and the seed the same): what the filter and the INS add to the fixes,
    // which is all a cart test surveyed with the same receiver can see.
    let mut filter = Estimator::new(options.configs.estimator)
        .map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut rig = Rig::new(options.seed, true, false, false, 10.0)
        .without_gps_slow_error()
        .with_gps_antenna(antenna);
    let mut max_on_white = 0f64;
    drive(&mut filter, &path, &mut rig, gps_on, |s| {
        if s.t_s >= 20.0 && scored_gps_on(s.t_s) {
            max_on_white = max_on_white.max(horizontal_error_m(s.out, s.truth));
        }
    });
    r.number("max_pos_err_white_gps_m", max_on_white);
    r.check("max_pos_err_m", "<", 0.2, Some("0.2 m max dynamic error"));
    let panels = vec![
        Panel::new(
            "gps-ins-walk: track (truth, estimate)",
            "east (m)",
            "north (m)",
        )
        .with(Series::line("truth", "black", track_truth))
        .with(Series::dashed("estimate", "#c0392b", track_est)),
        Panel::new("horizontal position error", "t (s)", "error (m)")
            .with(Series::line(
                "|estimate − truth|",
                "#c0392b",
                track_t
                    .iter()
                    .zip(&track_e)
                    .map(|(t, e)| [*t, *e])
                    .collect(),
            ))
            .with(Series::dashed(
                "GPS off",
                "#888888",
                vec![
                    [off_from, 0.0],
                    [off_from, max_off],
                    [off_to, max_off],
                    [off_to, 0.0],
                ],
            )),
    ];
    r.plots
        .push(("gps-ins-walk".to_owned(), svg(&panels, 320.0)));
    Ok(r)
}

/// `dvl-ins-tank`: A(0,0) → B(0,1.4) → C(2.6,1.4) → B → A at 0.2 m/s, 5 s at each, 0.5 m deep,
/// 1 m above the bottom, heading fixed (the motion rig translates the sensors); DVL, depth and
/// compass, no GPS. Error at each waypoint.
pub fn dvl_ins_tank(options: &Options) -> Result<Report, ScenarioError> {
    let (path, marks) = tank_run();
    let mut config = options.configs.estimator;
    config.initial.position_ned_m = path.motion(0.0).position_ned_m.into();
    config.initial.position_sigma_m = [0.01, 0.01, 0.1];
    config.gps_position.enabled = false;
    config.gps_velocity.enabled = false;
    let mut filter = Estimator::new(config).map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut rig = Rig::new(options.seed, false, true, true, 1.0);
    let mut errors = Vec::new();
    let mut max_err = 0f64;
    let (mut truth_xy, mut est_xy) = (Vec::new(), Vec::new());
    drive(
        &mut filter,
        &path,
        &mut rig,
        |_| false,
        |s| {
            let err = horizontal_error_m(s.out, s.truth);
            if s.t_s > 15.0 {
                max_err = max_err.max(err);
            }
            if marks.iter().any(|m| (m.t_s - s.t_s).abs() < 0.005) {
                errors.push(err);
            }
            if s.t_s > 10.0 && ((s.t_s * 100.0).round() as u64).is_multiple_of(10) {
                truth_xy.push([s.truth.position_ned_m.y, s.truth.position_ned_m.x]);
                est_xy.push([s.out.position_ned_m[1], s.out.position_ned_m[0]]);
            }
        },
    );
    let mut r = Report::new(
        "dvl-ins-tank",
        options,
        "tank A(0,0) → B(0,1.4) → C(2.6,1.4) → B → A at 0.2 m/s; DVL, depth, compass",
    );
    r.figure(
        "pos_err_at_waypoints_m",
        errors.iter().map(|e| json_number(*e)).collect::<Vec<_>>(),
    );
    r.figure(
        "waypoints",
        marks.iter().map(|m| m.name).collect::<Vec<_>>(),
    );
    let worst = errors.iter().copied().fold(0.0, f64::max);
    r.number("max_err_at_waypoints_m", worst);
    r.number("max_pos_err_m", max_err);
    r.number(
        "dvl_rejected",
        filter.output().aid(Aid::Dvl).rejected as f64,
    );
    r.check("max_err_at_waypoints_m", "<", 0.2, Some("about 0.2 m"));
    r.settings = rig.settings();
    let wps: Vec<[f64; 2]> = [[0.0, 0.0], [1.4, 0.0], [1.4, 2.6]].to_vec();
    let panel = Panel::new("dvl-ins-tank: truth and estimate", "east (m)", "north (m)")
        .with(Series::line("truth", "black", truth_xy))
        .with(Series::dashed("estimate", "#c0392b", est_xy))
        .with(Series::markers("A, B, C", "#2471a3", wps))
        .equal();
    r.plots
        .push(("dvl-ins-tank".to_owned(), svg(&[panel], 520.0)));
    Ok(r)
}

/// The lawn-mower of `dvl-ins-long`: `legs` legs of `leg_m` north and south, `spacing_m` apart.
fn lawn_mower(legs: usize, leg_m: f64, spacing_m: f64, depth_m: f64) -> Vec<Waypoint> {
    let mut w = Vec::new();
    let mut east = 0.0;
    for i in 0..legs {
        let north = if i % 2 == 0 { leg_m } else { 0.0 };
        w.push(Waypoint {
            north_m: north,
            east_m: east,
            vertical: VerticalRef::Depth(depth_m),
            speed: SpeedRef::Fixed(1.5),
            acceptance_radius_m: 3.0,
        });
        east += spacing_m;
        if i + 1 < legs {
            w.push(Waypoint {
                north_m: north,
                east_m: east,
                vertical: VerticalRef::Depth(depth_m),
                speed: SpeedRef::Fixed(1.5),
                acceptance_radius_m: 3.0,
            });
        }
    }
    w
}

/// `dvl-ins-long`: the whole stack flies a lawn-mower (8 legs of 225 m, 30 m apart, ≈ 2 km) at
/// 10 m depth, 20 m above a flat bottom, navigating on the filter's solution with the DVL and
/// the depth sensor only (GPS off from the start: submerged). The filter starts from the
/// vehicle's true state under way (its initial uncertainty as configured). Drift: final
/// horizontal error over the distance travelled.
pub fn dvl_ins_long(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let legs = if options.length < 1.0 { 2 } else { 8 };
    let leg_m = options.scaled(225.0, 60.0);
    let depth = 10.0;
    let waypoints = lawn_mower(legs, leg_m, 30.0, depth);
    let mission =
        Mission::new(&waypoints).map_err(|e| ScenarioError::Setup(format!("mission: {e}")))?;
    let mut setup = StackSetup::scenario(
        options,
        Environment {
            seafloor: Seafloor::Flat { depth_m: 30.0 },
            obstacles: Vec::new(),
            current_ned_mps: [0.0; 3],
        },
        super::stack::under_way(&c.vehicle, [-20.0, 0.0, depth], 0.0, 0.0, 1.5),
    );
    setup.estimator.gps_position.enabled = false;
    setup.estimator.gps_velocity.enabled = false;
    setup.sensors.sonar_enabled = false;
    let mut stack = Stack::new(setup)?;
    stack.autopilot_mut().set_mission(mission);
    let command = Command {
        mode: ControlMode::Mission,
        ..Command::default()
    };
    let mut distance = 0.0;
    let mut last = stack.truth().position_ned_m;
    let mut max_err = 0f64;
    let (mut truth_xy, mut est_xy, mut err_t) = (Vec::new(), Vec::new(), Vec::new());
    let limit_s = 2.0 * (legs as f64 * (leg_m + 60.0)) / 1.5 + 60.0;
    let mut nan = 0u64;
    let mut k = 0u64;
    while stack.time_s() < limit_s && !stack.output().mission_complete {
        stack.step(&command);
        k += 1;
        if !k.is_multiple_of(10) {
            continue;
        }
        let t = stack.truth();
        let p = t.position_ned_m;
        distance += (p[0] - last[0]).hypot(p[1] - last[1]);
        last = p;
        let o = stack.nav_output();
        let err = (o.position_ned_m[0] - p[0]).hypot(o.position_ned_m[1] - p[1]);
        max_err = max_err.max(err);
        if o.position_ned_m.iter().chain(&p).any(|v| !v.is_finite()) {
            nan += 1;
        }
        if k.is_multiple_of(1000) {
            truth_xy.push([p[1], p[0]]);
            est_xy.push([o.position_ned_m[1], o.position_ned_m[0]]);
            err_t.push([stack.time_s(), err]);
        }
    }
    let o = stack.nav_output();
    let p = stack.truth().position_ned_m;
    let final_err = (o.position_ned_m[0] - p[0]).hypot(o.position_ned_m[1] - p[1]);
    let sigma = o.position_sigma_m();
    let mut r = Report::new(
        "dvl-ins-long",
        options,
        "lawn-mower flown by the plant at 10 m depth, 20 m altitude, 1.5 m/s; DVL and depth only",
    );
    r.number("distance_m", distance);
    r.number("duration_s", stack.time_s());
    r.number("final_pos_err_m", final_err);
    r.number("max_pos_err_m", max_err);
    r.number("final_sigma_m", sigma[0].hypot(sigma[1]));
    r.number("drift_pct_dt", 100.0 * final_err / distance.max(1e-9));
    r.figure("mission_complete", stack.output().mission_complete);
    r.number("nan_count", nan as f64);
    r.check(
        "drift_pct_dt",
        "<=",
        0.5,
        Some("target ≤ 0.5 % of distance"),
    );
    r.check("nan_count", "==", 0.0, None);
    let rig = Rig::new(options.seed, false, true, true, 20.0);
    r.settings = rig.settings();
    let panels = vec![
        Panel::new("dvl-ins-long: track", "east (m)", "north (m)")
            .with(Series::line("truth", "black", truth_xy))
            .with(Series::dashed("estimate", "#c0392b", est_xy))
            .equal(),
        Panel::new("horizontal position error", "t (s)", "error (m)").with(Series::line(
            "|estimate − truth|",
            "#c0392b",
            err_t,
        )),
    ];
    r.plots
        .push(("dvl-ins-long".to_owned(), svg(&panels, 420.0)));
    Ok(r)
}
