//! Issue 6's guidance and control experiments (dissertation chapter 6) and the stack's default
//! mission, each flown by the whole stack ([`Stack`]) around the plant.
//!
//! The dissertation gives the setups in words (section 6.2-6.5); where it leaves a number out
//! (obstacle positions, the combined run's depth commands, the vertical obstacles' shapes) the
//! choice is stated at the scenario and in `docs/results.md`. Positions are (north, east) in
//! metres, as the dissertation's (x, y).

use super::plot::{Panel, Series, svg};
use super::stack::{FilterStart, SensorSpecs, Stack, StackSetup, under_way};
use super::{Options, Report, ScenarioError};
use crate::plant::{Environment, Obstacle, PlantState, Seafloor, floating_depth_m};
use auv_control::{
    Command, Mission, Mode as ControlMode, SpeedRef, VerticalRef, Waypoint, angle_diff,
    cross_track_error,
};
use auv_estimator::Mode as NavMode;
use auv_estimator::math::wrap_pi;
use serde_json::json;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// One record of a flight (10 Hz).
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    t: f64,
    truth: [f64; 3],
    euler: [f64; 3],
    nav: [f64; 3],
    nav_yaw: f64,
    u: f64,
    rudder: f64,
    mass: f64,
    mass_target: f64,
    thrust: f64,
    depth_ref: f64,
    /// The rate-limited reference the depth law follows (NaN without one).
    shaped_depth_ref: f64,
    heading_ref: f64,
    speed_ref: f64,
    clearance: f64,
    altitude: f64,
    counted: u32,
    vertical: bool,
    /// Heave velocity and pitch rate, truth and as the autopilot got them.
    w: [f64; 2],
    q: [f64; 2],
    nav_pitch: f64,
    /// ψ̄_oa and the cross-track error the autopilot flew with.
    oa: f64,
    eps: f64,
}

/// A flight: the records and the whole-run statistics (taken at every control step, 100 Hz).
#[derive(Debug, Clone)]
struct Flight {
    samples: Vec<Sample>,
    min_clearance_m: f64,
    collisions: u32,
    in_contact: bool,
    min_altitude_m: f64,
    nan_count: u64,
    max_rudder_deg: f64,
    rudder_at_stop_s: f64,
    max_abs_mass_m: f64,
    mass_at_stop_s: f64,
    max_pitch_deg: f64,
    max_cross_track_m: f64,
    depth_err_max_m: f64,
    depth_err_sq: f64,
    depth_err_n: u64,
    nav_err_sq: f64,
    nav_err_max_m: f64,
    nav_err_n: u64,
    waypoints_reached: u32,
    waypoints_passed: u32,
    waypoints_total: u32,
    /// Closest approach to each waypoint while it was the target (m).
    closest_m: Vec<f64>,
    completed_at_s: Option<f64>,
    mission_started_at_s: Option<f64>,
    leg_start: Option<[f64; 2]>,
    leg_index: u32,
}

impl Flight {
    fn new() -> Self {
        Self {
            samples: Vec::new(),
            min_clearance_m: f64::INFINITY,
            collisions: 0,
            in_contact: false,
            min_altitude_m: f64::INFINITY,
            nan_count: 0,
            max_rudder_deg: 0.0,
            rudder_at_stop_s: 0.0,
            max_abs_mass_m: 0.0,
            mass_at_stop_s: 0.0,
            max_pitch_deg: 0.0,
            max_cross_track_m: 0.0,
            depth_err_max_m: 0.0,
            depth_err_sq: 0.0,
            depth_err_n: 0,
            nav_err_sq: 0.0,
            nav_err_max_m: 0.0,
            nav_err_n: 0,
            waypoints_reached: 0,
            waypoints_passed: 0,
            waypoints_total: 0,
            closest_m: Vec::new(),
            completed_at_s: None,
            mission_started_at_s: None,
            leg_start: None,
            leg_index: 0,
        }
    }

    /// Takes the statistics of the stack's current state (call after each control step).
    fn observe(&mut self, stack: &Stack, record: bool) {
        let t = stack.truth();
        let o = stack.output();
        let n = stack.nav_output();
        let clearance = stack.hull_clearance_m();
        let altitude = stack.hull_altitude_m();
        let finite = t
            .position_ned_m
            .iter()
            .chain(&t.euler_rad)
            .chain(&t.velocity_body_mps)
            .chain(&n.position_ned_m)
            .chain(&n.euler_rad)
            .chain(&[
                o.rudder_rad,
                o.thrust_n,
                o.mass_position_m,
                stack.mass_force_n(),
            ])
            .all(|v| v.is_finite());
        if !finite {
            self.nan_count += 1;
        }
        self.min_clearance_m = self.min_clearance_m.min(clearance);
        self.min_altitude_m = self.min_altitude_m.min(altitude);
        let contact = clearance <= 0.0 || altitude <= 0.0;
        if contact && !self.in_contact {
            self.collisions += 1;
        }
        self.in_contact = contact;
        let rudder_deg = t.rudder_rad.abs() / DEG;
        self.max_rudder_deg = self.max_rudder_deg.max(rudder_deg);
        if rudder_deg >= 29.9 {
            self.rudder_at_stop_s += 0.01;
        }
        self.max_abs_mass_m = self.max_abs_mass_m.max(t.mass_position_m.abs());
        if t.mass_position_m.abs() >= 0.097 {
            self.mass_at_stop_s += 0.01;
        }
        self.max_pitch_deg = self.max_pitch_deg.max(t.euler_rad[1].abs() / DEG);
        let e = [
            n.position_ned_m[0] - t.position_ned_m[0],
            n.position_ned_m[1] - t.position_ned_m[1],
            n.position_ned_m[2] - t.position_ned_m[2],
        ];
        let err = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        if err.is_finite() {
            self.nav_err_sq += err * err;
            self.nav_err_n += 1;
            self.nav_err_max_m = self.nav_err_max_m.max(err);
        }
        // Depth keeping: against the reference the depth law follows, from 10 s on, and only
        // while it is within 1 m (the dives and climbs to a new depth are transients).
        let shaped = stack
            .autopilot()
            .depth_controller()
            .shaped_reference_m()
            .unwrap_or(o.depth_ref_m);
        let depth_err = t.position_ned_m[2] - shaped;
        if stack.time_s() >= 10.0
            && o.depth_ref_m > 0.5
            && (shaped - o.depth_ref_m).abs() < 1e-6
            && depth_err.is_finite()
        {
            self.depth_err_max_m = self.depth_err_max_m.max(depth_err.abs());
            self.depth_err_sq += depth_err * depth_err;
            self.depth_err_n += 1;
        }
        if o.mode == ControlMode::Mission {
            if self.mission_started_at_s.is_none() {
                self.mission_started_at_s = Some(stack.time_s());
                self.leg_start = Some([t.position_ned_m[0], t.position_ned_m[1]]);
                self.leg_index = o.waypoint_index;
            }
            let mission = stack.autopilot().mission();
            if o.waypoint_index != self.leg_index {
                self.leg_start = mission
                    .get(o.waypoint_index.saturating_sub(1) as usize)
                    .map(|w| [w.north_m, w.east_m])
                    .or(self.leg_start);
                self.leg_index = o.waypoint_index;
            }
            self.closest_m.resize(mission.len(), f64::INFINITY);
            let here = [t.position_ned_m[0], t.position_ned_m[1]];
            for k in [o.waypoint_index.saturating_sub(1), o.waypoint_index] {
                if let Some(w) = mission.get(k as usize)
                    && k <= o.waypoints_reached
                {
                    let d = (w.north_m - here[0]).hypot(w.east_m - here[1]);
                    let c = &mut self.closest_m[k as usize];
                    *c = c.min(d);
                }
            }
            if let (Some(from), Some(to)) = (self.leg_start, mission.get(o.waypoint_index as usize))
            {
                let eps = cross_track_error(
                    from,
                    [to.north_m, to.east_m],
                    [t.position_ned_m[0], t.position_ned_m[1]],
                );
                self.max_cross_track_m = self.max_cross_track_m.max(eps.abs());
            }
        }
        self.waypoints_reached = o.waypoints_reached;
        self.waypoints_passed = o.waypoints_passed;
        self.waypoints_total = o.waypoints_total;
        if o.mission_complete && self.completed_at_s.is_none() {
            self.completed_at_s = Some(stack.time_s());
        }
        if record {
            self.samples.push(Sample {
                t: stack.time_s(),
                truth: t.position_ned_m,
                euler: t.euler_rad,
                nav: n.position_ned_m,
                nav_yaw: n.euler_rad[2],
                u: t.velocity_body_mps[0],
                rudder: t.rudder_rad,
                mass: t.mass_position_m,
                mass_target: o.mass_position_m,
                thrust: t.thrust_n,
                depth_ref: o.depth_ref_m,
                shaped_depth_ref: stack
                    .autopilot()
                    .depth_controller()
                    .shaped_reference_m()
                    .unwrap_or(f64::NAN),
                heading_ref: o.heading_ref_rad,
                speed_ref: o.speed_ref_mps,
                clearance,
                altitude,
                counted: o.obstacles_counted,
                vertical: o.vertical_avoidance_active,
                w: [t.velocity_body_mps[2], stack.nav().velocity_body_mps[2]],
                q: [t.body_rate_radps[1], stack.nav().body_rate_radps[1]],
                nav_pitch: stack.nav().euler_rad[1],
                oa: o.obstacle_heading_rad,
                eps: o.cross_track_m,
            });
        }
    }

