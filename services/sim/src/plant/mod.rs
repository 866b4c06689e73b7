//! The vehicle plant: a nonlinear 6-DOF model of this torpedo AUV with its mass shifter, rudder
//! and thruster (the dissertation's chapter 3), its linearised diving and steering models
//! (Eq. 13 and 15), and the environment the sensor models look at. Pure and deterministic: no
//! clock, no randomness, no I/O beyond parsing parameters.
//!
//! # Frames and conventions
//! - NED earth frame; `eta = [x, y, z, φ, θ, ψ]` (Eq. 3): position of the body origin (north,
//!   east, down; m) and ZYX Euler angles (rad). `z` is the depth of the body origin; the sea
//!   surface is `z = 0`. θ > 0 is nose up, φ > 0 is starboard down, ψ clockwise from north;
//!   φ and ψ are kept in [-π, π).
//! - Body frame: x forward, y starboard, z down; origin at the centre of buoyancy (CB), as Eq. 8
//!   assumes.
//! - `nu = [u, v, w, p, q, r]` (Eq. 4): velocity of the body **relative to the water**, and body
//!   rates, in body axes. The hydrodynamics (Eq. 9, Eq. 57's `u`) see this velocity. The water
//!   moves with the constant current `water.current_ned_mps`; over the ground the body moves at
//!   `J1(η2) ν1 + v_current` ([`Plant::velocity_ned_mps`], what GPS and a bottom-locked DVL
//!   see). With a constant current this is exact: the water frame is inertial.
//! - `x_m` (`mass_position_m`): the moving mass along body x from the centre of its stroke,
//!   **positive forward**. Forward moves the CG forward and pitches the nose down (Eq. 12,
//!   `M_xm = -W m_m/m`).
//! - `rudder_rad` (δr): positive gives `Y_uuδr u² δr > 0` (stern pushed to starboard) and
//!   `N_uuδr u² δr < 0` (the yaw moment turns the nose to port).
//! - `thrust_n` (`X_prop`): positive forward, along the body x axis through the CB, with the
//!   roll moment `K_prop = thruster.roll_moment_nm_per_n · X_prop`.
//! - The drop weight ([`DropWeightState`]): attached at the start; [`Plant::release_drop_weight`]
//!   lets it go for good, and from then on mass, weight, CG, inertia and mass matrix are the
//!   vehicle's without it (Eq. 8, 10, 12 with `m - m_d`, see [`VehicleParams::cg_body_m`]).
//!
//! # Stepping
//! [`Plant::step`] saturates the inputs, slews the rudder towards its command at the servo's
//! rate limit (inside the step the rudder follows the exact rate-limited ramp, each RK4 stage
//! seeing the angle at its own time), decides the moving mass's stick/slip/end-stop mode
//! for the step and takes one classic RK4 step of `[η, ν, x_m, ẋ_m, X_prop]`; if the sliding
//! mass reaches an end stop or reverses inside the step, the step is cut there, the mass stopped
//! (dead: its momentum handed to the hull), its mode decided again and the rest integrated.
//! Nothing in a step allocates. See `docs/vehicle-model.md` for the equations.

mod dynamics;
pub mod environment;
mod linear;
mod params;
mod rigid_body;
pub mod surface;

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

pub use environment::{Environment, EnvironmentError, HitKind, Obstacle, Seafloor};
pub use linear::{linearised_diving, linearised_steering};
pub use params::{
    DropWeight, DropWeightState, Hydrodynamics, Integration, MassShifter, PLANT_RATE_HZ,
    ParamsError, RigidBody, Rudder, Surface, Thruster, VehicleParams, Water,
};
pub use surface::{floating_depth_m, submerged_fraction};

use dynamics::{
    Held, I_NU, I_THRUST, I_XM, I_XMD, MassMode, StateVec, coupling, decide_mode, evaluate,
    gravity_dir_body, rotation, solve6,
};

/// The plant's state. `Copy`; see the module documentation for frames and signs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantState {
    /// `[x, y, z, φ, θ, ψ]`: NED position of the CB (m) and Euler angles (rad), Eq. 3.
    pub eta: [f64; 6],
    /// `[u, v, w, p, q, r]`: water-relative velocity (m/s) and rates (rad/s), body axes, Eq. 4.
    pub nu: [f64; 6],
    /// Moving mass position from the centre of its stroke, + forward (m).
    pub mass_position_m: f64,
    /// Moving mass velocity relative to the hull, + forward (m/s).
    pub mass_velocity_mps: f64,
    /// Rudder angle δr (rad).
    pub rudder_rad: f64,
    /// Thrust `X_prop` delivered now (N), lagging its command.
    pub thrust_n: f64,
}

