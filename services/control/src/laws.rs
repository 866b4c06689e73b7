//! The vehicle-level control laws: heading → rudder (Eq. 45), depth → desired mass position
//! (Eq. 48) and surge speed → propeller thrust (Eq. 57-60).

use crate::error::ConfigError;
use crate::gains::{DIVING_POLES, HEAVE_POLES, STEERING_POLES};
use crate::smc::{SmcLaw, SmcLawN};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_6;

fn check(ok: bool, field: &'static str, why: &'static str) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::Invalid { field, why })
    }
}

/// Steering SMC parameters (Eq. 45).
/// Which way a positive rudder command turns the bow, at the output of the library.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RudderConvention {
    /// Positive δr turns the bow to starboard (increases ψ): `ipc_types::control::Setpoint`.
    #[default]
    BowToStarboard,
    /// Positive δr turns the bow to port (REMUS/Prestero, N_uuδr < 0), for a consumer that
    /// takes δr in that sign: the law's output is negated.
    BowToPort,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SteeringConfig {
    /// η₂ (Eq. 45): 0.5.
    pub eta: f64,
    /// φ₂, boundary layer (Eq. 45): 0.1.
    pub phi: f64,
    /// |δr| limit (rad): π/6.
    pub rudder_limit_rad: f64,
    /// Sliding poles for a designed law: (−1.4, −1.55, 0).
    pub poles: [f64; 3],
    /// Sign of the rudder output: bow to starboard (the setpoint contract).
    pub rudder_convention: RudderConvention,
    /// The heading error is clamped so that on the sliding surface the yaw rate stays within
    /// this (rad/s): 0.6* (above the 0.44 rad/s of a full-rudder turn at 1.5 m/s, so it only
    /// bounds the error); `|ψ̃| ≤ r_max |s_r / s_ψ|`; 0 disables. Not in the dissertation; see
    /// [`HeadingController::heading_error_limit_rad`].
    pub max_turn_rate_radps: f64,
    /// Feed the sway velocity back (`k_v v` and `s_v v` of Eq. 45): true (as Eq. 45).
    pub sway_feedback: bool,
}

impl Default for SteeringConfig {
    fn default() -> Self {
        Self {
            eta: 0.5,
            phi: 0.1,
            rudder_limit_rad: FRAC_PI_6,
            poles: STEERING_POLES,
            rudder_convention: RudderConvention::BowToStarboard,
            max_turn_rate_radps: 0.6,
            sway_feedback: true,
        }
    }
}

impl SteeringConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.eta.is_finite() && self.eta > 0.0,
            "steering.eta",
            "must be > 0",
        )?;
        check(
            self.phi.is_finite() && self.phi > 0.0,
            "steering.phi",
            "must be > 0",
        )?;
        check(
            self.rudder_limit_rad > 0.0 && self.rudder_limit_rad <= std::f64::consts::FRAC_PI_2,
            "steering.rudder_limit_rad",
            "must be in (0, π/2]",
        )?;
        check(
            self.max_turn_rate_radps.is_finite() && self.max_turn_rate_radps >= 0.0,
            "steering.max_turn_rate_radps",
            "must be ≥ 0",
        )?;
        for pole in self.poles {
            ConfigError::finite("steering.poles", pole)?;
        }
        Ok(())
    }
}

/// What the heading law asked for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RudderCommand {
    /// Saturated rudder angle (rad), in `SteeringConfig::rudder_convention` (by default
    /// positive turns the bow to starboard).
    pub rudder_rad: f64,
    /// Before saturation.
    pub unsaturated_rad: f64,
    /// Sliding surface value `S x̃`.
    pub surface: f64,
}

/// Heading sliding-mode controller (Eq. 45) on `x = [v, r, ψ]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingController {
    pub law: SmcLaw,
    pub config: SteeringConfig,
}

impl HeadingController {
    pub fn new(law: SmcLaw, config: SteeringConfig) -> Self {
        Self { law, config }
    }

    /// The largest heading error the law acts on (rad): on the surface `S x̃ = 0` with `v = 0`,
    /// `r = s_ψ ψ̃ / s_r`, so `|ψ̃| ≤ r_max |s_r / s_ψ|` keeps the commanded turn within
    /// `max_turn_rate_radps`. Infinite when disabled.
    ///
    /// Why: the plant is yaw-unstable (docs/vehicle-model.md §5) and, with its quadratic
    /// damping, holds a steady turn at zero rudder. With a large error the switching term
    /// saturates and only `−k x` is left to damp the yaw rate; with Eq. 45's gains that is too
    /// little, and the vehicle was seen circling a waypoint for good with the rudder near 0.
    /// Keeping the error small keeps the law in its boundary layer, where the yaw-rate feedback
    /// is strong: large turns become rate-limited ones.
    pub fn heading_error_limit_rad(&self) -> f64 {
        let [_, s_r, s_psi] = self.law.s;
        if self.config.max_turn_rate_radps > 0.0 && s_psi.abs() > 1e-12 {
            self.config.max_turn_rate_radps * (s_r / s_psi).abs()
        } else {
            f64::INFINITY
        }
    }

    /// Rudder for a heading error `ψ̃ = ψ_d − ψ` (Eq. 50, or Eq. 55 with the cross-track and
    /// obstacle terms already added), wrapped by the caller where it is a plain difference.
    ///
    /// `x̃ = [v, r, −ψ̃]` (desired sway and yaw rate zero). The law's `k_ψ` is zero for any
    /// design from Eq. 15 (the ψ column of A is zero), so `−k x` is evaluated on `x̃` as well,
    /// which keeps it independent of where ψ wraps. Positive error → rudder that turns the bow
    /// to starboard (positive in the default convention). The law itself is in the
    /// bow-to-starboard sign (as [`crate::ControlGains`] returns it).
    pub fn rudder(&self, v_mps: f64, r_radps: f64, heading_error_rad: f64) -> RudderCommand {
        let lim = self.heading_error_limit_rad();
        let heading_error_rad = heading_error_rad.clamp(-lim, lim);
        let v_mps = if self.config.sway_feedback {
            v_mps
        } else {
            0.0
        };
        let x_err = Vector3::new(v_mps, r_radps, -heading_error_rad);
        let sign = match self.config.rudder_convention {
            RudderConvention::BowToStarboard => 1.0,
            RudderConvention::BowToPort => -1.0,
        };
        let u = sign
            * self.law.control(
                &x_err,
                &x_err,
                &Vector3::zeros(),
                self.config.eta,
                self.config.phi,
            );
        let lim = self.config.rudder_limit_rad;
        RudderCommand {
            rudder_rad: if u.is_finite() {
                u.clamp(-lim, lim)
            } else {
                0.0
            },
            unsaturated_rad: u,
            surface: self.law.surface(&x_err),
        }
    }
}