    fn nav_err_rms_m(&self) -> f64 {
        (self.nav_err_sq / self.nav_err_n.max(1) as f64).sqrt()
    }

    /// The common figures of every closed-loop run.
    fn report_common(&self, r: &mut Report) {
        r.number("max_rudder_deg", self.max_rudder_deg);
        r.number("rudder_at_stop_s", self.rudder_at_stop_s);
        r.number("max_abs_mass_m", self.max_abs_mass_m);
        r.number("mass_at_stop_s", self.mass_at_stop_s);
        r.number("max_pitch_deg", self.max_pitch_deg);
        if self.depth_err_n > 0 {
            r.number("depth_err_max_m", self.depth_err_max_m);
            r.number(
                "depth_err_rms_m",
                (self.depth_err_sq / self.depth_err_n as f64).sqrt(),
            );
        }
        r.number("nav_err_rms_m", self.nav_err_rms_m());
        r.number("nav_err_max_m", self.nav_err_max_m);
        r.number("nan_count", self.nan_count as f64);
    }

    fn report_obstacles(&self, r: &mut Report) {
        r.number("collisions", f64::from(self.collisions));
        r.number("min_clearance_m", self.min_clearance_m);
        r.number("min_altitude_m", self.min_altitude_m);
    }

    fn report_mission(&self, r: &mut Report) {
        r.number("waypoints_reached", f64::from(self.waypoints_reached));
        r.number("waypoints_total", f64::from(self.waypoints_total));
        r.number("waypoints_passed", f64::from(self.waypoints_passed));
        r.number(
            "waypoints_captured",
            f64::from(self.waypoints_reached - self.waypoints_passed),
        );
        let reached = (self.waypoints_reached as usize).min(self.closest_m.len());
        let miss = self.closest_m[..reached]
            .iter()
            .copied()
            .fold(0.0, f64::max);
        r.number("max_waypoint_miss_m", miss);
        r.number("max_cross_track_m", self.max_cross_track_m);
        r.figure("mission_complete", self.completed_at_s.is_some());
        let total = match (self.completed_at_s, self.mission_started_at_s) {
            (Some(end), Some(start)) => end - start,
            _ => f64::NAN,
        };
        r.number("total_time_s", total);
    }

    /// The records as CSV.
    fn csv(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::from(
            "t_s,north_m,east_m,depth_m,roll_deg,pitch_deg,yaw_deg,nav_north_m,nav_east_m,nav_depth_m,nav_yaw_deg,u_mps,rudder_deg,mass_m,mass_target_m,thrust_n,depth_ref_m,shaped_depth_ref_m,heading_ref_deg,speed_ref_mps,clearance_m,altitude_m,counted,vertical,w_mps,nav_w_mps,q_dps,nav_q_dps,nav_pitch_deg,oa_deg,cross_track_m\n",
        );
        for s in &self.samples {
            let _ = writeln!(
                out,
                "{:.2},{:.3},{:.3},{:.3},{:.2},{:.2},{:.2},{:.3},{:.3},{:.3},{:.2},{:.3},{:.2},{:.4},{:.4},{:.2},{:.3},{:.3},{:.2},{:.3},{:.2},{:.2},{},{},{:.4},{:.4},{:.3},{:.3},{:.3},{:.2},{:.2}",
                s.t,
                s.truth[0],
                s.truth[1],
                s.truth[2],
                s.euler[0] / DEG,
                s.euler[1] / DEG,
                s.euler[2] / DEG,
                s.nav[0],
                s.nav[1],
                s.nav[2],
                s.nav_yaw / DEG,
                s.u,
                s.rudder / DEG,
                s.mass,
                s.mass_target,
                s.thrust,
                s.depth_ref,
                s.shaped_depth_ref,
                s.heading_ref / DEG,
                s.speed_ref,
                s.clearance,
                s.altitude,
                s.counted,
                u8::from(s.vertical),
                s.w[0],
                s.w[1],
                s.q[0] / DEG,
                s.q[1] / DEG,
                s.nav_pitch / DEG,
                s.oa / DEG,
                s.eps
            );
        }
        out
    }

    fn series(&self, f: impl Fn(&Sample) -> f64) -> Vec<[f64; 2]> {
        self.samples.iter().map(|s| [s.t, f(s)]).collect()
    }

    /// The run's plot, `panels` of `panel_height` px, and its 10 Hz trace, under `name`.
    fn publish(&self, r: &mut Report, name: &str, panels: &[Panel], panel_height: f64) {
        r.plots.push((name.to_owned(), svg(panels, panel_height)));
        r.traces.push((name.to_owned(), self.csv()));
    }

