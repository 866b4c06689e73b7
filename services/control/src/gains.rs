//! The steering and diving laws: the dissertation's published gains (Eq. 45, Eq. 48) or gains
//! designed with [`crate::smc::design_smc`] from the plant's linearised models (Eq. 13, Eq. 15).
//!
//! # Sign conventions
//!
//! - Steering state `x = [v, r, ψ]` (sway m/s, yaw rate rad/s, heading rad), input the rudder
//!   angle δr in **this stack's convention: positive δr turns the bow to starboard** (increases
//!   ψ), as `ipc_types::control::Setpoint::rudder_rad` documents. For that convention the input
//!   column of Eq. 15 has `N_δ > 0`.
//! - The dissertation's Eq. 45 is written for the REMUS coefficients as published (Prestero
//!   2001), where `N_uuδr = −6.15 < 0`: there positive δr turns the bow to **port**. Its printed
//!   law `δR = −0.8 v + 0.682 r + 1.868 η tanh(S/φ)` is [`PUBLISHED_STEERING_EQ45`]; the preset
//!   [`ControlGains::published`] uses it with the input sign flipped
//!   ([`SmcLaw::negate_input`]): `δr = 0.8 v − 0.682 r − 1.868 η tanh(S/φ)`. Same closed loop,
//!   same surface.
//! - Diving state `x = [q, θ, z]` (pitch rate rad/s, pitch rad nose-up positive, depth m down
//!   positive), input the mass position `x_m` (m, positive forward, i.e. nose-down). Eq. 48
//!   is already in this convention (`M_xm = −W m_m/m < 0`) and is used as printed.

use crate::smc::{DesignError, SmcLaw, SmcLawN, design_smc, design_smc_n};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// A linear single-input model `ẋ = A x + B u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearModel {
    pub a: Matrix3<f64>,
    pub b: Vector3<f64>,
}

/// Eq. 45 exactly as printed (REMUS sign: positive δ turns the bow to port).
/// Poles (−1.4, −1.55, 0), `S = [0.056 0.477 0.877]`, `δR = −0.8 v + 0.682 r + 1.868 η tanh(S/φ)`.
pub const PUBLISHED_STEERING_EQ45: SmcLaw = SmcLaw {
    k: [0.8, -0.682, 0.0],
    s: [0.056, 0.477, 0.877],
    sb_inv: -1.868,
};

/// Eq. 48 exactly as printed. Poles (−0.6, −0.5, 0), `S = [0.667 0.7337 −0.1297]`,
/// `x_m_d = 0.067 q − 0.098 θ + 0.3637 η tanh(S/φ)`.
pub const PUBLISHED_DIVING_EQ48: SmcLaw = SmcLaw {
    k: [-0.067, 0.098, 0.0],
    s: [0.667, 0.7337, -0.1297],
    sb_inv: -0.3637,
};

/// Sliding poles of Eq. 45.
pub const STEERING_POLES: [f64; 3] = [-1.4, -1.55, 0.0];
/// Sliding poles of Eq. 48.
pub const DIVING_POLES: [f64; 3] = [-0.6, -0.5, 0.0];

/// Which steering/diving gains the autopilot uses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainPreset {
    /// Eq. 45 (sign-converted, see the module docs) and Eq. 48.
    #[default]
    Published,
    /// Designed from the plant's linearised models with the configured poles.
    Designed,
}

/// The two model-based laws.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlGains {
    /// Heading: `x = [v, r, ψ]` → rudder (rad, positive bow to starboard).
    pub steering: SmcLaw,
    /// Depth: `x = [q, θ, z]` → desired mass position (m, positive forward).
    pub diving: SmcLaw,
}

impl ControlGains {
    /// The dissertation's Eq. 45 (input sign converted to positive-bow-to-starboard) and Eq. 48.
    pub const fn published() -> Self {
        Self {
            steering: SmcLaw {
                k: [
                    -PUBLISHED_STEERING_EQ45.k[0],
                    -PUBLISHED_STEERING_EQ45.k[1],
                    -PUBLISHED_STEERING_EQ45.k[2],
                ],
                s: PUBLISHED_STEERING_EQ45.s,
                sb_inv: -PUBLISHED_STEERING_EQ45.sb_inv,
            },
            diving: PUBLISHED_DIVING_EQ48,
        }
    }

