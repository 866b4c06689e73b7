//! Mass-shifter position servo: the sliding-mode law of Eq. 49 or a PID (what the
//! dissertation's motor board runs, section 2.3), on the simplified dynamics of Eq. 2,
//! `ẍ_m = f + u_m`, `u_m = F_m / m_m`, `f = g sin θ`.
//!
//! Output is the motor force `F_m = m_m u_m` (N) for the plant's motor-force input, limited to
//! ± `force_limit_n`. Targets are clamped to the stroke less `end_stop_margin_m`; at a stroke
//! end the outward force is cut so the servo never drives into the stop.
//!
//! Sign of `f`: Eq. 2 writes `f = g sin θ` because Eq. 1 (Fig. 3.1) measures x_m towards the
//! stern. With `x_m` positive forward and θ positive nose-up (Eq. 12-13, the setpoint contract
//! and the plant, `docs/vehicle-model.md` §2), gravity along the guide is `−g sin θ`: nose up
//! pulls the mass aft. [`GravityTerm`] selects what the compensation assumes; the default is
//! the physical `−g sin θ` for this frame. The PID's integrator removes whatever the
//! compensation misses (and friction); the SMC has only its margin η.

use serde::{Deserialize, Serialize};

/// A servo setting out of its range: the field, relative to the `[servo]` table
/// (`smc.lambda`), and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {why}")]
pub struct InvalidSetting {
    pub field: &'static str,
    pub why: &'static str,
}

/// Which law drives the mass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MassControllerKind {
    /// The motor board's PID (the default of `ipc_types::control::MassController`).
    #[default]
    Pid,
    /// Eq. 49.
    SlidingMode,
}

/// The gravity term `f` along the guide that the servo compensates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GravityTerm {
    /// `f = +g sin θ`, as Eq. 2 prints it (x_m measured towards the stern).
    PlusGSinTheta,
    /// `f = −g sin θ`: x_m forward, θ nose-up (this stack's frame and the plant's).
    #[default]
    MinusGSinTheta,
    /// No compensation.
    Off,
}

/// Eq. 49 parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassSmcConfig {
    /// λ (1/s): 4.3.
    pub lambda: f64,
    /// η_m (m/s²): 0.7.
    pub eta: f64,
    /// φ_m (m/s): 0.1.
    pub phi: f64,
}

impl Default for MassSmcConfig {
    fn default() -> Self {
        Self {
            lambda: 4.3,
            eta: 0.7,
            phi: 0.1,
        }
    }
}

/// PID parameters, in acceleration units (the force is `m_m` times the PID output).
///
/// `u = kp e + ki ∫e dt − kd ẋ − f`, `e = x_f − x`, derivative on the measurement, where `x_f`
/// is the target through a first-order set-point filter with its pole at `ki/kp`, which cancels
/// the PID's zero: the target-to-position response is `ki / (s³ + kd s² + kp s + ki)`. The
/// defaults put the three poles at −15 s⁻¹ (kd = 3a, kp = 3a², ki = a³, a = 15): critically
/// damped, no overshoot, a lag of about 3/a = 0.2 s. (The first tuning, a = 6, lagged 0.5 s:
/// with the plant's unstable pitch/heave mode that lag alone made the depth loop limit-cycle.)
/// The filter starts at the measured position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassPidConfig {
    /// Proportional gain (1/s²): 675.
    pub kp: f64,
    /// Integral gain (1/s³): 3375.
    pub ki: f64,
    /// Derivative gain (1/s): 45.
    pub kd: f64,
    /// |ki ∫e| limit (m/s²): 6 (covers g sin 30° if the gravity term is off or wrong).
    pub integral_limit_mps2: f64,
    /// Conditional integration while the output is saturated: true.
    pub anti_windup: bool,
}

impl Default for MassPidConfig {
    fn default() -> Self {
        Self {
            kp: 675.0,
            ki: 3375.0,
            kd: 45.0,
            integral_limit_mps2: 6.0,
            anti_windup: true,
        }
    }
}