/// Which depth law the autopilot flies.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthLaw {
    /// Eq. 48 on `x = [q, θ, z]` (published, or designed on Eq. 13, per `gains`). Eq. 13 has no
    /// heave velocity: on this plant, whose pitch/heave pair is unstable at speed (the Munk
    /// moment), the law is stable only in theory and limit-cycles with the mass servo's lag and
    /// the stroke (docs/control.md).
    Eq48,
    /// Eq. 34-44 designed on the plant's vertical model with heave and the integral of the depth
    /// error, `x = [w, q, θ, z, ∫z̃]` ([`crate::gains::VerticalModel`], poles `heave_poles`):
    /// the heave feedback holds the Munk moment, the integral finds the trim (the mass sits well
    /// aft to carry the excess buoyancy). Not in the dissertation.
    #[default]
    HeaveIntegral,
}

/// Diving SMC parameters (Eq. 48, and the heave-integral law).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DivingConfig {
    /// Which law: heave-integral* (default) or Eq. 48.
    pub law: DepthLaw,
    /// η₁ (Eq. 48): 0.3.
    pub eta: f64,
    /// φ₁ (Eq. 48): 0.1.
    pub phi: f64,
    /// |x_m_d| limit (m): 0.1, the stroke.
    pub mass_limit_m: f64,
    /// |θ| limit (rad): 30° (chapter 6).
    pub pitch_limit_rad: f64,
    /// Sliding poles for a designed Eq. 48 law: (−0.6, −0.5, 0).
    pub poles: [f64; 3],
    /// Sliding poles of the heave-integral law: (−0.6, −0.5, −0.4, −0.3, 0)*.
    pub heave_poles: [f64; 5],
    /// η of the heave-integral law: 0.15* (so `(S B)⁻¹ η` is about the stroke).
    pub heave_eta: f64,
    /// φ of the heave-integral law: 0.075* (reaching rate η/φ = 2 s⁻¹).
    pub heave_phi: f64,
    /// The glide the heave-integral law commands for a large depth error: the error is clamped
    /// so that on the surface `|θ|` stays within this (rad): 15°*.
    pub glide_pitch_rad: f64,
    /// The depth error is integrated only while it is within this (m): 1*.
    pub integral_band_m: f64,
    /// The heave-integral law follows the depth reference through a rate limit: at most this
    /// fast upwards (m/s): 0.15*. The trim at 1.5 m/s needs the mass at −0.043 m (the buoyant
    /// hull is carried nose-down), so a climb has less than half the stroke left to it; a
    /// faster one would saturate the mass and leave nothing to stop the unstable pitch/heave
    /// mode.
    pub max_climb_rate_mps: f64,
    /// … and at most this fast downwards (m/s): 0.5*, and never faster than the vehicle can
    /// glide at its surge speed `u`: `u sin(glide_pitch_rad)` (0.39 m/s at 1.5 m/s). From rest
    /// (a mission's start on the surface) the reference waits for the vehicle to move instead
    /// of running ahead of it, which would put the whole stroke forward before there is any
    /// flow over the hull and plunge it past the pitch limit once it gathers speed.
    pub max_dive_rate_mps: f64,
    /// Deeper than the reference by more than this, the heave-integral law acts as if it were
    /// only this deep (m): 0.3*, and its shaped reference restarts this far above the vehicle,
    /// to climb back at `max_climb_rate_mps`. A climb is the direction the mass has little
    /// stroke left for (see `max_climb_rate_mps`); a dive is clamped by `glide_pitch_rad` only.
    pub climb_error_limit_m: f64,
    /// The shaped reference slows down as it nears the ordered depth: its rate stays within
    /// `√(2 a d)`, `d` the depth still to go, `a` this (m/s²): 0.02*. Without it the ramp
    /// stops dead at the ordered depth while the vehicle still rises or sinks at the ramp's
    /// rate, and the law overshot by 0.3 m; 0 disables.
    pub ref_decel_mps2: f64,
    /// Time constant of the first-order filter on the pitch rate and heave velocity the
    /// heave-integral law feeds back (s): 0.1* (the gyro's 0.9 °/s of white noise would
    /// otherwise reach the mass; 0 disables).
    pub rate_filter_s: f64,
}

impl Default for DivingConfig {
    fn default() -> Self {
        Self {
            law: DepthLaw::default(),
            eta: 0.3,
            phi: 0.1,
            mass_limit_m: 0.1,
            pitch_limit_rad: FRAC_PI_6,
            poles: DIVING_POLES,
            heave_poles: HEAVE_POLES,
            heave_eta: 0.15,
            heave_phi: 0.075,
            glide_pitch_rad: 15f64.to_radians(),
            integral_band_m: 1.0,
            rate_filter_s: 0.1,
            max_climb_rate_mps: 0.15,
            max_dive_rate_mps: 0.5,
            climb_error_limit_m: 0.3,
            ref_decel_mps2: 0.02,
        }
    }
}