impl PlantState {
    /// At rest relative to the water at `position_ned_m` with attitude `euler_rad`, mass
    /// centred, rudder centred, no thrust.
    pub fn at_rest(position_ned_m: [f64; 3], euler_rad: [f64; 3]) -> Self {
        let [x, y, z] = position_ned_m;
        let [phi, theta, psi] = euler_rad;
        Self {
            eta: [x, y, z, phi, theta, psi],
            ..Self::default()
        }
    }

    /// At rest, level, floating at the surface equilibrium of `params` (see
    /// [`floating_depth_m`]); at depth 0 if the parameters do not float.
    pub fn floating(params: &VehicleParams) -> Self {
        Self::at_rest(
            [0.0, 0.0, floating_depth_m(params).unwrap_or(0.0)],
            [0.0; 3],
        )
    }
}

/// Actuator commands, held over one step. Saturated inside the plant; a non-finite command is
/// taken as 0.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorInputs {
    /// Rudder angle command (rad); clipped to the stop, then slewed at the servo's rate limit.
    pub rudder_cmd_rad: f64,
    /// Thrust command (N); clipped to `[-max_reverse_n, max_forward_n]`, then lagged.
    pub thrust_cmd_n: f64,
    /// Mass-shifter motor force `F_m` of Eq. 1 (N, + forward); clipped to `±max_motor_force_n`.
    pub mass_motor_force_n: f64,
}

/// Derived outputs at the current state, with the inputs of the last step held (what the
/// sensor models need).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// What an ideal accelerometer at the body origin reads: `a − R^T g` with `a = v̇ + ω × v`
    /// the inertial acceleration of the origin in body axes; `(0, 0, −g)` level at rest (m/s²).
    pub specific_force_body_mps2: [f64; 3],
    /// `a = v̇ + ω × v`, the inertial acceleration of the body origin in body axes (m/s²).
    pub acceleration_body_mps2: [f64; 3],
    /// `[p, q, r]` (rad/s).
    pub angular_rate_body_radps: [f64; 3],
    /// `[ṗ, q̇, ṙ]` (rad/s²), for lever-arm corrections of sensors away from the origin.
    pub angular_acceleration_body_radps2: [f64; 3],
    /// `[φ̇, θ̇, ψ̇]` (rad/s), Eq. 7.
    pub euler_rate_radps: [f64; 3],
    /// Velocity over the ground, NED (m/s): `J1 ν1 + current` (GPS, DVL bottom lock).
    pub velocity_ned_mps: [f64; 3],
    /// Velocity through the water, NED (m/s): `J1 ν1`.
    pub water_velocity_ned_mps: [f64; 3],
    /// Velocity over the ground in body axes (m/s): `ν1 + R^T current` (a DVL's bottom track).
    pub ground_velocity_body_mps: [f64; 3],
    /// Velocity through the water in body axes (m/s): `ν1`.
    pub water_velocity_body_mps: [f64; 3],
    /// Depth of the body origin (m), `eta[2]`.
    pub depth_m: f64,
    /// Buoyancy now over the fully submerged buoyancy (1 under water, less at the surface).
    pub submerged_fraction: f64,
    /// NED position of the GPS antenna (m).
    pub gps_antenna_ned_m: [f64; 3],
    /// Whether the GPS antenna is above the surface (its depth < 0).
    pub gps_antenna_out_of_water: bool,
    /// `ẍ_m` relative to the hull (m/s²).
    pub mass_acceleration_mps2: f64,
    /// Whether the moving mass is held to the hull (static friction or an end stop).
    pub mass_locked: bool,
}

/// Mechanical energy, for diagnostics and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// `½ [ν; ẋ_m]ᵀ M [ν; ẋ_m]` with the rigid body, the added mass and the moving mass (J),
    /// relative to the water.
    pub kinetic_j: f64,
    /// Hydrostatic potential `(B − W) z − W (R r_g)_z` (J); exact only while fully submerged.
    pub potential_j: f64,
}

impl Energy {
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.potential_j
    }
}