    /// Designs both laws (Eq. 34-44) from the linearised steering (Eq. 15, `x = [v r ψ]`, input
    /// δr) and diving (Eq. 13, `x = [q θ z]`, input `x_m`) models.
    ///
    /// The steering model may take δr in either sign: the returned law is always for positive
    /// = bow to starboard. The sign of B's yaw-rate entry decides (`N_δ/(I_z − N_ṙ)` > 0: positive
    /// δr turns the bow to starboard; < 0, the REMUS sign, e.g. `auv_sim`'s
    /// `linearised_steering`: the law's input is negated). Same surface either way.
    pub fn designed(
        steering: &LinearModel,
        steering_poles: [f64; 3],
        diving: &LinearModel,
        diving_poles: [f64; 3],
    ) -> Result<Self, DesignError> {
        let s = design_smc(&steering.a, &steering.b, steering_poles)?;
        let d = design_smc(&diving.a, &diving.b, diving_poles)?;
        let steering_law = if steering.b[1] < 0.0 {
            s.law().negate_input()
        } else {
            s.law()
        };
        Ok(Self {
            steering: steering_law,
            diving: d.law(),
        })
    }
}

impl Default for ControlGains {
    fn default() -> Self {
        Self::published()
    }
}

/// The plant's vertical plane linearised about trimmed straight flight, `ẋ = A x + B x_m` on
/// `x = [w, q, θ, z]` (heave velocity, pitch rate, pitch, depth), input the mass position:
/// what Eq. 13 leaves out. With the REMUS coefficients the heave velocity matters: the Munk
/// moment `M_uw u w` makes the pitch/heave pair unstable above about 0.56 m/s, and the lift
/// that carries the vehicle's excess buoyancy comes with an angle of attack whose Munk moment
/// the mass must hold (docs/vehicle-model.md §5, docs/control.md). `auv-sim linearise` prints
/// it (`[models] vertical_a`, `vertical_b`) by trimming and differentiating the nonlinear plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerticalModel {
    pub a: [[f64; 4]; 4],
    pub b: [f64; 4],
}

impl VerticalModel {
    /// The shipped plant (`configs/vehicle.toml`) at 1.5 m/s: `auv-sim linearise --speed 1.5`
    /// (trim: w −0.0327 m/s, θ −1.25°, x_m −0.043 m). The default when no `[models]` table
    /// gives one.
    pub const PLANT_1P5: Self = Self {
        a: [
            [-0.878388, 0.600192, 0.017161, 0.0],
            [3.620935, -0.389233, -0.580980, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.999734, 0.0, -1.500311, 0.0],
        ],
        b: [0.071460, -2.350403, 0.0, 0.0],
    };

    /// The model with the integral of the depth error appended, `x = [w, q, θ, z, ∫z̃ dt]`: the
    /// state the heave-integral law is designed on.
    pub fn augmented(&self) -> ([[f64; 5]; 5], [f64; 5]) {
        let mut a = [[0.0; 5]; 5];
        let mut b = [0.0; 5];
        for i in 0..4 {
            a[i][..4].copy_from_slice(&self.a[i]);
            b[i] = self.b[i];
        }
        a[4][3] = 1.0;
        (a, b)
    }
}

/// Sliding poles of the heave-integral depth law (four on the surface, one zero): chosen on
/// [`VerticalModel::PLANT_1P5`] so that, with the reaching rate η/φ = 2 s⁻¹ and a 0.25 s mass
/// servo lag, every closed-loop mode is damped between 0.5 and 2 m/s (docs/control.md).
pub const HEAVE_POLES: [f64; 5] = [-0.6, -0.5, -0.4, -0.3, 0.0];

/// The heave-integral depth law: Eq. 34-44 on the augmented vertical model, input `x_m`.
pub fn design_heave_integral(
    model: &VerticalModel,
    poles: [f64; 5],
) -> Result<SmcLawN<5>, DesignError> {
    let (a, b) = model.augmented();
    design_smc_n(&a, &b, poles)
}