impl DivingConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.eta.is_finite() && self.eta > 0.0,
            "diving.eta",
            "must be > 0",
        )?;
        check(
            self.phi.is_finite() && self.phi > 0.0,
            "diving.phi",
            "must be > 0",
        )?;
        check(
            self.mass_limit_m.is_finite() && self.mass_limit_m > 0.0,
            "diving.mass_limit_m",
            "must be > 0",
        )?;
        check(
            self.pitch_limit_rad > 0.0 && self.pitch_limit_rad < std::f64::consts::FRAC_PI_2,
            "diving.pitch_limit_rad",
            "must be in (0, π/2)",
        )?;
        check(
            self.heave_eta.is_finite()
                && self.heave_eta > 0.0
                && self.heave_phi.is_finite()
                && self.heave_phi > 0.0,
            "diving.heave_eta/heave_phi",
            "must be > 0",
        )?;
        check(
            self.glide_pitch_rad > 0.0 && self.glide_pitch_rad <= self.pitch_limit_rad,
            "diving.glide_pitch_rad",
            "must be in (0, pitch_limit_rad]",
        )?;
        check(
            self.integral_band_m.is_finite() && self.integral_band_m >= 0.0,
            "diving.integral_band_m",
            "must be ≥ 0",
        )?;
        check(
            self.rate_filter_s.is_finite() && self.rate_filter_s >= 0.0,
            "diving.rate_filter_s",
            "must be ≥ 0",
        )?;
        ConfigError::positive("diving.climb_error_limit_m", self.climb_error_limit_m)?;
        check(
            self.ref_decel_mps2.is_finite() && self.ref_decel_mps2 >= 0.0,
            "diving.ref_decel_mps2",
            "must be ≥ 0",
        )?;
        ConfigError::positive("diving.max_climb_rate_mps", self.max_climb_rate_mps)?;
        ConfigError::positive("diving.max_dive_rate_mps", self.max_dive_rate_mps)?;
        // The poles are used only by designed gains and the heave-integral law; a NaN is
        // refused whatever the preset.
        for pole in self.poles {
            ConfigError::finite("diving.poles", pole)?;
        }
        for pole in self.heave_poles {
            ConfigError::finite("diving.heave_poles", pole)?;
        }
        Ok(())
    }
}

/// The heave-integral law's shaped reference is on the order when within this of it (m).
const SHAPED_REF_CAUGHT_UP_M: f64 = 0.01;

/// What the depth law asked for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MassPositionCommand {
    /// Saturated desired mass position (m, positive forward).
    pub mass_position_m: f64,
    pub unsaturated_m: f64,
    /// Sliding surface value `S x̃`.
    pub surface: f64,
    /// The pitch guard overrode the law (|θ| beyond the limit).
    pub pitch_limited: bool,
    /// The heave-integral law's ∫z̃ dt (m s); 0 for Eq. 48.
    pub integral_m_s: f64,
}

/// Depth sliding-mode controller, pitch reference held at zero (section 5.4.3): Eq. 48 on
/// `x = [q, θ, z]` ([`Self::mass_position`]), or the heave-integral law on
/// `x = [w, q, θ, z, ∫z̃]` ([`Self::update`], when it has one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthController {
    pub law: SmcLaw,
    /// The heave-integral law, when [`DivingConfig::law`] asks for it.
    pub heave: Option<SmcLawN<5>>,
    pub config: DivingConfig,
    integral_m_s: f64,
    /// Filtered (w, q), `None` until the first update.
    filtered: Option<(f64, f64)>,
    /// The rate-limited depth reference, `None` until the first update (it starts at the
    /// vehicle's depth).
    shaped_ref_m: Option<f64>,
}

impl DepthController {
    /// Eq. 48 only.
    pub fn new(law: SmcLaw, config: DivingConfig) -> Self {
        Self {
            law,
            heave: None,
            config,
            integral_m_s: 0.0,
            filtered: None,
            shaped_ref_m: None,
        }
    }

    /// With the heave-integral law too ([`Self::update`] uses it).
    pub fn with_heave(law: SmcLaw, heave: SmcLawN<5>, config: DivingConfig) -> Self {
        Self {
            heave: Some(heave),
            ..Self::new(law, config)
        }
    }

    /// Clears the integral (at a mode change).
    pub fn reset(&mut self) {
        self.integral_m_s = 0.0;
        self.filtered = None;
        self.shaped_ref_m = None;
    }

    /// The rate-limited depth reference the heave-integral law follows (m).
    pub fn shaped_reference_m(&self) -> Option<f64> {
        self.shaped_ref_m
    }

    /// The depth error limit of the heave-integral law: on its surface with `q = 0`, `w` and
    /// the integral left out, `θ = −s_z z̃ / s_θ`, so `|z̃| ≤ θ_glide |s_θ / s_z|`.
    pub fn heave_depth_error_limit_m(&self) -> f64 {
        match self.heave {
            Some(h) if h.s[3].abs() > 1e-12 && h.s[2].abs() > 1e-12 => {
                self.config.glide_pitch_rad * (h.s[2] / h.s[3]).abs()
            }
            _ => f64::INFINITY,
        }
    }

    /// The fastest the heave-integral law's reference may deepen at surge speed `u_mps`:
    /// `max_dive_rate_mps`, and at most `u sin(glide_pitch_rad)` (see [`DivingConfig`]).
    pub fn dive_rate_limit_mps(&self, u_mps: f64) -> f64 {
        let c = self.config;
        let glide = if u_mps.is_finite() {
            u_mps.max(0.0) * c.glide_pitch_rad.sin()
        } else {
            c.max_dive_rate_mps
        };
        c.max_dive_rate_mps.min(glide)
    }