    /// The time-series panels: heading, rudder, depth, pitch, mass, speed.
    fn time_panels(&self, name: &str) -> Vec<Panel> {
        let deg = |v: f64| v / DEG;
        let heading = |v: f64| v.rem_euclid(std::f64::consts::TAU) / DEG;
        vec![
            Panel::new(&format!("{name}: heading"), "t (s)", "heading (°)")
                .with(Series::line(
                    "ψ (truth)",
                    "black",
                    self.series(|s| heading(s.euler[2])),
                ))
                .with(Series::dashed(
                    "ψ reference",
                    "#c0392b",
                    self.series(|s| heading(s.heading_ref)),
                )),
            Panel::new("rudder", "t (s)", "δr (°, REMUS sign)").with(Series::line(
                "rudder",
                "#2471a3",
                self.series(|s| deg(s.rudder)),
            )),
            Panel::new("depth", "t (s)", "depth (m)")
                .with(Series::line(
                    "depth (truth)",
                    "black",
                    self.series(|s| s.truth[2]),
                ))
                .with(Series::dashed(
                    "reference",
                    "#c0392b",
                    self.series(|s| s.depth_ref),
                ))
                .with(Series::line(
                    "estimate",
                    "#1e8449",
                    self.series(|s| s.nav[2]),
                ))
                .y_down(),
            Panel::new("pitch and roll", "t (s)", "angle (°)")
                .with(Series::line("θ", "black", self.series(|s| deg(s.euler[1]))))
                .with(Series::line(
                    "φ",
                    "#888888",
                    self.series(|s| deg(s.euler[0])),
                )),
            Panel::new("mass position", "t (s)", "x_m (m, + forward)")
                .with(Series::line("x_m", "black", self.series(|s| s.mass)))
                .with(Series::dashed(
                    "target",
                    "#c0392b",
                    self.series(|s| s.mass_target),
                )),
            Panel::new("surge speed and thrust", "t (s)", "u (m/s), X_prop/10 (N)")
                .with(Series::line("u", "black", self.series(|s| s.u)))
                .with(Series::dashed(
                    "u reference",
                    "#c0392b",
                    self.series(|s| s.speed_ref),
                ))
                .with(Series::line(
                    "thrust / 10",
                    "#2471a3",
                    self.series(|s| s.thrust / 10.0),
                )),
        ]
    }

    /// The track from above, with the mission's waypoints and the obstacles.
    fn track_panel(&self, title: &str, env: &Environment, waypoints: &[[f64; 2]]) -> Panel {
        let mut p = Panel::new(title, "east (m)", "north (m)")
            .with(Series::line(
                "truth",
                "black",
                self.samples
                    .iter()
                    .map(|s| [s.truth[1], s.truth[0]])
                    .collect(),
            ))
            .with(Series::dashed(
                "estimate",
                "#1e8449",
                self.samples.iter().map(|s| [s.nav[1], s.nav[0]]).collect(),
            ))
            .with(Series::markers(
                "waypoints",
                "#c0392b",
                waypoints.iter().map(|w| [w[1], w[0]]).collect(),
            ))
            .equal()
            .height(640.0);
        for o in &env.obstacles {
            p = p.outline(footprint(o));
        }
        p
    }
}

/// An obstacle's outline seen from above, (east, north).
fn footprint(o: &Obstacle) -> Vec<[f64; 2]> {
    match o {
        Obstacle::Box { min_ned, max_ned } => vec![
            [min_ned[1], min_ned[0]],
            [max_ned[1], min_ned[0]],
            [max_ned[1], max_ned[0]],
            [min_ned[1], max_ned[0]],
        ],
        Obstacle::Cylinder {
            centre_north_m,
            centre_east_m,
            radius_m,
            ..
        } => (0..24)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 24.0;
                [
                    centre_east_m + radius_m * a.sin(),
                    centre_north_m + radius_m * a.cos(),
                ]
            })
            .collect(),
    }
}

/// A square obstacle of `side_m` centred at (north, east), from the surface to 100 m.
fn pillar(north_m: f64, east_m: f64, side_m: f64) -> Obstacle {
    let h = side_m / 2.0;
    Obstacle::Box {
        min_ned: [north_m - h, east_m - h, 0.0],
        max_ned: [north_m + h, east_m + h, 100.0],
    }
}

/// The setup every closed-loop scenario here starts from ([`StackSetup::scenario`]).
fn setup(options: &Options, environment: Environment, initial: PlantState) -> StackSetup {
    StackSetup::scenario(options, environment, initial)
}

/// Flies `stack` for up to `duration_s` with the command `program(t)`; stops early when
/// `stop(stack)` says so. Records at 10 Hz.
fn fly(
    stack: &mut Stack,
    duration_s: f64,
    mut program: impl FnMut(f64, &Stack) -> Command,
    stop: impl Fn(&Stack) -> bool,
) -> Flight {
    let mut flight = Flight::new();
    let steps = (duration_s * 1000.0).round() as u64;
    let mut command = program(0.0, stack);
    for k in 0..steps {
        if k % 10 == 0 {
            command = program(stack.time_s(), stack);
        }
        stack.step(&command);
        if k % 10 == 9 {
            flight.observe(stack, k % 100 == 99);
            if stop(stack) {
                break;
            }
        }
    }
    flight
}

fn hold(heading_deg: f64, depth_m: f64, speed_mps: f64) -> Command {
    Command {
        mode: ControlMode::HeadingHold,
        heading_rad: Some(heading_deg * DEG),
        depth_m: Some(depth_m),
        speed_mps,
        ..Command::default()
    }
}

fn mission_command() -> Command {
    Command {
        mode: ControlMode::Mission,
        ..Command::default()
    }
}

fn waypoint(north_m: f64, east_m: f64, depth_m: f64, speed_mps: f64, rho0_m: f64) -> Waypoint {
    Waypoint::at_depth(north_m, east_m, depth_m, speed_mps, rho0_m)
}

fn settings(options: &Options, env: &Environment, extra: serde_json::Value) -> serde_json::Value {
    let c = &options.configs;
    json!({
        "configs": c.sources,
        "gains": format!("{:?}", c.control.autopilot.gains),
        "mass_servo": format!("{:?}", c.servo.controller),
        "obstacles": env.obstacles.len(),
        "scenario": extra,
    })
}

/// Overshoot of a heading step from `from_deg` to `to_deg` over `samples` (°, ≥ 0).
fn heading_overshoot_deg(samples: &[Sample], t0: f64, t1: f64, from_deg: f64, to_deg: f64) -> f64 {
    let dir = (to_deg - from_deg).signum();
    samples
        .iter()
        .filter(|s| s.t >= t0 && s.t < t1)
        .map(|s| dir * angle_diff(s.euler[2], to_deg * DEG) / DEG)
        .fold(0.0, f64::max)
}