/// The simulated vehicle.
#[derive(Debug, Clone)]
pub struct Plant {
    params: VehicleParams,
    drop_weight: DropWeightState,
    state: PlantState,
    time_s: f64,
    applied: ActuatorInputs,
    held: Held,
    kinematics: Kinematics,
}

impl Plant {
    /// A plant at `initial_state` and time 0, drop weight attached. The parameters are
    /// validated; the initial state is brought inside the actuator limits (mass inside its
    /// stroke, and not moving into a stop it sits at; rudder inside its stop; thrust inside its
    /// limits).
    pub fn new(params: VehicleParams, initial_state: PlantState) -> Result<Self, ParamsError> {
        params.validate()?;
        let held = Held {
            rudder_start_rad: 0.0,
            rudder_target_rad: 0.0,
            rudder_rate_rad_s: params.rudder.max_rate_rad_s,
            thrust_cmd_n: 0.0,
            motor_force_n: 0.0,
        };
        let mut plant = Self {
            params,
            drop_weight: DropWeightState::Attached,
            state: initial_state,
            time_s: 0.0,
            applied: ActuatorInputs::default(),
            held,
            kinematics: zero_kinematics(),
        };
        plant.set_state(initial_state);
        Ok(plant)
    }

    /// Replaces the state (time and the drop weight's state are kept), bringing it inside the
    /// actuator limits as [`Plant::new`] does; the held inputs become "hold the rudder and thrust
    /// where they are, no motor force" until the next step.
    pub fn set_state(&mut self, state: PlantState) {
        let p = &self.params;
        let mut s = state;
        let stroke = p.mass_shifter.stroke_m;
        if s.mass_position_m >= stroke {
            s.mass_position_m = stroke;
            s.mass_velocity_mps = s.mass_velocity_mps.min(0.0);
        } else if s.mass_position_m <= -stroke {
            s.mass_position_m = -stroke;
            s.mass_velocity_mps = s.mass_velocity_mps.max(0.0);
        }
        let max_d = p.rudder.max_angle_rad;
        s.rudder_rad = s.rudder_rad.clamp(-max_d, max_d);
        s.thrust_n = s
            .thrust_n
            .clamp(-p.thruster.max_reverse_n, p.thruster.max_forward_n);
        self.state = s;
        self.held = Held {
            rudder_start_rad: s.rudder_rad,
            rudder_target_rad: s.rudder_rad,
            rudder_rate_rad_s: p.rudder.max_rate_rad_s,
            thrust_cmd_n: s.thrust_n,
            motor_force_n: 0.0,
        };
        self.applied = ActuatorInputs {
            rudder_cmd_rad: s.rudder_rad,
            thrust_cmd_n: s.thrust_n,
            mass_motor_force_n: 0.0,
        };
        self.refresh_kinematics();
    }

    /// Advances the plant by `dt_s` with `inputs` held over the step (one RK4 step). A
    /// non-positive or non-finite `dt_s` does nothing.
    pub fn step(&mut self, inputs: ActuatorInputs, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let p = &self.params;
        let drop_weight = self.drop_weight;
        let clean = |v: f64| if v.is_finite() { v } else { 0.0 };
        let max_d = p.rudder.max_angle_rad;
        let rudder_cmd = clean(inputs.rudder_cmd_rad).clamp(-max_d, max_d);
        let thrust_cmd =
            clean(inputs.thrust_cmd_n).clamp(-p.thruster.max_reverse_n, p.thruster.max_forward_n);
        let max_f = p.mass_shifter.max_motor_force_n;
        let force = clean(inputs.mass_motor_force_n).clamp(-max_f, max_f);
        // The rudder slews towards the clipped command at the servo's rate: an exact ramp
        // inside the step (each RK4 stage sees the angle at its own time).
        let held = Held {
            rudder_start_rad: self.state.rudder_rad,
            rudder_target_rad: rudder_cmd,
            rudder_rate_rad_s: p.rudder.max_rate_rad_s,
            thrust_cmd_n: thrust_cmd,
            motor_force_n: force,
        };
        let rudder = held.rudder_at(dt_s).clamp(-max_d, max_d);

        let mut x1 = integrate(p, drop_weight, &pack(&self.state), &held, dt_s);
        x1[3] = wrap_pi(x1[3]);
        x1[5] = wrap_pi(x1[5]);

        self.state = unpack(&x1, rudder);
        self.time_s += dt_s;
        // From now on (for the derived outputs) the rudder is where the step left it.
        self.held = Held {
            rudder_start_rad: rudder,
            ..held
        };
        self.applied = ActuatorInputs {
            rudder_cmd_rad: rudder_cmd,
            thrust_cmd_n: thrust_cmd,
            mass_motor_force_n: force,
        };
        self.refresh_kinematics();
    }

    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Simulated time: the sum of the step lengths (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// Whether the drop weight is still on the vehicle.
    pub fn drop_weight(&self) -> DropWeightState {
        self.drop_weight
    }

    /// Lets the drop weight go, for good (again: nothing happens). From the next step on the
    /// plant is the vehicle without it: mass `m - m_d`, weight `(m - m_d) g`, the CG and inertia
    /// less the point mass, the mass matrix rebuilt from them (Eq. 8, 10, 12). The state does not
    /// jump: the weight leaves with the hull's own velocity at its point, so the hull keeps its
    /// `ν`; the kinetic energy the weight carries away leaves with it. The derived outputs are
    /// brought up to date at once.
    pub fn release_drop_weight(&mut self) {
        if self.drop_weight == DropWeightState::Released {
            return;
        }
        self.drop_weight = DropWeightState::Released;
        self.refresh_kinematics();
    }

    /// The commands the last step applied, after saturation (rudder: the clipped command, not
    /// the slewed angle, which is `state().rudder_rad`).
    pub fn applied_inputs(&self) -> &ActuatorInputs {
        &self.applied
    }

    /// Derived outputs at the current state (see [`Kinematics`]).
    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }

    /// See [`Kinematics::specific_force_body_mps2`].
    pub fn specific_force_body_mps2(&self) -> [f64; 3] {
        self.kinematics.specific_force_body_mps2
    }

    /// Velocity over the ground, NED (m/s), current included (GPS, DVL).
    pub fn velocity_ned_mps(&self) -> [f64; 3] {
        self.kinematics.velocity_ned_mps
    }

    /// Velocity through the water, NED (m/s), current excluded.
    pub fn water_velocity_ned_mps(&self) -> [f64; 3] {
        self.kinematics.water_velocity_ned_mps
    }

    /// Velocity over the ground in body axes (m/s).
    pub fn ground_velocity_body_mps(&self) -> [f64; 3] {
        self.kinematics.ground_velocity_body_mps
    }

    /// Depth of the body origin (CB) (m).
    pub fn depth_m(&self) -> f64 {
        self.state.eta[2]
    }

    /// Whether the GPS antenna is above the surface.
    pub fn gps_antenna_out_of_water(&self) -> bool {
        self.kinematics.gps_antenna_out_of_water
    }

    /// Sets the water current (NED, m/s), e.g. from the scenario's [`Environment`]. The down
    /// component must be 0 and all finite.
    pub fn set_current_ned_mps(&mut self, current_ned_mps: [f64; 3]) -> Result<(), ParamsError> {
        let mut p = self.params.clone();
        p.water.current_ned_mps = current_ned_mps;
        p.validate()?;
        self.params = p;
        self.refresh_kinematics();
        Ok(())
    }

    /// Mechanical energy now (see [`Energy`]), of the vehicle as it is (without the drop weight
    /// once released).
    pub fn energy(&self) -> Energy {
        let p = &self.params;
        let drop_weight = self.drop_weight;
        let s = &self.state;
        let nu = Vector6::from(s.nu);
        let m6 = p.mass_matrix(s.mass_position_m, drop_weight);
        let sym = (m6 + m6.transpose()) * 0.5;
        let b = coupling(p, s.mass_position_m);
        let xd = s.mass_velocity_mps;
        let kinetic_j =
            0.5 * nu.dot(&(sym * nu)) + xd * b.dot(&nu) + 0.5 * p.mass_shifter.mass_kg * xd * xd;
        let rot = rotation(s.eta[3], s.eta[4], s.eta[5]);
        let r_g = Vector3::from(p.cg_body_m(s.mass_position_m, drop_weight));
        let w = p.weight_n(drop_weight);
        let potential_j = (p.rigid_body.buoyancy_n - w) * s.eta[2] - w * (rot * r_g).z;
        Energy {
            kinetic_j,
            potential_j,
        }
    }