    /// One step of the depth law in use: the heave-integral law when there is one, Eq. 48
    /// otherwise. `u_mps` and `w_mps` are the surge and heave velocities (body x, z), `dt_s`
    /// the step for the integral.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        u_mps: f64,
        w_mps: f64,
        q_radps: f64,
        pitch_rad: f64,
        depth_m: f64,
        depth_ref_m: f64,
        depth_ref_rate_mps: f64,
        dt_s: f64,
    ) -> MassPositionCommand {
        let Some(h) = self.heave else {
            return self.mass_position(
                q_radps,
                pitch_rad,
                depth_m,
                depth_ref_m,
                depth_ref_rate_mps,
            );
        };
        let c = self.config;
        let (w_mps, q_radps) = match self.filtered {
            Some((wf, qf)) if c.rate_filter_s > 0.0 && dt_s.is_finite() && dt_s > 0.0 => {
                let a = 1.0 - (-dt_s / c.rate_filter_s).exp();
                let f = (wf + a * (w_mps - wf), qf + a * (q_radps - qf));
                if f.0.is_finite() && f.1.is_finite() {
                    f
                } else {
                    (w_mps, q_radps)
                }
            }
            Some(f) if !(dt_s.is_finite() && dt_s > 0.0) => f,
            _ => (w_mps, q_radps),
        };
        self.filtered = Some((w_mps, q_radps));
        // The reference through the climb and dive rate limits; its rate is the feed-forward.
        let max_dive_rate_mps = self.dive_rate_limit_mps(u_mps);
        let order_m = depth_ref_m;
        let mut dragged = false;
        let (depth_ref_m, depth_ref_rate_mps) = {
            let start = if depth_m.is_finite() {
                depth_m
            } else {
                depth_ref_m
            };
            let mut z_r = *self.shaped_ref_m.get_or_insert(start);
            // Deeper than the shaped reference by more than the climb error limit (a turn or a
            // manoeuvre pitched the vehicle down), the reference restarts from that limit above
            // the vehicle and climbs on at `max_climb_rate_mps`: the law then asks for that
            // climb (its feed-forward) with its integral in play, instead of seeing a constant
            // clamped error it can sit at however deep the vehicle sinks.
            if depth_m.is_finite() && depth_ref_m.is_finite() {
                if depth_m - z_r > c.climb_error_limit_m {
                    z_r = depth_m - c.climb_error_limit_m;
                    dragged = true;
                } else if z_r > depth_ref_m {
                    // Climbing back to a shallower order, it never waits below a vehicle that
                    // rises faster than `max_climb_rate_mps` by itself (that would ask for a
                    // dive back).
                    z_r = z_r.min(depth_m.max(depth_ref_m));
                }
            }
            if dt_s.is_finite() && dt_s > 0.0 && depth_ref_m.is_finite() {
                let to_go = depth_ref_m - z_r;
                let approach = if c.ref_decel_mps2 > 0.0 {
                    (2.0 * c.ref_decel_mps2 * to_go.abs()).sqrt()
                } else {
                    f64::INFINITY
                };
                let step = to_go.clamp(
                    -c.max_climb_rate_mps.min(approach) * dt_s,
                    max_dive_rate_mps.min(approach) * dt_s,
                );
                self.shaped_ref_m = Some(z_r + step);
                (z_r + step, step / dt_s)
            } else {
                (
                    z_r,
                    depth_ref_rate_mps.clamp(-c.max_climb_rate_mps, max_dive_rate_mps),
                )
            }
        };
        let lim_z = self.heave_depth_error_limit_m();
        let raw_err = depth_m - depth_ref_m;
        let z_err = raw_err.clamp(-lim_z, lim_z.min(c.climb_error_limit_m));
        let i_lim = if h.s[4].abs() > 1e-12 {
            2.0 * c.heave_phi / h.s[4].abs()
        } else {
            0.0
        };
        let x = [w_mps, q_radps, pitch_rad, z_err, self.integral_m_s];
        let x_d_dot = [0.0, 0.0, 0.0, depth_ref_rate_mps, 0.0];
        let u = h.control(&x, &x, &x_d_dot, c.heave_eta, c.heave_phi);
        let lim = c.mass_limit_m;
        // Conditional integration: near the reference, not while the output is saturated, and
        // not while the shaped reference is still on its way to the order (the lag behind that
        // ramp, integrated, is a climb or dive the law goes on asking for once the ramp has
        // stopped: 0.3 m of overshoot). An order that moves by itself (the vertical
        // avoidance's ramp, followed by the shaped reference) is integrated on, and so is a
        // vehicle that sinks below the shaped reference by the climb error limit (the
        // reference is then dragged down with it and never catches up with the order: with the
        // integral frozen at what it held, the vehicle would go on sinking below a constant
        // order, the law asking for less than the trim's mass).
        if dt_s.is_finite()
            && dt_s > 0.0
            && ((depth_ref_m - order_m).abs() <= SHAPED_REF_CAUGHT_UP_M || dragged)
            && u.is_finite()
            && raw_err.abs() <= c.integral_band_m
            && u.abs() < lim
        {
            self.integral_m_s = (self.integral_m_s + z_err * dt_s).clamp(-i_lim, i_lim);
        }
        let mut m = if u.is_finite() {
            u.clamp(-lim, lim)
        } else {
            0.0
        };
        let (m2, pitch_limited) = self.pitch_guard(m, pitch_rad);
        m = m2;
        MassPositionCommand {
            mass_position_m: m,
            unsaturated_m: u,
            surface: h.surface(&x),
            pitch_limited,
            integral_m_s: self.integral_m_s,
        }
    }

    /// Beyond ±θ_max the mass may not move further in the direction that pitches the vehicle
    /// further (mass forward pitches nose-down).
    fn pitch_guard(&self, m: f64, pitch_rad: f64) -> (f64, bool) {
        let th = self.config.pitch_limit_rad;
        if (pitch_rad > th && m < 0.0) || (pitch_rad < -th && m > 0.0) {
            (0.0, true)
        } else {
            (m, false)
        }
    }

    /// The depth error that puts the steady motion on the surface at the pitch limit:
    /// on `S x̃ = 0` with `q = 0`, `θ = −s_z z̃ / s_θ`, so `|z̃| ≤ θ_max |s_θ / s_z|` keeps the
    /// commanded glide within ±θ_max. Infinite when the surface lacks the θ or the z component.
    pub fn depth_error_limit_m(&self) -> f64 {
        let [_, s_theta, s_z] = self.law.s;
        if s_z.abs() < 1e-12 || s_theta.abs() < 1e-12 {
            f64::INFINITY
        } else {
            self.config.pitch_limit_rad * (s_theta / s_z).abs()
        }
    }

    /// Desired mass position for the depth reference `depth_ref_m` moving at
    /// `depth_ref_rate_mps` (feed-forward `S ẋ_d`, zero for a fixed depth).
    ///
    /// Pitch limit: the depth error is clamped to [`Self::depth_error_limit_m`], and beyond
    /// ±θ_max the mass may not move further in the direction that pitches the vehicle further
    /// (mass forward pitches nose-down).
    pub fn mass_position(
        &self,
        q_radps: f64,
        pitch_rad: f64,
        depth_m: f64,
        depth_ref_m: f64,
        depth_ref_rate_mps: f64,
    ) -> MassPositionCommand {
        let lim_z = self.depth_error_limit_m();
        let z_err = (depth_m - depth_ref_m).clamp(-lim_z, lim_z);
        let x = Vector3::new(q_radps, pitch_rad, depth_m);
        let x_err = Vector3::new(q_radps, pitch_rad, z_err);
        let x_d_dot = Vector3::new(0.0, 0.0, depth_ref_rate_mps);
        // k_z is zero for any Eq. 13 design; evaluate −k x on the clamped error like the surface.
        let x_fb = Vector3::new(x[0], x[1], z_err);
        let u = self
            .law
            .control(&x_fb, &x_err, &x_d_dot, self.config.eta, self.config.phi);
        let lim = self.config.mass_limit_m;
        let m = if u.is_finite() {
            u.clamp(-lim, lim)
        } else {
            0.0
        };
        let (m, pitch_limited) = self.pitch_guard(m, pitch_rad);
        MassPositionCommand {
            mass_position_m: m,
            unsaturated_m: u,
            surface: self.law.surface(&x_err),
            pitch_limited,
            integral_m_s: 0.0,
        }
    }
}