/// `heading-step` (section 6.2, Fig. 6.2-6.4): under way at 1.5 m/s, roll −5° at the start,
/// depth held at 2 m (the plant's surface model has no roll stiffness from the waterplane; the
/// dissertation's simulation is submerged); heading 100° for 5 s, 125° for 20 s, 100° for
/// 20 s.
pub fn heading_step(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let env = Environment::flat(50.0);
    let initial = under_way(&c.vehicle, [0.0, 0.0, 2.0], 100.0 * DEG, -5.0 * DEG, 1.5);
    let mut stack = Stack::new(setup(options, env.clone(), initial))?;
    let flight = fly(
        &mut stack,
        45.0,
        |t, _| {
            let psi = if (5.0..25.0).contains(&t) {
                125.0
            } else {
                100.0
            };
            hold(psi, 2.0, 1.5)
        },
        |_| false,
    );
    let s = &flight.samples;
    let up = heading_overshoot_deg(s, 5.0, 25.0, 100.0, 125.0);
    let down = heading_overshoot_deg(s, 25.0, 45.0, 125.0, 100.0);
    let settle = |t0: f64, t1: f64, to: f64| {
        // Time after the step until the heading stays within 1° of the target.
        let mut last_out = t0;
        for x in s.iter().filter(|x| x.t >= t0 && x.t < t1) {
            if angle_diff(x.euler[2], to * DEG).abs() > DEG {
                last_out = x.t;
            }
        }
        last_out - t0
    };
    let final_err = s
        .iter()
        .filter(|x| x.t >= 40.0)
        .map(|x| angle_diff(x.euler[2], 100.0 * DEG).abs() / DEG)
        .fold(0.0, f64::max);
    let mut r = Report::new(
        "heading-step",
        options,
        "1.5 m/s at 2 m, roll −5° at the start: 100° for 5 s, 125° for 20 s, 100° for 20 s",
    );
    r.number("overshoot_deg", up.max(down));
    r.number("overshoot_up_deg", up);
    r.number("overshoot_down_deg", down);
    r.number("settling_1deg_up_s", settle(5.0, 25.0, 125.0));
    r.number("settling_1deg_down_s", settle(25.0, 45.0, 100.0));
    r.number("final_heading_err_deg", final_err);
    flight.report_common(&mut r);
    r.check("overshoot_deg", "<=", 2.0, Some("within 5° (sea trial)"));
    r.check("max_rudder_deg", "<=", 30.0, Some("within ±30°"));
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(options, &env, json!({"speed_mps": 1.5, "depth_m": 2.0}));
    flight.publish(
        &mut r,
        "heading-step",
        &flight.time_panels("heading-step"),
        230.0,
    );
    Ok(r)
}

/// `waypoint-square` (section 6.2, Fig. 6.5-6.6): (0,0), (0,12), (12,12), (12,0) with ρ0 = 1 m
/// at 1.5 m/s, 1 m deep (missions/waypoint-square.toml's depth: the mast stays wet). The
/// vehicle starts 6 m south of (0,0), heading north, so it reaches the first waypoint along its
/// track (a waypoint inside the turning circle cannot be captured with ρ0 = 1 m).
pub fn waypoint_square(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let env = Environment::flat(50.0);
    let initial = under_way(&c.vehicle, [-6.0, 0.0, 1.0], 0.0, 0.0, 1.5);
    let corners = [[0.0, 0.0], [0.0, 12.0], [12.0, 12.0], [12.0, 0.0]];
    let wps: Vec<Waypoint> = corners
        .iter()
        .map(|w| waypoint(w[0], w[1], 1.0, 1.5, 1.0))
        .collect();
    let mission = Mission::new(&wps).map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut stack = Stack::new(setup(options, env.clone(), initial))?;
    stack.autopilot_mut().set_mission(mission);
    let flight = fly(
        &mut stack,
        120.0,
        |_, _| mission_command(),
        |s| s.output().mission_complete,
    );
    let mut r = Report::new(
        "waypoint-square",
        options,
        "LOS square (0,0) (0,12) (12,12) (12,0), ρ0 1 m, 1.5 m/s, 1 m deep, from (−6, 0) heading north",
    );
    flight.report_mission(&mut r);
    flight.report_common(&mut r);
    r.check("waypoints_reached", "==", 4.0, Some("all reached"));
    r.check("waypoints_captured", "==", 4.0, Some("ρ0 = 1 m"));
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(options, &env, json!({"rho0_m": 1.0, "speed_mps": 1.5}));
    let mut panels = vec![flight.track_panel("waypoint-square: track", &env, &corners)];
    panels.extend(flight.time_panels("waypoint-square"));
    flight.publish(&mut r, "waypoint-square", &panels, 230.0);
    Ok(r)
}

/// `depth-step` (section 6.3, Fig. 6.7-6.10): from the surface to 2.5 m at 1.5 m/s, heading
/// held, roll −5° at the start. The settled error is the largest over the last 20 s of 60 s.
pub fn depth_step(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let env = Environment::flat(50.0);
    let z0 = floating_depth_m(&c.vehicle).unwrap_or(0.0);
    let initial = under_way(&c.vehicle, [0.0, 0.0, z0], 0.0, -5.0 * DEG, 1.5);
    let mut stack = Stack::new(setup(options, env.clone(), initial))?;
    let duration = 60.0;
    let flight = fly(&mut stack, duration, |_, _| hold(0.0, 2.5, 1.5), |_| false);
    let s = &flight.samples;
    let err = |x: &Sample| x.truth[2] - 2.5;
    let settled = s
        .iter()
        .filter(|x| x.t >= duration - 20.0)
        .map(|x| err(x).abs())
        .fold(0.0, f64::max);
    let overshoot = s.iter().map(err).fold(0.0, f64::max);
    let mut settling = 0.0;
    for x in s {
        if err(x).abs() > 0.1 {
            settling = x.t;
        }
    }
    let mut r = Report::new(
        "depth-step",
        options,
        "surface → 2.5 m at 1.5 m/s, heading 0°, roll −5° at the start; 60 s",
    );
    r.number("settled_err_m", settled);
    r.number("overshoot_m", overshoot);
    r.number("settling_10cm_s", settling);
    flight.report_common(&mut r);
    r.check("settled_err_m", "<=", 0.1, Some("max error 0.3 m"));
    r.check("max_abs_mass_m", "<=", 0.1, Some("mass within ±0.1 m"));
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(options, &env, json!({"speed_mps": 1.5, "depth_ref_m": 2.5}));
    flight.publish(
        &mut r,
        "depth-step",
        &flight.time_panels("depth-step"),
        230.0,
    );
    Ok(r)
}

/// `heading-depth` (section 6.4, Fig. 6.11-6.13): heading 100° for 25 s, 125° for 20 s, 100°
/// for 45 s (90 s); depth (not printed in the dissertation; chosen so each plane steps while the
/// other holds): 2 m, 4 m from 10 s, 3 m from 60 s. Coupling: the largest depth deviation while
/// the heading steps and the depth is held (25-60 s), and the largest heading deviation while the
/// depth steps and the heading is held (10-25 s and 60-90 s).
pub fn heading_depth(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let env = Environment::flat(50.0);
    let initial = under_way(&c.vehicle, [0.0, 0.0, 2.0], 100.0 * DEG, -5.0 * DEG, 1.5);
    let mut stack = Stack::new(setup(options, env.clone(), initial))?;
    let psi = |t: f64| {
        if (25.0..45.0).contains(&t) {
            125.0
        } else {
            100.0
        }
    };
    let depth = |t: f64| {
        if t < 10.0 {
            2.0
        } else if t < 60.0 {
            4.0
        } else {
            3.0
        }
    };
    let flight = fly(
        &mut stack,
        90.0,
        |t, _| hold(psi(t), depth(t), 1.5),
        |_| false,
    );
    let s = &flight.samples;
    let up = heading_overshoot_deg(s, 25.0, 45.0, 100.0, 125.0);
    let down = heading_overshoot_deg(s, 45.0, 90.0, 125.0, 100.0);
    let depth_dev_in_turns = s
        .iter()
        .filter(|x| x.t >= 25.0 && x.t < 60.0)
        .map(|x| (x.truth[2] - 4.0).abs())
        .fold(0.0, f64::max);
    let heading_dev_in_dives = s
        .iter()
        .filter(|x| (x.t >= 10.0 && x.t < 25.0) || x.t >= 65.0)
        .map(|x| angle_diff(x.euler[2], psi(x.t) * DEG).abs() / DEG)
        .fold(0.0, f64::max);
    let settled_depth = s
        .iter()
        .filter(|x| (x.t >= 40.0 && x.t < 60.0) || x.t >= 80.0)
        .map(|x| (x.truth[2] - depth(x.t)).abs())
        .fold(0.0, f64::max);
    let mut r = Report::new(
        "heading-depth",
        options,
        "heading 100°/125°/100° (25 s, 20 s, 45 s) with depth 2 m → 4 m (10 s) → 3 m (60 s), 1.5 m/s",
    );
    r.number("overshoot_deg", up.max(down));
    r.number("settled_err_m", settled_depth);
    r.number("depth_dev_during_turns_m", depth_dev_in_turns);
    r.number("heading_dev_during_depth_changes_deg", heading_dev_in_dives);
    flight.report_common(&mut r);
    r.check("overshoot_deg", "<=", 2.0, None);
    r.check("settled_err_m", "<=", 0.1, None);
    r.check("max_abs_mass_m", "<=", 0.1, None);
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(options, &env, json!({"speed_mps": 1.5}));
    flight.publish(
        &mut r,
        "heading-depth",
        &flight.time_panels("heading-depth"),
        230.0,
    );
    Ok(r)
}