/// Mass-shifter servo configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassShifterConfig {
    pub controller: MassControllerKind,
    pub smc: MassSmcConfig,
    pub pid: MassPidConfig,
    /// m_m (kg): 2.5.
    pub moving_mass_kg: f64,
    /// g (m/s²): 9.81.
    pub gravity_mps2: f64,
    pub gravity_term: GravityTerm,
    /// Half stroke (m): 0.1 (stroke [−0.1, 0.1] m).
    pub stroke_limit_m: f64,
    /// Targets stay this far inside the stroke (m): 0.002.
    pub end_stop_margin_m: f64,
    /// |F_m| limit (N): 50 (not given in the dissertation; the plant's `max_motor_force_n`
    /// estimate).
    pub force_limit_n: f64,
    /// Where the mass goes on a time-out (m): −0.1, fully aft (nose up; the vehicle is buoyant
    /// and climbs). Clamped by the end-stop margin like any target.
    pub safe_position_m: f64,
}

impl Default for MassShifterConfig {
    fn default() -> Self {
        Self {
            controller: MassControllerKind::default(),
            smc: MassSmcConfig::default(),
            pid: MassPidConfig::default(),
            moving_mass_kg: 2.5,
            gravity_mps2: 9.81,
            gravity_term: GravityTerm::default(),
            stroke_limit_m: 0.1,
            end_stop_margin_m: 0.002,
            force_limit_n: 50.0,
            safe_position_m: -0.1,
        }
    }
}

impl MassShifterConfig {
    /// Checks every field, naming the first bad one (relative to this table: `smc.lambda`,
    /// `moving_mass_kg`): finite, of the right sign, and no larger than any real servo, so
    /// that no value of a config file can make the law overflow or drive the mass forward.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        /// `Err` naming `field` unless `lo < v <= hi` (`lo <= v` when `zero_ok`).
        fn check(
            field: &'static str,
            v: f64,
            zero_ok: bool,
            hi: f64,
            why: &'static str,
        ) -> Result<(), InvalidSetting> {
            let low_ok = if zero_ok { v >= 0.0 } else { v > 0.0 };
            if v.is_finite() && low_ok && v <= hi {
                Ok(())
            } else {
                Err(InvalidSetting { field, why })
            }
        }
        const GAIN_MAX: f64 = 1e6;
        check(
            "smc.lambda",
            self.smc.lambda,
            false,
            GAIN_MAX,
            "must be in (0, 1e6]",
        )?;
        check(
            "smc.eta",
            self.smc.eta,
            false,
            GAIN_MAX,
            "must be in (0, 1e6]",
        )?;
        check(
            "smc.phi",
            self.smc.phi,
            false,
            GAIN_MAX,
            "must be in (0, 1e6]",
        )?;
        let p = &self.pid;
        check("pid.kp", p.kp, true, GAIN_MAX, "must be in [0, 1e6]")?;
        check("pid.ki", p.ki, true, GAIN_MAX, "must be in [0, 1e6]")?;
        check("pid.kd", p.kd, true, GAIN_MAX, "must be in [0, 1e6]")?;
        check(
            "pid.integral_limit_mps2",
            p.integral_limit_mps2,
            true,
            GAIN_MAX,
            "must be in [0, 1e6] m/s²",
        )?;
        check(
            "moving_mass_kg",
            self.moving_mass_kg,
            false,
            100.0,
            "must be in (0, 100] kg",
        )?;
        check(
            "gravity_mps2",
            self.gravity_mps2,
            false,
            100.0,
            "must be in (0, 100] m/s²",
        )?;
        check(
            "stroke_limit_m",
            self.stroke_limit_m,
            false,
            10.0,
            "must be in (0, 10] m",
        )?;
        check(
            "force_limit_n",
            self.force_limit_n,
            false,
            1e5,
            "must be in (0, 1e5] N",
        )?;
        if !(self.end_stop_margin_m.is_finite()
            && self.end_stop_margin_m >= 0.0
            && self.end_stop_margin_m < self.stroke_limit_m)
        {
            return Err(InvalidSetting {
                field: "end_stop_margin_m",
                why: "must be in [0, stroke_limit_m)",
            });
        }
        // The safe position is aft of the centre (or at it): moving there must never dive.
        if !(self.safe_position_m.is_finite()
            && self.safe_position_m <= 0.0
            && self.safe_position_m >= -self.stroke_limit_m)
        {
            return Err(InvalidSetting {
                field: "safe_position_m",
                why: "must be in [-stroke_limit_m, 0] (aft of the centre)",
            });
        }
        Ok(())
    }
}