/// Models built from the REMUS coefficients of `vehicle-model.md` with this vehicle's mass
/// properties, for the tests (the plant crate exposes its own).
#[cfg(test)]
pub(crate) mod test_models {
    use super::LinearModel;
    use nalgebra::{Matrix3, Vector3};

    pub const G: f64 = 9.81;
    pub const MASS_KG: f64 = 31.5;
    pub const MOVING_MASS_KG: f64 = 2.5;
    pub const ZG_M: f64 = 0.0196;
    pub const U_MPS: f64 = 1.543;
    /// REMUS `Iyy = Izz = 3.45 kg m²` scaled by m L² to 31.5 kg and 1.67 m
    /// (3.45 · 31.5/30.48 · (1.67/1.33)² = 5.621 kg m², the plant's `configs/vehicle.toml`).
    pub const INERTIA_SCALED: f64 = 5.621;
    /// REMUS' own value, to check the designs are not tuned to one inertia.
    pub const INERTIA_REMUS: f64 = 3.45;

    /// Eq. 13: x = [q, θ, z], input x_m (m, positive forward).
    pub fn diving(iy: f64) -> LinearModel {
        let w = MASS_KG * G;
        let m_qdot = -4.88;
        let m_q = U_MPS * -2.00; // U Muq
        let m_xm = -w * MOVING_MASS_KG / MASS_KG;
        let d = iy - m_qdot;
        LinearModel {
            a: Matrix3::new(m_q / d, -w * ZG_M / d, 0.0, 1.0, 0.0, 0.0, 0.0, -U_MPS, 0.0),
            b: Vector3::new(m_xm / d, 0.0, 0.0),
        }
    }

    /// Eq. 15 with the REMUS sign of δr (positive turns the bow to port: N_δ = U² Nuudr < 0).
    pub fn steering_remus_sign(iz: f64) -> LinearModel {
        let u = U_MPS;
        let (y_vdot, y_rdot, n_vdot, n_rdot) = (-35.5, 1.93, 1.93, -4.88);
        let mass = Matrix3::new(
            MASS_KG - y_vdot,
            -y_rdot,
            0.0,
            -n_vdot,
            iz - n_rdot,
            0.0,
            0.0,
            0.0,
            1.0,
        );
        let rhs = Matrix3::new(
            u * -28.6,
            u * 5.22 - MASS_KG * u,
            0.0,
            u * -24.0,
            u * -2.00,
            0.0,
            0.0,
            1.0,
            0.0,
        );
        let input = Vector3::new(u * u * 9.64, u * u * -6.15, 0.0);
        let m_inv = mass.try_inverse().unwrap();
        LinearModel {
            a: m_inv * rhs,
            b: m_inv * input,
        }
    }

    /// Eq. 15 in this stack's convention (positive δr turns the bow to starboard).
    pub fn steering(iz: f64) -> LinearModel {
        let m = steering_remus_sign(iz);
        LinearModel { a: m.a, b: -m.b }
    }

    /// Eq. 15 plus the REMUS quadratic terms Yvv v|v|, Yrr r|r|, Nvv v|v|, Nrr r|r| (the linear
    /// model is open-loop unstable in yaw — N_v = U Nuv dominates — and diverges once the
    /// rudder saturates for long; the quadratic damping bounds it as in the nonlinear plant).
    /// Returns (v̇, ṙ) for δr in this stack's convention.
    pub fn sway_yaw_with_quadratic_damping(iz: f64, v: f64, r: f64, rudder_rad: f64) -> (f64, f64) {
        let u = U_MPS;
        let (y_vdot, y_rdot, n_vdot, n_rdot) = (-35.5, 1.93, 1.93, -4.88);
        let mass = nalgebra::Matrix2::new(MASS_KG - y_vdot, -y_rdot, -n_vdot, iz - n_rdot);
        let f_y = u * -28.6 * v + (u * 5.22 - MASS_KG * u) * r - 131.0 * v * v.abs()
            + 0.632 * r * r.abs()
            - u * u * 9.64 * rudder_rad;
        let f_n = u * -24.0 * v + u * -2.00 * r
            - 3.18 * v * v.abs()
            - 94.0 * r * r.abs()
            - u * u * -6.15 * rudder_rad;
        let d = mass.try_inverse().unwrap() * nalgebra::Vector2::new(f_y, f_n);
        (d[0], d[1])
    }
}