/// Surge speed SMC parameters (Eq. 57-60).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurgeConfig {
    /// η_v: 0.4.
    pub eta: f64,
    /// φ_v: 0.3 m/s.
    pub phi_mps: f64,
    /// `−X_u|u|` (kg/m): 1.625 (Eq. 57: 0.052 · 31.25).
    pub drag_kg_per_m: f64,
    /// `m − X_u̇` (kg): 31.25 (Eq. 57: 1/0.032).
    pub inertia_kg: f64,
    /// Largest forward thrust (N): 36.3 (3.7 kgf).
    pub thrust_max_n: f64,
    /// Smallest thrust (N), negative where the thruster reverses: 0 (not run astern).
    pub thrust_min_n: f64,
}

impl Default for SurgeConfig {
    fn default() -> Self {
        Self {
            eta: 0.4,
            phi_mps: 0.3,
            drag_kg_per_m: 1.625,
            inertia_kg: 31.25,
            thrust_max_n: 36.3,
            thrust_min_n: 0.0,
        }
    }
}

impl SurgeConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check(
            self.eta.is_finite() && self.eta > 0.0,
            "surge.eta",
            "must be > 0",
        )?;
        check(
            self.phi_mps.is_finite() && self.phi_mps > 0.0,
            "surge.phi_mps",
            "must be > 0",
        )?;
        check(
            self.drag_kg_per_m.is_finite() && self.drag_kg_per_m >= 0.0,
            "surge.drag_kg_per_m",
            "must be ≥ 0",
        )?;
        check(
            self.inertia_kg.is_finite() && self.inertia_kg > 0.0,
            "surge.inertia_kg",
            "must be > 0",
        )?;
        check(
            self.thrust_max_n.is_finite()
                && self.thrust_min_n.is_finite()
                && self.thrust_min_n <= 0.0
                && self.thrust_max_n > 0.0,
            "surge.thrust_min_n/thrust_max_n",
            "need thrust_min_n ≤ 0 < thrust_max_n",
        )
    }
}

/// What the speed law asked for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ThrustCommand {
    /// Saturated thrust (N).
    pub thrust_n: f64,
    pub unsaturated_n: f64,
}

/// Surge speed sliding-mode controller (Eq. 58-60).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpeedController {
    pub config: SurgeConfig,
}

impl SpeedController {
    pub fn new(config: SurgeConfig) -> Self {
        Self { config }
    }