/// One servo output.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MassCommand {
    /// Motor force F_m (N), limited.
    pub force_n: f64,
    /// The target after the stroke clamp (m).
    pub target_m: f64,
    /// The acceleration the law asked for, u_m (m/s²), before the force limit.
    pub accel_cmd_mps2: f64,
    /// The force limit or the end-stop cut acted.
    pub saturated: bool,
    /// The mass is at (or beyond) a stroke end.
    pub at_limit: bool,
}

/// The servo. Holds the PID integrator and set-point filter; the SMC is memoryless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassShifterServo {
    config: MassShifterConfig,
    /// ∫(x_f − x) dt (m s).
    integral: f64,
    /// PID set-point filter state; `None` until the first update after a reset.
    filtered_target: Option<f64>,
}

impl MassShifterServo {
    pub fn new(config: MassShifterConfig) -> Result<Self, InvalidSetting> {
        config.validate()?;
        Ok(Self {
            config,
            integral: 0.0,
            filtered_target: None,
        })
    }

    pub fn config(&self) -> &MassShifterConfig {
        &self.config
    }

    /// Clears the integrator and the set-point filter (after a controller switch or a re-home).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.filtered_target = None;
    }

    /// The PID integrator state ∫e dt (m s).
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// The safe target (mass aft, nose up), inside the end-stop margin.
    pub fn safe_target_m(&self) -> f64 {
        self.clamp_target(self.config.safe_position_m)
    }

    /// True when `target_m` is a position the servo drives to: finite and within the stroke
    /// (±`stroke_limit_m`; inside it, the end-stop margin clamps it).
    pub fn accepts_target(&self, target_m: f64) -> bool {
        target_m.is_finite() && target_m.abs() <= self.config.stroke_limit_m
    }

    /// The target within the end-stop margin; one the servo does not accept (NaN, infinite,
    /// beyond the stroke: a corrupt setpoint) is the safe (aft) position, never the centre.
    fn clamp_target(&self, t: f64) -> f64 {
        let lim = self.config.stroke_limit_m - self.config.end_stop_margin_m;
        let t = if self.accepts_target(t) {
            t
        } else {
            self.config.safe_position_m
        };
        t.clamp(-lim, lim)
    }

    /// Gravity along the guide, `f` of Eq. 2, as configured.
    pub fn gravity_term(&self, pitch_rad: f64) -> f64 {
        let g = self.config.gravity_mps2 * pitch_rad.sin();
        match self.config.gravity_term {
            GravityTerm::PlusGSinTheta => g,
            GravityTerm::MinusGSinTheta => -g,
            GravityTerm::Off => 0.0,
        }
    }

    /// Drives to the safe position (setpoint time-out).
    pub fn update_safe(
        &mut self,
        position_m: f64,
        velocity_mps: f64,
        pitch_rad: f64,
        dt_s: f64,
    ) -> MassCommand {
        let t = self.safe_target_m();
        self.update(t, position_m, velocity_mps, pitch_rad, dt_s)
    }

    /// One servo step towards `target_m` from the measured position and velocity.
    pub fn update(
        &mut self,
        target_m: f64,
        position_m: f64,
        velocity_mps: f64,
        pitch_rad: f64,
        dt_s: f64,
    ) -> MassCommand {
        let c = self.config;
        let target = self.clamp_target(target_m);
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.0
        };
        if !(position_m.is_finite() && velocity_mps.is_finite()) {
            return MassCommand {
                target_m: target,
                saturated: true,
                ..MassCommand::default()
            };
        }
        let f = if pitch_rad.is_finite() {
            self.gravity_term(pitch_rad)
        } else {
            0.0
        };
        let mut err = target - position_m;
        let u = match c.controller {
            MassControllerKind::SlidingMode => {
                // Eq. 49: x̃ = x_m − x_t, S = x̃̇ + λ x̃, u_m = −f − λ x̃̇ − η tanh(S/φ).
                let xe = position_m - target;
                let xe_dot = velocity_mps;
                let s = xe_dot + c.smc.lambda * xe;
                -f - c.smc.lambda * xe_dot - c.smc.eta * (s / c.smc.phi).tanh()
            }
            MassControllerKind::Pid => {
                let p = &c.pid;
                let xf = self.filtered_target.get_or_insert(position_m);
                if p.kp > 0.0 && p.ki > 0.0 {
                    *xf += (target - *xf) * (1.0 - (-(p.ki / p.kp) * dt).exp());
                } else {
                    *xf = target;
                }
                err = *xf - position_m;
                let i_term =
                    (p.ki * self.integral).clamp(-p.integral_limit_mps2, p.integral_limit_mps2);
                p.kp * err + i_term - p.kd * velocity_mps - f
            }
        };
        let stop = c.stroke_limit_m;
        let at_upper = position_m >= stop - 1e-6;
        let at_lower = position_m <= -stop + 1e-6;
        let mut force = c.moving_mass_kg * u;
        let mut saturated = false;
        if force.abs() > c.force_limit_n {
            force = force.signum() * c.force_limit_n;
            saturated = true;
        }
        if (at_upper && force > 0.0) || (at_lower && force < 0.0) {
            force = 0.0;
            saturated = true;
        }
        if !force.is_finite() {
            force = 0.0;
            saturated = true;
        }
        if c.controller == MassControllerKind::Pid && dt > 0.0 && c.pid.ki > 0.0 {
            // Conditional integration (anti-windup): integrate unless the output is saturated
            // and the error would push it further into saturation.
            let pushes_further = c.pid.anti_windup && saturated && err.signum() == u.signum();
            if !pushes_further {
                let lim = c.pid.integral_limit_mps2 / c.pid.ki;
                self.integral = (self.integral + err * dt).clamp(-lim, lim);
            }
        }
        MassCommand {
            force_n: force,
            target_m: target,
            accel_cmd_mps2: u,
            saturated,
            at_limit: at_upper || at_lower,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_dissertations_and_a_controller_is_named() {
        let m = MassShifterConfig::default();
        assert_eq!((m.smc.lambda, m.smc.eta, m.smc.phi), (4.3, 0.7, 0.1));
        assert!(toml::from_str::<MassShifterConfig>("controller = \"sliding_mode\"\n").is_ok());
    }

    /// ẍ = ±g sin θ + (F + F_f)/m_m with hard stops at ±0.1 m. `g_sign` +1 is Eq. 2 as printed,
    /// −1 the physical sign for x_m forward (the plant's). Optional Coulomb and viscous friction.
    struct Plant {
        x: f64,
        v: f64,
        pitch: f64,
        g_sign: f64,
        coulomb_n: f64,
        viscous_n_s_per_m: f64,
    }

    impl Plant {
        fn new(x: f64, pitch: f64, g_sign: f64) -> Self {
            Self {
                x,
                v: 0.0,
                pitch,
                g_sign,
                coulomb_n: 0.0,
                viscous_n_s_per_m: 0.0,
            }
        }

        fn step(&mut self, force: f64, dt: f64) {
            let drive = force + 2.5 * self.g_sign * 9.81 * self.pitch.sin();
            if self.v == 0.0 && drive.abs() <= self.coulomb_n {
                return; // stuck
            }
            let dir = if self.v != 0.0 {
                self.v.signum()
            } else {
                drive.signum()
            };
            let a = (drive - self.coulomb_n * dir - self.viscous_n_s_per_m * self.v) / 2.5;
            let v_new = self.v + a * dt;
            // Friction does not reverse the motion within a step.
            self.v = if self.coulomb_n > 0.0 && v_new * dir < 0.0 {
                0.0
            } else {
                v_new
            };
            self.x += self.v * dt;
            if self.x.abs() >= 0.1 {
                self.x = self.x.clamp(-0.1, 0.1);
                self.v = 0.0;
            }
        }
    }

    fn run_plant(
        cfg: MassShifterConfig,
        mut p: Plant,
        target: f64,
        secs: f64,
    ) -> (f64, f64, f64, MassShifterServo) {
        let mut servo = MassShifterServo::new(cfg).unwrap();
        let dt = 0.002; // 500 Hz
        let (mut max_abs, mut overshoot) = (0f64, 0f64);
        let dir = (target - p.x).signum();
        for _ in 0..(secs / dt) as usize {
            let c = servo.update(target, p.x, p.v, p.pitch, dt);
            p.step(c.force_n, dt);
            max_abs = max_abs.max(p.x.abs());
            overshoot = overshoot.max((p.x - servo.clamp_target(target)) * dir);
        }
        (p.x, max_abs, overshoot, servo)
    }

    /// Frictionless plant with the gravity sign the config assumes (+ for Eq. 2 as printed).
    fn run(
        cfg: MassShifterConfig,
        x0: f64,
        target: f64,
        pitch: f64,
        secs: f64,
    ) -> (f64, f64, f64, MassShifterServo) {
        let g_sign = match cfg.gravity_term {
            GravityTerm::PlusGSinTheta => 1.0,
            _ => -1.0,
        };
        run_plant(cfg, Plant::new(x0, pitch, g_sign), target, secs)
    }

    fn cfg(kind: MassControllerKind) -> MassShifterConfig {
        MassShifterConfig {
            controller: kind,
            ..MassShifterConfig::default()
        }
    }

    /// The brief's double integrator ẍ = g sin θ + u (Eq. 2 as printed, compensated with
    /// `PlusGSinTheta`) and the physical sign (the default): both laws reach every target
    /// without overshoot and without touching a stop.
    #[test]
    fn both_laws_reach_targets_without_hitting_the_stops() {
        for gravity in [GravityTerm::PlusGSinTheta, GravityTerm::MinusGSinTheta] {
            for kind in [MassControllerKind::SlidingMode, MassControllerKind::Pid] {
                for (x0, target, pitch_deg) in [
                    (0.0, 0.05, 0.0),
                    (-0.098, 0.1, 0.0),
                    (0.098, -0.1, 0.0),
                    (0.0, 0.1, 25.0),
                    (0.0, -0.1, -25.0),
                    (0.0, 0.1, -25.0),
                    (0.05, -0.03, 15.0),
                ] {
                    let pitch = f64::to_radians(pitch_deg);
                    let c = MassShifterConfig {
                        gravity_term: gravity,
                        ..cfg(kind)
                    };
                    let (x, max_abs, over, _) = run(c, x0, target, pitch, 5.0);
                    let t = target.clamp(-0.098, 0.098);
                    println!(
                        "{kind:?} {gravity:?} {x0} → {target} at θ={pitch_deg}°: final {x:.5}, max |x| {max_abs:.5}, overshoot {:.2} mm",
                        over * 1e3
                    );
                    assert!((x - t).abs() < 1e-3, "{kind:?}: {x} vs {t}");
                    assert!(max_abs < 0.1, "{kind:?} hit a stop: {max_abs}");
                    assert!(over < 1e-3, "{kind:?} overshoot {over}");
                }
            }
        }
    }

    /// With the plant's friction estimate (1 N Coulomb, 5 N s/m viscous): the PID's integrator
    /// removes the offset, the SMC stops inside its boundary layer (Coulomb/(m_m η) decides:
    /// tanh(λ x̃/φ) = 1/(2.5 · 0.7) → x̃ ≈ 15 mm). A wrong gravity sign (10° pitch): the PID
    /// still converges, the SMC is off by the uncompensated 2 g sin θ.
    #[test]
    fn friction_and_a_wrong_gravity_sign() {
        for kind in [MassControllerKind::SlidingMode, MassControllerKind::Pid] {
            let mut p = Plant::new(-0.05, 0.2, -1.0);
            p.coulomb_n = 1.0;
            p.viscous_n_s_per_m = 5.0;
            let (x, max_abs, over, _) = run_plant(cfg(kind), p, 0.05, 5.0);
            println!(
                "{kind:?} with friction: error {:.2} mm, overshoot {:.2} mm",
                (x - 0.05).abs() * 1e3,
                over * 1e3
            );
            let tol = if kind == MassControllerKind::Pid {
                1e-3
            } else {
                0.02
            };
            assert!((x - 0.05).abs() < tol && max_abs < 0.1);
            let wrong = MassShifterConfig {
                gravity_term: GravityTerm::PlusGSinTheta,
                ..cfg(kind)
            };
            let (x, max_abs, _, _) =
                run_plant(wrong, Plant::new(0.0, 10f64.to_radians(), -1.0), 0.05, 8.0);
            println!(
                "{kind:?} with the wrong gravity sign at 10°: error {:.2} mm",
                (x - 0.05).abs() * 1e3
            );
            if kind == MassControllerKind::Pid {
                assert!((x - 0.05).abs() < 1e-3 && max_abs < 0.1, "{x}");
            } else {
                assert!(
                    (x - 0.05).abs() > 5e-3,
                    "the SMC cannot absorb 2 g sin θ: {x}"
                );
            }
        }
    }

    #[test]
    fn smc_output_matches_eq49_by_hand() {
        let mut s = MassShifterServo::new(cfg(MassControllerKind::SlidingMode)).unwrap();
        // x = 0.02, ẋ = 0.01, target 0.05, θ = 10°: x̃ = −0.03, S = 0.01 − 0.129 = −0.119,
        // u = −f − 4.3 · 0.01 − 0.7 tanh(−1.19) with f = −g sin θ (the default frame).
        let th = 10f64.to_radians();
        let c = s.update(0.05, 0.02, 0.01, th, 0.002);
        let u = 9.81 * th.sin() - 0.043 - 0.7 * (-1.19f64).tanh();
        assert!((c.accel_cmd_mps2 - u).abs() < 1e-12);
        assert!((c.force_n - 2.5 * u).abs() < 1e-12);
    }

    #[test]
    fn force_limit_end_stop_and_safe_position() {
        let mut s = MassShifterServo::new(MassShifterConfig {
            force_limit_n: 1.0,
            ..cfg(MassControllerKind::SlidingMode)
        })
        .unwrap();
        // u_m = 0.7 tanh(…) ≈ 0.7 m/s² → 1.75 N > 1 N.
        let c = s.update(0.1, -0.09, 0.0, 0.0, 0.002);
        assert!(c.saturated && (c.force_n - 1.0).abs() < 1e-12, "{c:?}");
        assert!((c.target_m - 0.098).abs() < 1e-12);
        // At the forward stop with the target beyond it: no force into the stop.
        let mut s = MassShifterServo::new(cfg(MassControllerKind::SlidingMode)).unwrap();
        let c = s.update(0.1, 0.1, 0.0, -0.4, 0.002);
        assert!(c.at_limit && c.force_n <= 0.0, "{c:?}");
        assert!((s.safe_target_m() + 0.098).abs() < 1e-12);
        let c = s.update_safe(0.0, 0.0, 0.0, 0.002);
        assert!(c.force_n < 0.0, "safe position is aft: {c:?}");
        // Time-out from full forward, nose up 11°: reaches the aft position.
        let (x, max_abs, _, _) = run(cfg(MassControllerKind::SlidingMode), 0.098, -0.1, 0.2, 4.0);
        assert!((x + 0.098).abs() < 1e-3 && max_abs < 0.1);
        assert_eq!(s.update(0.0, 0.0, 0.0, 0.0, 0.002).target_m, 0.0);
        assert_eq!(s.update(0.0, f64::NAN, 0.0, 0.0, 0.002).force_n, 0.0);
    }

    /// With a weak motor (1 N) the PID sits in saturation; conditional integration keeps the
    /// integrator from winding up. The same run without it overshoots. (Gains with the poles at
    /// −6 s⁻¹: the default −15 s⁻¹ brakes too late for a 1 N motor whatever the integrator.)
    #[test]
    fn pid_anti_windup() {
        let run_aw = |anti_windup: bool| {
            let weak = MassShifterConfig {
                force_limit_n: 1.0,
                pid: MassPidConfig {
                    kp: 108.0,
                    ki: 216.0,
                    kd: 18.0,
                    anti_windup,
                    ..MassPidConfig::default()
                },
                ..cfg(MassControllerKind::Pid)
            };
            let mut servo = MassShifterServo::new(weak).unwrap();
            let mut p = Plant::new(-0.05, 0.0, -1.0);
            let dt = 0.002;
            let (mut over, mut max_int, mut sat) = (0f64, 0f64, 0usize);
            for _ in 0..(6.0 / dt) as usize {
                let c = servo.update(0.05, p.x, p.v, 0.0, dt);
                sat += c.saturated as usize;
                p.step(c.force_n, dt);
                over = over.max(p.x - 0.05);
                max_int = max_int.max(servo.integral().abs());
            }
            (over, max_int, sat as f64 * dt, p.x)
        };
        let (over, max_int, sat_s, x) = run_aw(true);
        let (over_no, max_int_no, sat_no, _) = run_aw(false);
        println!(
            "anti-windup on: {sat_s:.2} s saturated, max |∫e| {max_int:.4} m s, overshoot {:.2} mm; off: {sat_no:.2} s, {max_int_no:.4} m s, {:.2} mm",
            over * 1e3,
            over_no * 1e3
        );
        assert!(sat_s > 0.2, "the test must saturate");
        assert!(over < 0.5e-3, "{over}");
        assert!((x - 0.05).abs() < 1e-3, "{x}");
        assert!(
            over_no > over + 2e-3,
            "without anti-windup it should overshoot: {over_no}"
        );
        assert!(max_int_no > max_int);
    }

    /// A NaN, infinite or beyond-the-stroke target (a corrupt setpoint) sends the mass to the
    /// safe (aft) position, not to the centre; a target at the stroke end is clamped as before.
    #[test]
    fn a_bad_target_is_the_safe_position() {
        for kind in [MassControllerKind::SlidingMode, MassControllerKind::Pid] {
            let mut s = MassShifterServo::new(cfg(kind)).unwrap();
            let safe = s.safe_target_m();
            for bad in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                0.1 + 1e-9,
                -0.25,
                1e300,
            ] {
                assert!(!s.accepts_target(bad), "{bad}");
                let c = s.update(bad, 0.0, 0.0, 0.0, 0.002);
                assert_eq!(c.target_m, safe, "{kind:?} {bad}");
                assert!(c.force_n < 0.0, "{kind:?} {bad}: aft");
                s.reset();
            }
            assert!(s.accepts_target(0.1) && s.accepts_target(-0.1));
            assert!((s.update(0.1, 0.0, 0.0, 0.0, 0.002).target_m - 0.098).abs() < 1e-12);
        }
    }

    #[test]
    fn gravity_term_variants() {
        let th = 0.3f64;
        for (gt, expect) in [
            (GravityTerm::PlusGSinTheta, 9.81 * th.sin()),
            (GravityTerm::MinusGSinTheta, -9.81 * th.sin()),
            (GravityTerm::Off, 0.0),
        ] {
            let s = MassShifterServo::new(MassShifterConfig {
                gravity_term: gt,
                ..MassShifterConfig::default()
            })
            .unwrap();
            assert!((s.gravity_term(th) - expect).abs() < 1e-12);
        }
        assert!(
            MassShifterServo::new(MassShifterConfig {
                end_stop_margin_m: 0.2,
                ..MassShifterConfig::default()
            })
            .is_err()
        );
    }
}