#[cfg(test)]
mod tests {
    use super::test_models::*;
    use super::*;

    fn fmt(v: &[f64; 3]) -> String {
        format!("[{:.4} {:.4} {:.4}]", v[0], v[1], v[2])
    }

    /// Prints a designed law beside the printed form: `output = k₀ x₀ + k₁ x₁ + η tanh(S/φ)`.
    fn print_law(name: &str, output: &str, states: [&str; 2], law: &crate::smc::SmcLaw) {
        println!(
            "{name}: S={} k={} (SB)^-1={:.4} printed: {output} = {:.4} {} {:+.4} {} {:+.4} η tanh(S/φ)",
            fmt(&law.s),
            fmt(&law.k),
            law.sb_inv,
            -law.k[0],
            states[0],
            -law.k[1],
            states[1],
            law.switching_gain()
        );
    }

    /// Diving: with A's structure (rows [a11 a12 0], [1 0 0], [0 −U 0]) the zero-eigenvalue
    /// surface depends on the poles and U only: S ∝ [1, −(p1+p2), −p1 p2 / U]. That is
    /// Eq. 48's S to the printed digits, whatever the coefficients.
    #[test]
    fn designed_diving_surface_reproduces_eq48() {
        for iy in [INERTIA_SCALED, INERTIA_REMUS] {
            let d = design_smc(&diving(iy).a, &diving(iy).b, DIVING_POLES).unwrap();
            let law = d.law();
            print_law(&format!("diving Iy={iy}"), "x_m_d", ["q", "θ"], &law);
            for (a, b) in law.s.iter().zip(PUBLISHED_DIVING_EQ48.s) {
                assert!(
                    (a - b).abs() < 5e-4,
                    "S {:?} vs {:?}",
                    law.s,
                    PUBLISHED_DIVING_EQ48.s
                );
            }
            // Signs of the printed law: +q, −θ, +η tanh.
            assert!(law.k[0] < 0.0 && law.k[1] > 0.0 && law.k[2].abs() < 1e-12);
            assert!(law.switching_gain() > 0.0);
        }
    }

    /// Steering: same structure and signs as Eq. 45 (S all positive, dominated by ψ then r,
    /// −k x = (−) v (+) r, no ψ term, positive coefficient on η tanh in the REMUS sign).
    #[test]
    fn designed_steering_surface_has_eq45_structure() {
        for iz in [INERTIA_SCALED, INERTIA_REMUS] {
            let m = steering_remus_sign(iz);
            let d = design_smc(&m.a, &m.b, STEERING_POLES).unwrap();
            let law = d.law();
            let name = format!("steering Iz={iz} (REMUS sign)");
            print_law(&name, "δR", ["v", "r"], &law);
            let s = law.s;
            assert!(s.iter().all(|v| *v > 0.0), "{s:?}");
            assert!(s[2] > s[1] && s[1] > s[0]);
            assert!((s[2] - 0.877).abs() < 0.1 && (s[1] - 0.477).abs() < 0.15);
            assert!(law.k[0] > 0.0 && law.k[1] < 0.0 && law.k[2].abs() < 1e-12);
            assert!(law.switching_gain() > 0.0);
            // In this stack's sign the surface is the same and the gains flip.
            let plant = steering(iz);
            let dp = design_smc(&plant.a, &plant.b, STEERING_POLES)
                .unwrap()
                .law();
            for i in 0..3 {
                assert!((dp.s[i] - law.s[i]).abs() < 1e-12);
                assert!((dp.k[i] + law.k[i]).abs() < 1e-9);
            }
            assert!((dp.sb_inv + law.sb_inv).abs() < 1e-9);
        }
    }