/// A horizontal obstacle run: the mission from `start`, with horizontal avoidance on and the
/// vertical avoidance off (section 6.5.1 flies in the horizontal plane), until complete or
/// `limit_s`.
fn horizontal_run(
    options: &Options,
    env: &Environment,
    initial: PlantState,
    waypoints: &[Waypoint],
    limit_s: f64,
) -> Result<(Flight, Stack), ScenarioError> {
    let mut su = setup(options, env.clone(), initial);
    su.autopilot_mut().vertical_avoidance.enabled = false;
    let mission = Mission::new(waypoints).map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut stack = Stack::new(su)?;
    stack.autopilot_mut().set_mission(mission);
    let flight = fly(
        &mut stack,
        limit_s,
        |_, _| mission_command(),
        |s| s.output().mission_complete,
    );
    Ok((flight, stack))
}

/// The square path of section 6.5.1: long legs of 200 m along north, 20 m apart (east −20, 0,
/// 20), from (15, −20); the obstacles of the three cases on the three long legs: case 1 left of
/// the path, case 2 right of it, case 3 either side; 16 m² (4 m × 4 m) and 1 m² pillars whose
/// centres sit 0.3-1.5 m off the track, so each one blocks it.
fn square_path(depth_m: f64, speed: SpeedRef, rho0_m: f64) -> (Vec<Waypoint>, Vec<Obstacle>) {
    let corners = [
        [15.0, -20.0],
        [215.0, -20.0],
        [215.0, 0.0],
        [15.0, 0.0],
        [15.0, 20.0],
        [215.0, 20.0],
        [215.0, 40.0],
    ];
    let wps = corners
        .iter()
        .map(|c| Waypoint {
            north_m: c[0],
            east_m: c[1],
            vertical: VerticalRef::Depth(depth_m),
            speed,
            acceptance_radius_m: rho0_m,
        })
        .collect();
    let obstacles = vec![
        // Case 1, leg north along east −20: left (west) of the path.
        pillar(75.0, -21.5, 4.0),
        pillar(120.0, -20.3, 1.0),
        pillar(165.0, -21.0, 4.0),
        // Case 2, leg south along east 0: right of the path (west, for a southbound vehicle).
        pillar(165.0, -1.5, 4.0),
        pillar(120.0, -0.3, 1.0),
        pillar(75.0, -1.0, 4.0),
        // Case 3, leg north along east 20: either side.
        pillar(75.0, 18.5, 4.0),
        pillar(120.0, 21.5, 4.0),
        pillar(165.0, 19.7, 1.0),
    ];
    (wps, obstacles)
}

fn obstacle_checks(r: &mut Report) {
    r.check("collisions", "==", 0.0, Some("all obstacles avoided"));
    r.check("min_clearance_m", ">=", 2.0, None);
    r.check("nan_count", "==", 0.0, None);
}

/// `oa-square` (section 6.5.1, Fig. 6.14-6.16): the square path at 1.5 m/s with ρ = 6 m,
/// ρ0 = 2 m, 2 m deep, from (5, −30) heading 0.
pub fn oa_square(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let (wps, obstacles) = square_path(2.0, SpeedRef::Fixed(1.5), 2.0);
    let env = Environment {
        obstacles,
        ..Environment::flat(30.0)
    };
    let initial = under_way(&c.vehicle, [5.0, -30.0, 2.0], 0.0, 0.0, 1.5);
    let limit = options.scaled(800.0, 120.0);
    let (flight, _) = horizontal_run(options, &env, initial, &wps, limit)?;
    let mut r = Report::new(
        "oa-square",
        options,
        "square path, legs 200 m × 20 m, 1.5 m/s, 2 m deep, ρ 6 m, ρ0 2 m, from (5, −30) heading 0; 9 pillars",
    );
    flight.report_mission(&mut r);
    flight.report_obstacles(&mut r);
    flight.report_common(&mut r);
    obstacle_checks(&mut r);
    r.check("max_rudder_deg", "<", 30.0, Some("rudder < 30°"));
    if options.length >= 1.0 {
        r.check("waypoints_reached", "==", wps.len() as f64, None);
    }
    r.settings = settings(options, &env, json!({"speed_mps": 1.5, "rho0_m": 2.0}));
    let corners: Vec<[f64; 2]> = wps.iter().map(|w| [w.north_m, w.east_m]).collect();
    let mut panels = vec![flight.track_panel("oa-square: track", &env, &corners)];
    panels.extend(flight.time_panels("oa-square"));
    flight.publish(&mut r, "oa-square", &panels, 260.0);
    Ok(r)
}

/// `oa-zigzag` (section 6.5.1, Fig. 6.17-6.19): a zigzag 100 m long and 50 m wide, (0,0),
/// (25,50), (50,0), (75,50), (100,0), from (−50, 5) heading 50°, 1.5 m/s, 2 m deep; 16 m²
/// pillars: case 1 one left of the second leg, case 2 two right of the fourth.
pub fn oa_zigzag(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let corners = [
        [0.0, 0.0],
        [25.0, 50.0],
        [50.0, 0.0],
        [75.0, 50.0],
        [100.0, 0.0],
    ];
    let wps: Vec<Waypoint> = corners
        .iter()
        .map(|w| waypoint(w[0], w[1], 2.0, 1.5, 2.0))
        .collect();
    // A point `f` of the way along leg a→b, `off` m to its left (negative) or right.
    let along = |a: [f64; 2], b: [f64; 2], f: f64, off: f64| {
        let (dn, de) = (b[0] - a[0], b[1] - a[1]);
        let l = dn.hypot(de);
        let (rn, re) = (-de / l, dn / l); // right of the track
        [a[0] + f * dn + off * rn, a[1] + f * de + off * re]
    };
    let p1 = along(corners[0], corners[1], 0.5, -1.0);
    let p2 = along(corners[2], corners[3], 0.35, 1.0);
    let p3 = along(corners[2], corners[3], 0.75, 1.0);
    let env = Environment {
        obstacles: vec![
            pillar(p1[0], p1[1], 4.0),
            pillar(p2[0], p2[1], 4.0),
            pillar(p3[0], p3[1], 4.0),
        ],
        ..Environment::flat(30.0)
    };
    let initial = under_way(&c.vehicle, [-50.0, 5.0, 2.0], 50.0 * DEG, 0.0, 1.5);
    let (flight, _) = horizontal_run(options, &env, initial, &wps, 400.0)?;
    let mut r = Report::new(
        "oa-zigzag",
        options,
        "zigzag (0,0) (25,50) (50,0) (75,50) (100,0), 1.5 m/s, 2 m deep, from (−50, 5) at 50°; 16 m² pillars",
    );
    flight.report_mission(&mut r);
    flight.report_obstacles(&mut r);
    flight.report_common(&mut r);
    obstacle_checks(&mut r);
    r.check("waypoints_reached", "==", wps.len() as f64, None);
    r.settings = settings(options, &env, json!({"speed_mps": 1.5, "rho0_m": 2.0}));
    let mut panels = vec![flight.track_panel("oa-zigzag: track", &env, &corners)];
    panels.extend(flight.time_panels("oa-zigzag"));
    flight.publish(&mut r, "oa-zigzag", &panels, 260.0);
    Ok(r)
}