    /// Eq. 60: `X_prop = 1.625 u|u| − 31.25 η tanh((u − u_com)/φ)`, saturated to the thruster.
    /// Derived from Eq. 57, `(m − X_u̇) u̇ = X_u|u| u|u| + X_prop`, with `Ṡ = −η tanh(S/φ)`
    /// on `S = u − u_com` (Eq. 58-59).
    pub fn thrust(&self, u_mps: f64, u_com_mps: f64) -> ThrustCommand {
        let c = &self.config;
        let x = c.drag_kg_per_m * u_mps * u_mps.abs()
            - c.inertia_kg * c.eta * ((u_mps - u_com_mps) / c.phi_mps).tanh();
        ThrustCommand {
            thrust_n: if x.is_finite() {
                x.clamp(c.thrust_min_n, c.thrust_max_n)
            } else {
                0.0
            },
            unsaturated_n: x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::test_models::*;
    use crate::gains::{ControlGains, LinearModel};
    use crate::smc::design_smc;

    fn gains_for(iz: f64) -> [(&'static str, ControlGains); 2] {
        [
            ("published", ControlGains::published()),
            (
                "designed",
                ControlGains::designed(&steering(iz), STEERING_POLES, &diving(iz), DIVING_POLES)
                    .unwrap(),
            ),
        ]
    }

    #[test]
    fn rudder_sign_and_saturation() {
        for (name, g) in gains_for(INERTIA_SCALED) {
            let h = HeadingController::new(g.steering, SteeringConfig::default());
            // ψ_d − ψ = +25°: the target is to starboard → positive rudder (bow to starboard),
            // saturated at +30°.
            let c = h.rudder(0.0, 0.0, 25f64.to_radians());
            assert!((c.rudder_rad - FRAC_PI_6).abs() < 1e-12, "{name}: {c:?}");
            assert!(c.unsaturated_rad > FRAC_PI_6);
            let c = h.rudder(0.0, 0.0, -25f64.to_radians());
            assert!((c.rudder_rad + FRAC_PI_6).abs() < 1e-12, "{name}: {c:?}");
            // Small error: positive, unsaturated.
            let c = h.rudder(0.0, 0.0, 0.5f64.to_radians());
            assert!(
                c.rudder_rad > 0.0 && c.rudder_rad < FRAC_PI_6,
                "{name}: {c:?}"
            );
            // Already turning to starboard fast with no error: the law counter-steers.
            let c = h.rudder(0.0, 0.3, 0.0);
            assert!(c.rudder_rad < 0.0, "{name}: {c:?}");
            assert_eq!(h.rudder(0.0, 0.0, 0.0).rudder_rad, 0.0);
            assert_eq!(h.rudder(f64::NAN, 0.0, 0.0).rudder_rad, 0.0);
        }
    }

    #[test]
    fn rudder_convention_flips_the_output() {
        let g = ControlGains::published();
        let port = HeadingController::new(
            g.steering,
            SteeringConfig {
                rudder_convention: RudderConvention::BowToPort,
                ..SteeringConfig::default()
            },
        );
        let stbd = HeadingController::new(g.steering, SteeringConfig::default());
        for (v, r, e) in [(0.0, 0.0, 0.01), (0.1, -0.2, 0.3), (0.0, 0.0, -1.0)] {
            assert_eq!(
                port.rudder(v, r, e).rudder_rad,
                -stbd.rudder(v, r, e).rudder_rad
            );
        }
        // In REMUS sign a target to starboard needs negative δr.
        assert!(port.rudder(0.0, 0.0, 0.2).rudder_rad < 0.0);
    }

    #[test]
    fn published_rudder_matches_printed_eq45_with_sign_flip() {
        let h = HeadingController::new(
            ControlGains::published().steering,
            SteeringConfig::default(),
        );
        let (v, r, e) = (0.05, -0.02, 0.04);
        let s = 0.056 * v + 0.477 * r + 0.877 * -e;
        let printed = -0.8 * v + 0.682 * r + 1.868 * 0.5 * (s / 0.1f64).tanh();
        assert!((h.rudder(v, r, e).rudder_rad + printed).abs() < 1e-12);
    }

    #[test]
    fn mass_sign_saturation_and_pitch_guard() {
        for (name, g) in gains_for(INERTIA_SCALED) {
            let d = DepthController::new(g.diving, DivingConfig::default());
            // Reference 2.5 m below: mass forward (nose down), saturated at +0.1 m.
            let c = d.mass_position(0.0, 0.0, 0.0, 2.5, 0.0);
            assert!((c.mass_position_m - 0.1).abs() < 1e-12, "{name}: {c:?}");
            // Too deep: mass aft.
            let c = d.mass_position(0.0, 0.0, 5.0, 2.5, 0.0);
            assert!((c.mass_position_m + 0.1).abs() < 1e-12, "{name}: {c:?}");
            // On depth, level: nothing to do.
            assert!(
                d.mass_position(0.0, 0.0, 2.5, 2.5, 0.0)
                    .mass_position_m
                    .abs()
                    < 1e-12
            );
            // The depth-error clamp corresponds to θ_max on the surface.
            let lim = d.depth_error_limit_m();
            let [_, st, sz] = g.diving.s;
            assert!(
                (lim * (sz / st).abs() - FRAC_PI_6).abs() < 1e-9,
                "{name}: {lim}"
            );
        }
        // The pitch guard, with a law that only looks at depth (it would keep pushing).
        let depth_only = SmcLaw {
            k: [0.0; 3],
            s: [0.0, 0.0, -1.0],
            sb_inv: -1.0,
        };
        let d = DepthController::new(depth_only, DivingConfig::default());
        assert!(d.depth_error_limit_m().is_infinite());
        let c = d.mass_position(0.0, -0.1, 0.0, 20.0, 0.0);
        assert!(
            !c.pitch_limited && (c.mass_position_m - 0.1).abs() < 1e-12,
            "{c:?}"
        );
        // Nose down past −30° while still wanting to dive: the mass stops at 0.
        let c = d.mass_position(0.0, -0.6, 0.0, 20.0, 0.0);
        assert!(c.pitch_limited && c.mass_position_m == 0.0, "{c:?}");
        // Nose up past +30° while climbing: no mass aft.
        let c = d.mass_position(0.0, 0.6, 20.0, 0.0, 0.0);
        assert!(c.pitch_limited && c.mass_position_m == 0.0, "{c:?}");
        // Past the limit but the law already pitches back: left alone.
        let c = d.mass_position(0.0, -0.6, 20.0, 0.0, 0.0);
        assert!(
            !c.pitch_limited && (c.mass_position_m + 0.1).abs() < 1e-12,
            "{c:?}"
        );
    }

    #[test]
    fn thrust_hand_values_and_saturation() {
        let s = SpeedController::new(SurgeConfig::default());
        // On speed: only the drag, 1.625 · 1.5² = 3.65625 N.
        assert!((s.thrust(1.5, 1.5).thrust_n - 3.65625).abs() < 1e-12);
        // From rest to 1.5 m/s: 0 + 31.25 · 0.4 · tanh(5) = 12.4773 N.
        let t = s.thrust(0.0, 1.5).thrust_n;
        assert!((t - 31.25 * 0.4 * 5f64.tanh()).abs() < 1e-12, "{t}");
        // 4 m/s, asked to hold 4 m/s: 1.625 · 16 = 26 N; asked for 5 m/s: 26 + 12.5 > 36.3 → 36.3.
        assert!((s.thrust(4.0, 4.0).thrust_n - 26.0).abs() < 1e-12);
        let c = s.thrust(4.0, 5.0);
        assert!(c.unsaturated_n > 36.3 && (c.thrust_n - 36.3).abs() < 1e-12);
        // Far too fast: would ask for reverse, clamped at thrust_min_n = 0.
        assert_eq!(s.thrust(1.5, 0.0).thrust_n, 0.0);
        let rev = SpeedController::new(SurgeConfig {
            thrust_min_n: -10.0,
            ..SurgeConfig::default()
        });
        assert_eq!(rev.thrust(0.5, 0.0).thrust_n, -10.0);
        let t = rev.thrust(0.5, 0.4).thrust_n;
        assert!(
            (t - (1.625 * 0.25 - 12.5 * (0.1f64 / 0.3).tanh())).abs() < 1e-12,
            "{t}"
        );
    }

    #[test]
    fn speed_loop_on_eq57_converges() {
        let s = SpeedController::new(SurgeConfig::default());
        let (mut u, dt) = (0.0f64, 0.001);
        for _ in 0..(30.0 / dt) as usize {
            let x = s.thrust(u, 1.5).thrust_n;
            u += dt * (-0.052 * u * u.abs() + 0.032 * x);
        }
        assert!((u - 1.5).abs() < 0.01, "{u}");
    }

    /// RK4 on ẋ = A x + B u with u held over the step.
    fn rk4(m: &LinearModel, x: Vector3<f64>, u: f64, dt: f64) -> Vector3<f64> {
        let f = |x: Vector3<f64>| m.a * x + m.b * u;
        let k1 = f(x);
        let k2 = f(x + k1 * (dt / 2.0));
        let k3 = f(x + k2 * (dt / 2.0));
        let k4 = f(x + k3 * dt);
        x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
    }

    struct StepResult {
        overshoot: f64,
        max_input: f64,
        settled_err: f64,
    }

    fn heading_step(law: SmcLaw, m: &LinearModel, from_deg: f64, step_deg: f64) -> StepResult {
        let h = HeadingController::new(law, SteeringConfig::default());
        let dt = 0.001;
        let target = crate::angle::wrap_pi((from_deg + step_deg).to_radians());
        let mut x = Vector3::new(0.0, 0.0, from_deg.to_radians());
        let (mut over, mut umax, mut settled) = (f64::NEG_INFINITY, 0f64, 0f64);
        let n = (40.0 / dt) as usize;
        for i in 0..n {
            let err = crate::angle::angle_diff(target, x[2]);
            let u = h.rudder(x[0], x[1], err).rudder_rad;
            umax = umax.max(u.abs());
            x = rk4(m, x, u, dt);
            x[2] = crate::angle::wrap_pi(x[2]);
            // Progress past the target, in the direction of the step.
            over = over.max(-crate::angle::angle_diff(target, x[2]) * step_deg.signum());
            if i as f64 * dt > 20.0 {
                settled = settled.max(crate::angle::angle_diff(target, x[2]).abs());
            }
        }
        StepResult {
            overshoot: over.to_degrees(),
            max_input: umax.to_degrees(),
            settled_err: settled.to_degrees(),
        }
    }

    /// Closed loop on the Eq. 15 model: a 25° heading step overshoots by less than 2°, with the
    /// rudder within ±30°; also across the ±180° cut.
    #[test]
    fn heading_step_on_linear_model() {
        for iz in [INERTIA_SCALED, INERTIA_REMUS] {
            let m = steering(iz);
            for (name, g) in gains_for(iz) {
                for (from, step) in [
                    (100.0, 25.0),
                    (125.0, -25.0),
                    (170.0, 25.0),
                    (-170.0, -25.0),
                ] {
                    let r = heading_step(g.steering, &m, from, step);
                    println!(
                        "heading step Iz={iz} {name} {from}°{step:+}°: overshoot {:.3}°, max rudder {:.2}°, settled err {:.4}°",
                        r.overshoot, r.max_input, r.settled_err
                    );
                    // Designed for this model: under 2°. The published gains were designed
                    // on the dissertation's coefficients: held to its sea-trial 5°.
                    let bound = if name == "designed" { 2.0 } else { 5.0 };
                    assert!(
                        r.overshoot < bound,
                        "{name} {iz}: overshoot {}",
                        r.overshoot
                    );
                    assert!(r.max_input <= 30.0 + 1e-9);
                    assert!(r.settled_err < 0.1, "{name}: {}", r.settled_err);
                }
            }
        }
    }

    /// Closed loop on the Eq. 13 model with an ideal mass servo: 0 → 2.5 m, settled error under
    /// 0.1 m, mass within ±0.1 m, pitch within ±30°.
    #[test]
    fn depth_step_on_linear_model() {
        for iy in [INERTIA_SCALED, INERTIA_REMUS] {
            let m = diving(iy);
            for (name, g) in gains_for(iy) {
                let d = DepthController::new(g.diving, DivingConfig::default());
                let dt = 0.001;
                let mut x = Vector3::zeros();
                let (mut mass_max, mut pitch_max, mut settled, mut over) = (0f64, 0f64, 0f64, 0f64);
                let mut t_settle = f64::NAN;
                for i in 0..(120.0 / dt) as usize {
                    let t = i as f64 * dt;
                    let c = d.mass_position(x[0], x[1], x[2], 2.5, 0.0).mass_position_m;
                    mass_max = mass_max.max(c.abs());
                    x = rk4(&m, x, c, dt);
                    pitch_max = pitch_max.max(x[1].abs());
                    over = over.max(x[2] - 2.5);
                    let e = (x[2] - 2.5).abs();
                    if e > 0.1 {
                        t_settle = f64::NAN;
                    } else if t_settle.is_nan() {
                        t_settle = t;
                    }
                    if t > 60.0 {
                        settled = settled.max(e);
                    }
                }
                println!(
                    "depth step Iy={iy} {name}: settled err (t>60 s) {settled:.5} m, within 0.1 m from {t_settle:.1} s, overshoot {over:.4} m, max |mass| {mass_max:.3} m, max |pitch| {:.2}°",
                    pitch_max.to_degrees()
                );
                assert!(settled < 0.1, "{name}: {settled}");
                assert!(mass_max <= 0.1 + 1e-12);
                assert!(pitch_max < FRAC_PI_6);
            }
        }
    }

    /// The cascade of Fig. 5.3 on the Eq. 13 model: depth law at 100 Hz → desired mass
    /// position → mass servo at 500 Hz (SMC of Eq. 49 or PID) → motor force → the mass
    /// dynamics of Eq. 2 in this frame (ẍ_m = −g sin θ + F/m_m, stops at ±0.1 m) → x_m into
    /// Eq. 13.
    #[test]
    fn depth_step_with_the_mass_servo_in_the_loop() {
        use auv_mass_shifter::law::{MassControllerKind, MassShifterConfig, MassShifterServo};
        let m = diving(INERTIA_SCALED);
        for (name, g) in gains_for(INERTIA_SCALED) {
            for kind in [MassControllerKind::SlidingMode, MassControllerKind::Pid] {
                let d = DepthController::new(g.diving, DivingConfig::default());
                let mut servo = MassShifterServo::new(MassShifterConfig {
                    controller: kind,
                    ..MassShifterConfig::default()
                })
                .unwrap();
                let dt = 0.002;
                let (mut x, mut xm, mut vm, mut target) = (Vector3::zeros(), 0.0f64, 0.0f64, 0.0);
                let (mut mass_max, mut settled) = (0f64, 0f64);
                for i in 0..(120.0 / dt) as usize {
                    if i % 5 == 0 {
                        target = d.mass_position(x[0], x[1], x[2], 2.5, 0.0).mass_position_m;
                    }
                    let f = servo.update(target, xm, vm, x[1], dt).force_n;
                    vm += dt * (-9.81 * x[1].sin() + f / 2.5);
                    xm += dt * vm;
                    if xm.abs() >= 0.1 {
                        xm = xm.clamp(-0.1, 0.1);
                        vm = 0.0;
                    }
                    x = rk4(&m, x, xm, dt);
                    mass_max = mass_max.max(xm.abs());
                    if i as f64 * dt > 60.0 {
                        settled = settled.max((x[2] - 2.5).abs());
                    }
                }
                println!(
                    "depth step with {kind:?} servo, {name}: settled err {settled:.4} m, max |x_m| {mass_max:.4} m"
                );
                assert!(settled < 0.1, "{name} {kind:?}: {settled}");
                assert!(mass_max < 0.1, "{name} {kind:?} reached a stop: {mass_max}");
            }
        }
    }

    /// The heave-integral law's integral holds while its shaped reference is on its way to a
    /// new order, and runs again once the reference is on it: a vehicle 5 cm behind the
    /// moving reference does not wind up a climb it would go on asking for after the ramp.
    #[test]
    fn the_integral_holds_while_the_shaped_reference_moves() {
        use crate::gains::{ControlGains, HEAVE_POLES, VerticalModel, design_heave_integral};
        let heave = design_heave_integral(&VerticalModel::PLANT_1P5, HEAVE_POLES).unwrap();
        let config = DivingConfig::default();
        let mut d = DepthController::with_heave(ControlGains::published().diving, heave, config);
        let dt = 0.01;
        let step = |d: &mut DepthController, depth: f64, order: f64| {
            d.update(1.5, 0.0, 0.0, 0.0, depth, order, 0.0, dt)
        };
        for _ in 0..10 {
            step(&mut d, 2.0, 2.0);
        }
        // 5 cm deep of a reference on the order: the integral grows.
        let mut held = 0.0;
        for _ in 0..100 {
            held = step(&mut d, 2.05, 2.0).integral_m_s;
        }
        assert!((held - 0.05).abs() < 1e-3, "{held}");
        // Ordered to 3 m, the vehicle 5 cm above the moving reference: the integral holds.
        let mut moving_steps = 0;
        loop {
            let shaped = d.shaped_reference_m().unwrap();
            if (shaped - 3.0).abs() <= 0.01 {
                break;
            }
            let out = step(&mut d, shaped - 0.05, 3.0);
            assert!(out.mass_position_m.abs() < config.mass_limit_m, "{out:?}");
            if (d.shaped_reference_m().unwrap() - 3.0).abs() > 0.01 {
                assert_eq!(out.integral_m_s, held, "step {moving_steps}");
            }
            moving_steps += 1;
            assert!(moving_steps < 5000, "the reference never arrived");
        }
        assert!(moving_steps > 500, "{moving_steps}");
        // On the order again, the same 5 cm above it integrates.
        let mut after = held;
        for _ in 0..100 {
            after = step(&mut d, 2.95, 3.0).integral_m_s;
        }
        // (The reference creeps the last centimetre meanwhile: 4-5 cm over the second.)
        assert!(after < held - 0.04 && after > held - 0.051, "{after}");
    }

    /// A vehicle sinking below a constant order drags the shaped reference down with it (the
    /// reference restarts at the climb error limit above it): the two never meet, and the
    /// integral must still work on the error, or the law sits at what it held and the vehicle
    /// goes on sinking.
    #[test]
    fn a_sinking_vehicle_that_drags_the_shaped_reference_is_integrated_on() {
        use crate::gains::{ControlGains, HEAVE_POLES, VerticalModel, design_heave_integral};
        let heave = design_heave_integral(&VerticalModel::PLANT_1P5, HEAVE_POLES).unwrap();
        let config = DivingConfig::default();
        let mut d = DepthController::with_heave(ControlGains::published().diving, heave, config);
        let dt = 0.01;
        for _ in 0..10 {
            d.update(1.5, 0.0, 0.0, 0.0, 17.0, 17.0, 0.0, dt);
        }
        // Sinking at 5 cm/s from 17 to 17.5 m: the reference is dragged to 0.3 m above the
        // vehicle and stays off the order.
        for k in 0..1000 {
            let depth = (17.0 + 0.0005 * f64::from(k)).min(17.5);
            d.update(1.5, 0.0, 0.0, 0.0, depth, 17.0, 0.0, dt);
        }
        let shaped = d.shaped_reference_m().unwrap();
        assert!(
            (shaped - (17.5 - config.climb_error_limit_m)).abs() < 0.02,
            "dragged: {shaped}"
        );
        // Held there for 5 s: the integral works on the 0.3 m it is below, up to its limit
        // (2.0 m s with these gains). Held while dragged, it stayed at the 0.96 m s the
        // sinking had given it before the drag began.
        let mut integral = 0.0;
        for _ in 0..500 {
            integral = d
                .update(1.5, 0.0, 0.0, 0.0, 17.5, 17.0, 0.0, dt)
                .integral_m_s;
        }
        assert!(
            integral > 1.9,
            "the integral works on the dragged error: {integral}"
        );
    }

    /// A 20 m depth change: the depth-error clamp keeps the glide within ±30°.
    #[test]
    fn large_depth_step_respects_pitch_limit() {
        let m = diving(INERTIA_SCALED);
        let law = design_smc(&m.a, &m.b, DIVING_POLES).unwrap().law();
        let d = DepthController::new(law, DivingConfig::default());
        let mut x = Vector3::zeros();
        let mut pitch_max = 0f64;
        for _ in 0..(200.0 / 0.002) as usize {
            let c = d.mass_position(x[0], x[1], x[2], 20.0, 0.0).mass_position_m;
            x = rk4(&m, x, c, 0.002);
            pitch_max = pitch_max.max(x[1].abs());
        }
        assert!(pitch_max < FRAC_PI_6, "{}", pitch_max.to_degrees());
        assert!((x[2] - 20.0).abs() < 0.1, "{}", x[2]);
    }

    #[test]
    fn configs_validate() {
        assert!(SteeringConfig::default().validate().is_ok());
        assert!(DivingConfig::default().validate().is_ok());
        assert!(SurgeConfig::default().validate().is_ok());
        assert!(
            SteeringConfig {
                phi: 0.0,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            SurgeConfig {
                thrust_min_n: 1.0,
                ..Default::default()
            }
            .validate()
            .is_err()
        );
    }
}