    fn refresh_kinematics(&mut self) {
        let p = &self.params;
        let s = &self.state;
        let x = pack(s);
        let drop_weight = self.drop_weight;
        let (mode, first) = decide_mode(p, drop_weight, &x, &self.held, 0.0);
        let ev = first.unwrap_or_else(|| evaluate(p, drop_weight, &x, &self.held, 0.0, mode));
        let (phi, theta, psi) = (s.eta[3], s.eta[4], s.eta[5]);
        let rot = rotation(phi, theta, psi);
        let v = Vector3::new(s.nu[0], s.nu[1], s.nu[2]);
        let om = Vector3::new(s.nu[3], s.nu[4], s.nu[5]);
        let a = Vector3::new(ev.nu_dot[0], ev.nu_dot[1], ev.nu_dot[2]) + om.cross(&v);
        let f = a - gravity_dir_body(phi, theta) * p.rigid_body.gravity_mps2;
        let current = Vector3::from(p.water.current_ned_mps);
        let water_ned = rot * v;
        let ground_ned = water_ned + current;
        let ground_body = v + rot.transpose() * current;
        let antenna = Vector3::new(s.eta[0], s.eta[1], s.eta[2])
            + rot * Vector3::from(p.rigid_body.gps_antenna_body_m);
        self.kinematics = Kinematics {
            specific_force_body_mps2: f.into(),
            acceleration_body_mps2: a.into(),
            angular_rate_body_radps: om.into(),
            angular_acceleration_body_radps2: [ev.nu_dot[3], ev.nu_dot[4], ev.nu_dot[5]],
            euler_rate_radps: [ev.deriv[3], ev.deriv[4], ev.deriv[5]],
            velocity_ned_mps: ground_ned.into(),
            water_velocity_ned_mps: water_ned.into(),
            ground_velocity_body_mps: ground_body.into(),
            water_velocity_body_mps: v.into(),
            depth_m: s.eta[2],
            submerged_fraction: ev.submerged_fraction,
            gps_antenna_ned_m: antenna.into(),
            gps_antenna_out_of_water: antenna.z < 0.0,
            mass_acceleration_mps2: ev.deriv[I_XMD],
            mass_locked: mode == MassMode::Locked,
        };
    }
}