/// `oa-timed` (section 6.5.2, Fig. 6.20-6.23): A (0, −20) → B … G, legs of 15 s (15 m east) and
/// 200 s (200 m north or south), speed from Eq. 61-62, from rest-free 1.03 m/s at A heading 0 with
/// the thrust at 0; the obstacles of the three cases on the three long legs. Total 645 s.
pub fn oa_timed(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let points = [
        ([0.0, -5.0], 15.0),
        ([200.0, -5.0], 200.0),
        ([200.0, 10.0], 15.0),
        ([0.0, 10.0], 200.0),
        ([0.0, 25.0], 15.0),
        ([200.0, 25.0], 200.0),
    ];
    let wps: Vec<Waypoint> = points
        .iter()
        .map(|(p, t)| Waypoint {
            north_m: p[0],
            east_m: p[1],
            vertical: VerticalRef::Depth(2.0),
            speed: SpeedRef::Timed(*t),
            acceptance_radius_m: 1.0,
        })
        .collect();
    let env = Environment {
        obstacles: vec![
            pillar(60.0, -6.5, 4.0),
            pillar(100.0, -5.3, 1.0),
            pillar(140.0, -6.0, 4.0),
            pillar(140.0, 11.5, 4.0),
            pillar(100.0, 10.3, 1.0),
            pillar(60.0, 11.0, 4.0),
            pillar(60.0, 23.5, 4.0),
            pillar(100.0, 26.5, 4.0),
            pillar(140.0, 24.7, 1.0),
        ],
        ..Environment::flat(30.0)
    };
    let mut initial = under_way(&c.vehicle, [0.0, -20.0, 2.0], 0.0, 0.0, 1.03);
    initial.thrust_n = 0.0;
    let limit = options.scaled(900.0, 120.0);
    let (flight, _) = horizontal_run(options, &env, initial, &wps, limit)?;
    let mut r = Report::new(
        "oa-timed",
        options,
        "timed square A(0,−20)…G, legs 15 s / 200 s (645 s), Eq. 61-62 speed, 2 m deep; 9 pillars",
    );
    flight.report_mission(&mut r);
    flight.report_obstacles(&mut r);
    flight.report_common(&mut r);
    let total = r.value("total_time_s").unwrap_or(f64::NAN);
    r.number("total_time_err_pct", 100.0 * (total - 645.0) / 645.0);
    let mean_speed =
        flight.samples.iter().map(|s| s.u).sum::<f64>() / flight.samples.len().max(1) as f64;
    r.number("mean_speed_mps", mean_speed);
    obstacle_checks(&mut r);
    if options.length >= 1.0 {
        r.number(
            "abs_time_err_pct",
            r.value("total_time_err_pct").unwrap_or(f64::NAN).abs(),
        );
        r.check("abs_time_err_pct", "<=", 2.0, Some("645 s met"));
    }
    r.settings = settings(
        options,
        &env,
        json!({"segment_times_s": [15, 200, 15, 200, 15, 200]}),
    );
    let corners: Vec<[f64; 2]> = std::iter::once([0.0, -20.0])
        .chain(points.iter().map(|(p, _)| *p))
        .collect();
    let mut panels = vec![flight.track_panel("oa-timed: track", &env, &corners)];
    panels.extend(flight.time_panels("oa-timed"));
    flight.publish(&mut r, "oa-timed", &panels, 260.0);
    Ok(r)
}

/// One vertical run: straight north at 1.5 m/s holding 3 m altitude, from 17 m depth over a
/// 20 m bottom, vertical avoidance on, horizontal avoidance off (section 6.5.3 is the vertical
/// plane).
fn vertical_run(
    options: &Options,
    env: &Environment,
    length_m: f64,
) -> Result<Flight, ScenarioError> {
    let c = &options.configs;
    let initial = under_way(&c.vehicle, [0.0, 0.0, 17.0], 0.0, 0.0, 1.5);
    let mut su = setup(options, env.clone(), initial);
    su.autopilot_mut().horizontal_avoidance.enabled = false;
    let wp = Waypoint {
        north_m: length_m,
        east_m: 0.0,
        vertical: VerticalRef::Altitude(3.0),
        speed: SpeedRef::Fixed(1.5),
        acceptance_radius_m: 3.0,
    };
    let mission = Mission::new(&[wp]).map_err(|e| ScenarioError::Setup(e.to_string()))?;
    let mut stack = Stack::new(su)?;
    stack.autopilot_mut().set_mission(mission);
    // The vertical avoidance slows the vehicle to 0.3-0.5 m/s over each obstacle
    // (`climb_rate_mps`), so the time allowed is that of the whole run at 0.5 m/s.
    Ok(fly(
        &mut stack,
        length_m / 0.5 + 60.0,
        |_, _| mission_command(),
        |s| s.output().mission_complete,
    ))
}

/// The side view: depth against north, the seafloor and the obstacles' sections at east 0.
fn side_panel(title: &str, flight: &Flight, env: &Environment, length_m: f64) -> Panel {
    let mut p = Panel::new(title, "north (m)", "depth (m)")
        .with(Series::line(
            "truth",
            "black",
            flight
                .samples
                .iter()
                .map(|s| [s.truth[0], s.truth[2]])
                .collect(),
        ))
        .with(Series::dashed(
            "depth reference",
            "#c0392b",
            flight
                .samples
                .iter()
                .map(|s| [s.truth[0], s.depth_ref])
                .collect(),
        ))
        .y_down();
    let mut floor: Vec<[f64; 2]> = (0..=200)
        .map(|k| {
            let n = length_m * f64::from(k) / 200.0;
            [n, env.seafloor_depth_m(n, 0.0)]
        })
        .collect();
    let bottom = floor.iter().map(|q| q[1]).fold(0.0, f64::max) + 2.0;
    floor.push([length_m, bottom]);
    floor.push([0.0, bottom]);
    p = p.outline(floor);
    for o in &env.obstacles {
        if let Obstacle::Box { min_ned, max_ned } = o {
            p = p.outline(vec![
                [min_ned[0], min_ned[2]],
                [max_ned[0], min_ned[2]],
                [max_ned[0], max_ned[2]],
                [min_ned[0], max_ned[2]],
            ]);
        }
    }
    p
}