    #[test]
    fn published_preset_is_eq45_with_the_input_negated() {
        let p = ControlGains::published();
        assert_eq!(p.steering, PUBLISHED_STEERING_EQ45.negate_input());
        assert_eq!(p.diving, PUBLISHED_DIVING_EQ48);
        // The printed surfaces are unit vectors.
        for s in [PUBLISHED_STEERING_EQ45.s, PUBLISHED_DIVING_EQ48.s] {
            let n = s.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-3, "{n}");
        }
        let d = ControlGains::designed(
            &steering(INERTIA_SCALED),
            STEERING_POLES,
            &diving(INERTIA_SCALED),
            DIVING_POLES,
        )
        .unwrap();
        assert!(d.steering.is_valid() && d.diving.is_valid());
        // A model in the REMUS sign (as the plant's `linearised_steering` gives it) yields the
        // same bow-to-starboard law.
        let r = ControlGains::designed(
            &steering_remus_sign(INERTIA_SCALED),
            STEERING_POLES,
            &diving(INERTIA_SCALED),
            DIVING_POLES,
        )
        .unwrap();
        for i in 0..3 {
            assert!((r.steering.k[i] - d.steering.k[i]).abs() < 1e-9);
            assert!((r.steering.s[i] - d.steering.s[i]).abs() < 1e-12);
        }
        assert!((r.steering.sb_inv - d.steering.sb_inv).abs() < 1e-9);
        // Bow-to-starboard law: positive error → positive rudder → switching gain negative.
        assert!(d.steering.sb_inv > 0.0 && ControlGains::published().steering.sb_inv > 0.0);
    }

    #[test]
    fn the_heave_integral_law_stabilises_the_plant_model() {
        let law = design_heave_integral(&VerticalModel::PLANT_1P5, HEAVE_POLES).unwrap();
        println!(
            "heave-integral law: k {:?} S {:?} (SB)^-1 {:.4}",
            law.k, law.s, law.sb_inv
        );
        // Inside the boundary layer the law is u = −(k + (SB)⁻¹ (η/φ) S) x: the closed loop
        // has the four sliding poles and −η/φ.
        let (a, b) = VerticalModel::PLANT_1P5.augmented();
        let lam = 2.0;
        let am = nalgebra::SMatrix::<f64, 5, 5>::from_fn(|i, j| {
            a[i][j] - b[i] * (law.k[j] + law.sb_inv * lam * law.s[j])
        });
        let mut eig: Vec<f64> = am.complex_eigenvalues().iter().map(|c| c.re).collect();
        eig.sort_by(f64::total_cmp);
        let mut expect = vec![-lam, -0.6, -0.5, -0.4, -0.3];
        expect.sort_by(f64::total_cmp);
        for (e, p) in eig.iter().zip(&expect) {
            assert!((e - p).abs() < 1e-6, "{eig:?}");
        }
        // Heave feedback: w > 0 (nose-up Munk moment) → mass forward.
        let gain_w = -(law.k[0] + law.sb_inv * lam * law.s[0]);
        assert!(gain_w > 0.5, "{gain_w}");
        // Deeper than the reference → mass aft (nose up).
        assert!(law.k[3] + law.sb_inv * lam * law.s[3] > 0.0);
    }

    /// The plant's own linearised matrices at U = 1.543 m/s, as printed in docs/vehicle-model.md
    /// (§5), match the models built here.
    #[test]
    fn test_models_match_the_plant_documentation() {
        let d = diving(INERTIA_SCALED);
        let s = steering_remus_sign(INERTIA_SCALED);
        let close = |a: f64, b: f64| (a - b).abs() < 2e-4;
        assert!(close(d.a[(0, 0)], -0.29388) && close(d.a[(0, 1)], -0.57677));
        assert!(close(d.b[0], -2.33549));
        assert!(close(s.a[(0, 0)], -0.76428) && close(s.a[(0, 1)], -0.61696));
        assert!(close(s.a[(1, 0)], -3.66699) && close(s.a[(1, 1)], -0.40727));
        assert!(close(s.b[0], 0.30400) && close(s.b[1], -1.33849));
    }
}