/// One classic RK4 step of length `h`, starting `t0` into the plant step, the moving mass in
/// `mode` and the drop weight as `drop_weight` throughout. `first` is the evaluation at the start
/// if already made.
#[allow(clippy::too_many_arguments)]
fn rk4(
    p: &VehicleParams,
    drop_weight: DropWeightState,
    x0: &StateVec,
    held: &Held,
    t0: f64,
    h: f64,
    mode: MassMode,
    first: Option<dynamics::Eval>,
) -> StateVec {
    let half = 0.5 * h;
    let dw = drop_weight;
    let k1 = first
        .unwrap_or_else(|| evaluate(p, dw, x0, held, t0, mode))
        .deriv;
    let k2 = evaluate(p, dw, &(x0 + k1 * half), held, t0 + half, mode).deriv;
    let k3 = evaluate(p, dw, &(x0 + k2 * half), held, t0 + half, mode).deriv;
    let k4 = evaluate(p, dw, &(x0 + k3 * h), held, t0 + h, mode).deriv;
    x0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Most moving-mass events (stop reached, velocity reversed) resolved inside one step.
const MAX_MASS_EVENTS: usize = 4;

/// Integrates one plant step of `dt` from `x0`. The moving mass's mode (locked, sliding) is
/// decided at the start; if, sliding, it reaches an end stop or its velocity passes through
/// zero inside the step, the step is cut at that instant (found by linear interpolation within
/// the step), the mass is stopped there ([`stop_mass`]), its mode decided afresh, and the rest
/// of the step integrated; so stick-slip and impacts land at the right time rather than at the
/// step's end.
fn integrate(
    p: &VehicleParams,
    drop_weight: DropWeightState,
    x0: &StateVec,
    held: &Held,
    dt: f64,
) -> StateVec {
    let stroke = p.mass_shifter.stroke_m;
    let mut x = *x0;
    let mut t = 0.0;
    for event in 0..=MAX_MASS_EVENTS {
        let h = dt - t;
        let (mode, first) = decide_mode(p, drop_weight, &x, held, t);
        let mut x1 = rk4(p, drop_weight, &x, held, t, h, mode, first);
        let MassMode::Sliding { dir } = mode else {
            return x1;
        };
        let (p0, v0, p1, v1) = (x[I_XM], x[I_XMD], x1[I_XM], x1[I_XMD]);
        let mut frac = f64::INFINITY;
        let mut stop_at = None;
        if v1 * dir < 0.0 {
            frac = v0 / (v0 - v1);
        }
        for end in [stroke, -stroke] {
            if (p1 - end) * end.signum() > 0.0 && (p0 - end) * end.signum() < 0.0 {
                let f = (end - p0) / (p1 - p0);
                if f < frac {
                    frac = f;
                    stop_at = Some(end);
                }
            }
        }
        if !frac.is_finite() || frac <= 1e-6 || event == MAX_MASS_EVENTS {
            // No event, or one too close to the start to cut: settle it at the step's end.
            resolve_mass_stops(p, drop_weight, &mut x1, dir);
            return x1;
        }
        let h_event = frac * h;
        let mut xe = rk4(p, drop_weight, &x, held, t, h_event, mode, None);
        if let Some(end) = stop_at {
            xe[I_XM] = end;
        }
        stop_mass(p, drop_weight, &mut xe);
        x = xe;
        t += h_event;
    }
    x
}

/// The moving mass stops dead (inside its stroke): the momentum it had relative to the hull goes
/// to the hull and water, `M Δν = b ẋ_m` (the generalised momentum of the locked system is
/// conserved; the relative kinetic energy is lost in the impact).
fn stop_mass(p: &VehicleParams, drop_weight: DropWeightState, x: &mut StateVec) {
    let stroke = p.mass_shifter.stroke_m;
    let pos = x[I_XM].clamp(-stroke, stroke);
    let vel = x[I_XMD];
    x[I_XM] = pos;
    if vel != 0.0 {
        let dnu = solve6(&p.mass_matrix(pos, drop_weight), &(coupling(p, pos) * vel));
        for i in 0..6 {
            x[I_NU + i] += dnu[i];
        }
        x[I_XMD] = 0.0;
    }
}

/// At the end of a sliding step with no event cut out: a mass past an end stop is put back on
/// it and stopped (no penetration); one whose velocity turned against its direction of motion is
/// stopped (friction reversed it).
fn resolve_mass_stops(p: &VehicleParams, drop_weight: DropWeightState, x: &mut StateVec, dir: f64) {
    let stroke = p.mass_shifter.stroke_m;
    let (pos, vel) = (x[I_XM], x[I_XMD]);
    if vel * dir < 0.0 || (pos >= stroke && vel > 0.0) || (pos <= -stroke && vel < 0.0) {
        stop_mass(p, drop_weight, x);
    } else {
        x[I_XM] = pos.clamp(-stroke, stroke);
    }
}

fn pack(s: &PlantState) -> StateVec {
    let mut x = StateVec::zeros();
    for i in 0..6 {
        x[i] = s.eta[i];
        x[I_NU + i] = s.nu[i];
    }
    x[I_XM] = s.mass_position_m;
    x[I_XMD] = s.mass_velocity_mps;
    x[I_THRUST] = s.thrust_n;
    x
}

fn unpack(x: &StateVec, rudder_rad: f64) -> PlantState {
    let mut s = PlantState {
        mass_position_m: x[I_XM],
        mass_velocity_mps: x[I_XMD],
        rudder_rad,
        thrust_n: x[I_THRUST],
        ..PlantState::default()
    };
    for i in 0..6 {
        s.eta[i] = x[i];
        s.nu[i] = x[I_NU + i];
    }
    s
}

/// Into [-π, π); values already inside are returned untouched (bit for bit).
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (-PI..PI).contains(&a) {
        a
    } else {
        a - TAU * ((a + PI) / TAU).floor()
    }
}

fn zero_kinematics() -> Kinematics {
    Kinematics {
        specific_force_body_mps2: [0.0; 3],
        acceleration_body_mps2: [0.0; 3],
        angular_rate_body_radps: [0.0; 3],
        angular_acceleration_body_radps2: [0.0; 3],
        euler_rate_radps: [0.0; 3],
        velocity_ned_mps: [0.0; 3],
        water_velocity_ned_mps: [0.0; 3],
        ground_velocity_body_mps: [0.0; 3],
        water_velocity_body_mps: [0.0; 3],
        depth_m: 0.0,
        submerged_fraction: 1.0,
        gps_antenna_ned_m: [0.0; 3],
        gps_antenna_out_of_water: false,
        mass_acceleration_mps2: 0.0,
        mass_locked: true,
    }
}