fn vertical(
    options: &Options,
    name: &str,
    description: &str,
    cases: [(&str, Environment); 2],
    length_m: f64,
) -> Result<Report, ScenarioError> {
    let mut r = Report::new(name, options, description);
    let mut panels = Vec::new();
    let (mut collisions, mut min_alt, mut min_clear, mut nan) =
        (0.0, f64::INFINITY, f64::INFINITY, 0.0);
    let mut last: Option<Flight> = None;
    for (case, env) in &cases {
        let flight = vertical_run(options, env, length_m)?;
        r.number(&format!("{case}_collisions"), f64::from(flight.collisions));
        r.number(&format!("{case}_min_altitude_m"), flight.min_altitude_m);
        r.number(&format!("{case}_min_clearance_m"), flight.min_clearance_m);
        r.number(&format!("{case}_max_pitch_deg"), flight.max_pitch_deg);
        r.number(&format!("{case}_max_abs_mass_m"), flight.max_abs_mass_m);
        r.figure(&format!("{case}_complete"), flight.completed_at_s.is_some());
        if let Some(t) = flight.completed_at_s {
            r.number(&format!("{case}_time_s"), t);
        }
        collisions += f64::from(flight.collisions);
        min_alt = min_alt.min(flight.min_altitude_m);
        min_clear = min_clear.min(flight.min_clearance_m);
        nan += flight.nan_count as f64;
        panels.push(side_panel(
            &format!("{name}: {case}"),
            &flight,
            env,
            length_m,
        ));
        r.traces.push((format!("{name}-{case}"), flight.csv()));
        last = Some(flight);
    }
    r.number("collisions", collisions);
    r.number("min_altitude_m", min_alt);
    r.number("min_clearance_m", min_clear);
    r.number("nan_count", nan);
    r.check("collisions", "==", 0.0, Some("all cleared"));
    r.check("min_altitude_m", ">=", 1.0, None);
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(
        options,
        &cases[1].1,
        json!({"start_depth_m": 17.0, "altitude_m": 3.0}),
    );
    if let Some(f) = last {
        panels.extend(f.time_panels(name).into_iter().skip(2).take(3));
    }
    r.plots.push((name.to_owned(), svg(&panels, 260.0)));
    Ok(r)
}

/// A block on a 20 m bottom, `north_m` to `north_m + length_m`, 20 m wide, `height_m` tall.
fn block(north_m: f64, length_m: f64, height_m: f64) -> Obstacle {
    Obstacle::Box {
        min_ned: [north_m, -10.0, 20.0 - height_m],
        max_ned: [north_m + length_m, 10.0, 20.0],
    }
}

/// `oa-vertical-a` (section 6.5.3, Fig. 6.24-6.25): obstacle A is a block on the bottom (the
/// dissertation does not print its size: here 10 m long, 20 m wide, 6 m tall, its front face
/// 60 m ahead); multiple: three such blocks of 6 m, 4 m and 7 m.
pub fn oa_vertical_a(options: &Options) -> Result<Report, ScenarioError> {
    let length = options.scaled(260.0, 110.0);
    let single = Environment {
        obstacles: vec![block(60.0, 10.0, 6.0)],
        ..Environment::flat(20.0)
    };
    let multiple = Environment {
        obstacles: vec![
            block(60.0, 10.0, 6.0),
            block(120.0, 15.0, 4.0),
            block(180.0, 8.0, 7.0),
        ],
        ..Environment::flat(20.0)
    };
    vertical(
        options,
        "oa-vertical-a",
        "north at 1.5 m/s, 3 m altitude from 17 m depth over a 20 m bottom; blocks (A), single and multiple",
        [("single", single), ("multiple", multiple)],
        length,
    )
}

/// `oa-vertical-b` (section 6.5.3, Fig. 6.26-6.27): obstacle B is a change of the seafloor, a
/// ridge with 1:2 slopes (here 7 m high, 20 m across the top, its foot 60 m ahead); multiple:
/// three ridges of 7 m, 5 m and 8 m.
pub fn oa_vertical_b(options: &Options) -> Result<Report, ScenarioError> {
    let length = options.scaled(260.0, 110.0);
    let ridge = |foot: f64, height: f64, top: f64| {
        let run = 2.0 * height;
        vec![
            [foot, 20.0],
            [foot + run, 20.0 - height],
            [foot + run + top, 20.0 - height],
            [foot + 2.0 * run + top, 20.0],
        ]
    };
    let profile = |ridges: Vec<Vec<[f64; 2]>>| {
        let mut points = vec![[-100.0, 20.0]];
        for r in ridges {
            points.extend(r);
        }
        points.push([1000.0, 20.0]);
        Environment {
            seafloor: Seafloor::Profile {
                azimuth_rad: 0.0,
                points,
            },
            obstacles: Vec::new(),
            current_ned_mps: [0.0; 3],
        }
    };
    let single = profile(vec![ridge(60.0, 7.0, 20.0)]);
    let multiple = profile(vec![
        ridge(60.0, 7.0, 20.0),
        ridge(125.0, 5.0, 10.0),
        ridge(180.0, 8.0, 15.0),
    ]);
    vertical(
        options,
        "oa-vertical-b",
        "north at 1.5 m/s, 3 m altitude from 17 m depth over a 20 m bottom; seafloor ridges (B), single and multiple",
        [("single", single), ("multiple", multiple)],
        length,
    )
}

/// `default-mission`: `missions/default.toml` in `configs/simulator.toml`'s world, with the
/// stack's configs, as `auv run` flies it: the vehicle floats at rest, the filter aligns (10 s)
/// and gets its GPS fixes, the mission starts once the filter navigates (when `auv run` finds
/// every service ready), and ends at completion or the mission's time limit.
/// The default mission with the IMU silent for 2.5 s mid-mission (`auv chaos`'s IMU corruption
/// as seed 7009 met it): control, without navigation, surfaces and pitches up while the filter
/// coasts; when the IMU is back the filter must find its attitude again and control resume the
/// mission at its depth, not fly it on a runaway velocity estimate.
pub fn imu_outage(options: &Options) -> Result<Report, ScenarioError> {
    const OUTAGE_START_S: f64 = 60.0;
    const OUTAGE_S: f64 = 2.5;
    let outage_end_s = OUTAGE_START_S + OUTAGE_S;
    let c = &options.configs;
    let mut su = default_mission_setup(options);
    su.imu_outages_s = vec![(OUTAGE_START_S, outage_end_s)];
    let env = su.environment.clone();
    let mission_file = &c.default_mission;
    let mission_depth_m = mission_file
        .waypoints
        .iter()
        .filter_map(|w| w.depth_m)
        .fold(0.0, f64::max);
    let mut stack = Stack::new(su)?;
    stack
        .autopilot_mut()
        .set_mission(super::configs::mission_from_file(mission_file)?);
    let limit = options.scaled(mission_file.time_limit_s, 90.0);
    let started = std::cell::Cell::new(None::<f64>);
    let mut depth_max_after_m = 0.0f64;
    let mut pitch_err_at_outage_end_deg = 0.0f64;
    let mut tilt_err_max_valid_deg = 0.0f64;
    let mut velocity_err_max_valid_mps = 0.0f64;
    let mut invalid_after_s = 0.0f64;
    let mut pitch_max_deg = 0.0f64;
    let flight = fly(
        &mut stack,
        limit + 60.0,
        |t, s| {
            if started.get().is_none() && s.filter_ready() {
                started.set(Some(t));
            }
            if t >= OUTAGE_START_S {
                let truth = s.truth();
                let nav = s.nav_output();
                depth_max_after_m = depth_max_after_m.max(truth.position_ned_m[2]);
                pitch_max_deg = pitch_max_deg.max(truth.euler_rad[1].abs() / DEG);
                if t >= outage_end_s {
                    if t < outage_end_s + 0.1 {
                        let pitch_err_deg = (nav.euler_rad[1] - truth.euler_rad[1]).abs() / DEG;
                        pitch_err_at_outage_end_deg =
                            pitch_err_at_outage_end_deg.max(pitch_err_deg);
                    }
                    if nav.mode == NavMode::Invalid {
                        invalid_after_s += 0.01;
                    } else {
                        let tilt_err_deg = (0..2)
                            .map(|i| wrap_pi(nav.euler_rad[i] - truth.euler_rad[i]).abs() / DEG)
                            .fold(0.0, f64::max);
                        tilt_err_max_valid_deg = tilt_err_max_valid_deg.max(tilt_err_deg);
                        let dv = (0..3)
                            .map(|i| (nav.velocity_ned_mps[i] - truth.velocity_ned_mps[i]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        velocity_err_max_valid_mps = velocity_err_max_valid_mps.max(dv);
                    }
                }
            }
            match started.get() {
                Some(_) => mission_command(),
                None => Command::default(),
            }
        },
        |s| s.output().mission_complete || started.get().is_some_and(|t0| s.time_s() - t0 > limit),
    );
    let mut r = Report::new(
        "imu-outage",
        options,
        &format!(
            "{} with the IMU silent from {OUTAGE_START_S} s for {OUTAGE_S} s",
            mission_file.name
        ),
    );
    flight.report_mission(&mut r);
    flight.report_common(&mut r);
    r.number("mission_depth_m", mission_depth_m);
    r.number("pitch_max_after_outage_deg", pitch_max_deg);
    r.number("pitch_err_at_outage_end_deg", pitch_err_at_outage_end_deg);
    r.number("invalid_after_outage_s", invalid_after_s);
    r.number("tilt_err_max_valid_deg", tilt_err_max_valid_deg);
    r.number("velocity_err_max_valid_mps", velocity_err_max_valid_mps);
    r.number("depth_max_after_outage_m", depth_max_after_m);
    r.number(
        "depth_excess_after_outage_m",
        depth_max_after_m - mission_depth_m,
    );
    r.check(
        "waypoints_reached",
        "==",
        mission_file.waypoints.len() as f64,
        None,
    );
    // Navigation valid again, and never valid with the tilt or velocity off; the mission's
    // depth kept (a surfacing while the filter is invalid is the safe way out).
    r.check("invalid_after_outage_s", "<=", 60.0, None);
    r.check("tilt_err_max_valid_deg", "<=", 2.0, None);
    r.check("velocity_err_max_valid_mps", "<=", 0.5, None);
    r.check("depth_excess_after_outage_m", "<=", 1.0, None);
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(
        options,
        &env,
        json!({"mission": mission_file.name, "outage_start_s": OUTAGE_START_S, "outage_s": OUTAGE_S}),
    );
    mission_plots(&mut r, &flight, "imu-outage", &env, mission_file);
    Ok(r)
}

/// The track (with the mission's waypoints) and time panels of a mission run, and its trace.
fn mission_plots(
    r: &mut Report,
    flight: &Flight,
    name: &str,
    env: &Environment,
    mission_file: &super::configs::MissionFile,
) {
    let corners: Vec<[f64; 2]> = mission_file
        .waypoints
        .iter()
        .map(|w| [w.north_m, w.east_m])
        .collect();
    let mut panels = vec![flight.track_panel(&format!("{name}: track"), env, &corners)];
    panels.extend(flight.time_panels(name));
    flight.publish(r, name, &panels, 260.0);
}

/// The default mission's stack: configs/simulator.toml's world and start, its sensors, the
/// filter aligning at rest as the process does.
fn default_mission_setup(options: &Options) -> StackSetup {
    let c = &options.configs;
    let sim = &c.simulator;
    let env = sim.environment.to_environment();
    let i = &sim.initial;
    let depth = i
        .depth_m
        .unwrap_or_else(|| floating_depth_m(&c.vehicle).unwrap_or(0.0));
    let initial = PlantState::at_rest(
        [i.position_ne_m[0], i.position_ne_m[1], depth],
        [i.roll_deg * DEG, i.pitch_deg * DEG, i.heading_deg * DEG],
    );
    let mut su = setup(options, env, initial);
    su.filter_start = FilterStart::Align;
    su.sensors = SensorSpecs {
        imu: sim.imu.spec.clone(),
        gps: sim.gps.spec.clone(),
        dvl: sim.dvl.spec.clone(),
        depth: sim.depth.spec.clone(),
        sonar: sim.sonar.spec.clone(),
        ..SensorSpecs::default()
    };
    su
}

pub fn default_mission(options: &Options) -> Result<Report, ScenarioError> {
    let c = &options.configs;
    let su = default_mission_setup(options);
    let env = su.environment.clone();
    let mission_file = &c.default_mission;
    let mission = super::configs::mission_from_file(mission_file)?;
    let mut stack = Stack::new(su)?;
    stack.autopilot_mut().set_mission(mission);
    let limit = options.scaled(mission_file.time_limit_s, 60.0);
    let started = std::cell::Cell::new(None::<f64>);
    let flight = fly(
        &mut stack,
        limit + 60.0,
        |t, s| {
            if started.get().is_none() && s.filter_ready() {
                started.set(Some(t));
            }
            match started.get() {
                Some(_) => mission_command(),
                None => Command::default(),
            }
        },
        |s| s.output().mission_complete || started.get().is_some_and(|t0| s.time_s() - t0 > limit),
    );
    let mut r = Report::new(
        "default-mission",
        options,
        &format!(
            "{} ({}) in configs/simulator.toml's world, started when the filter navigates",
            mission_file.name,
            c.sources
                .iter()
                .find(|s| s.ends_with("default.toml"))
                .map_or("built-in copy", String::as_str)
        ),
    );
    flight.report_mission(&mut r);
    flight.report_obstacles(&mut r);
    flight.report_common(&mut r);
    r.number(
        "mission_start_s",
        flight.mission_started_at_s.map_or(f64::NAN, |t| t),
    );
    r.check(
        "waypoints_reached",
        "==",
        mission_file.waypoints.len() as f64,
        None,
    );
    r.check("collisions", "==", 0.0, None);
    r.check("min_clearance_m", ">=", 2.0, None);
    r.check("depth_err_max_m", "<=", 0.3, None);
    // The filter's worst error from its alignment on the surface through the dive and the
    // turns, with room for the spread between seeds (docs/navigation.md).
    r.check("nav_err_max_m", "<=", 2.5, None);
    r.check("nan_count", "==", 0.0, None);
    r.settings = settings(
        options,
        &env,
        json!({"mission": mission_file.name, "time_limit_s": mission_file.time_limit_s}),
    );
    mission_plots(&mut r, &flight, "default-mission", &env, mission_file);
    Ok(r)
}
