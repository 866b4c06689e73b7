//! Vehicle parameters: this vehicle's mass properties (the drop weight's included), the REMUS 100
//! hydrodynamic coefficients (Prestero 2001) of the dissertation's Eq. 9, the actuators, the
//! water, the surface model and the integration rate. Loaded from `configs/vehicle.toml`;
//! [`VehicleParams::default`] is the shipped file (a test keeps the two equal). Every value, its
//! unit and its source is in `docs/vehicle-model.md`.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::Deserialize;

/// Why a parameter set was refused. Every variant names the field (a dotted TOML path such as
/// `mass_shifter.stroke_m`) where one is known.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("cannot read vehicle parameters {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed, has a field of the wrong type, misses a field or has an unknown one.
    #[error("vehicle parameters: {}{message}", at(field))]
    Parse { field: String, message: String },
    /// A value parsed but is not physical (negative mass, stroke <= 0, ...).
    #[error("vehicle parameters: {}{reason}", at(field))]
    Invalid { field: String, reason: String },
}

/// Everything the plant needs to know about the vehicle and its water.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    pub rigid_body: RigidBody,
    pub hydrodynamics: Hydrodynamics,
    pub mass_shifter: MassShifter,
    pub drop_weight: DropWeight,
    pub rudder: Rudder,
    pub thruster: Thruster,
    pub water: Water,
    pub surface: Surface,
    pub integration: Integration,
}

/// Mass properties of the whole vehicle (moving mass included, at the centre of its stroke; drop
/// weight attached).
/// The body origin is the centre of buoyancy (CB), as in the dissertation's Eq. 8, so the CB
/// offsets `x_b, y_b, z_b` of Eq. 10 are zero by construction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBody {
    /// Total mass `m` including the moving mass and the drop weight (kg).
    pub mass_kg: f64,
    /// Hull length (m); the surface model spreads the buoyancy over it, centred on the CB.
    pub length_m: f64,
    /// Hull diameter (m); the surface model's cylinder.
    pub diameter_m: f64,
    /// Gravitational acceleration `g` (m/s²); the weight is `W = m g` (`(m - m_d) g` once the
    /// drop weight is released).
    pub gravity_mps2: f64,
    /// Buoyancy `B` when fully submerged (N). Slightly more than `W`: the vehicle floats.
    pub buoyancy_n: f64,
    /// Principal moments of inertia `[Ixx, Iyy, Izz]` about the CB, moving mass at the centre of
    /// its stroke, drop weight attached (kg m²). Products of inertia are zero there.
    pub inertia_kg_m2: [f64; 3],
    /// Centre of gravity relative to the CB, moving mass at the centre of its stroke, drop weight
    /// attached: `[x_g0, y_g0, z_g0]` (m). Eq. 12 adds `m_m x_m / m` to `x_g0`.
    pub cg_body_m: [f64; 3],
    /// The GPS antenna, a point on top of the hull, in body axes from the CB (m).
    pub gps_antenna_body_m: [f64; 3],
}

/// The hydrodynamic coefficients of the dissertation's Eq. 9 (Prestero's notation, SI units).
/// Naming: `x_uu` is `X_{u|u|}`, `x_udot` is `X_{u̇}`, `y_uudr` is `Y_{uuδr}`, and so on. The
/// quadratic drag terms multiply `a|a|` (`x_uu`, `y_vv`, `y_rr`, `z_ww`, `z_qq`, `k_pp`, `m_ww`,
/// `m_qq`, `n_vv`, `n_rr`); `x_qq`, `x_rr` multiply `q²`, `r²` (added-mass terms). There are no
/// stern planes on this vehicle, so Prestero's `uuδs` terms are absent (zero).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hydrodynamics {
    /// kg/m
    pub x_uu: f64,
    /// kg
    pub x_udot: f64,
    /// kg/rad
    pub x_wq: f64,
    /// kg m/rad²
    pub x_qq: f64,
    /// kg/rad
    pub x_vr: f64,
    /// kg m/rad²
    pub x_rr: f64,
    /// kg/m
    pub y_vv: f64,
    /// kg m/rad²
    pub y_rr: f64,
    /// kg
    pub y_vdot: f64,
    /// kg m/rad
    pub y_rdot: f64,
    /// kg/rad
    pub y_ur: f64,
    /// kg/rad
    pub y_wp: f64,
    /// kg m/rad²
    pub y_pq: f64,
    /// kg/m
    pub y_uv: f64,
    /// kg/(m rad)
    pub y_uudr: f64,
    /// kg/m
    pub z_ww: f64,
    /// kg m/rad²
    pub z_qq: f64,
    /// kg
    pub z_wdot: f64,
    /// kg m/rad
    pub z_qdot: f64,
    /// kg/rad
    pub z_uq: f64,
    /// kg/rad
    pub z_vp: f64,
    /// kg m/rad²
    pub z_rp: f64,
    /// kg/m
    pub z_uw: f64,
    /// kg m²/rad²
    pub k_pp: f64,
    /// kg m²/rad
    pub k_pdot: f64,
    /// kg
    pub m_ww: f64,
    /// kg m²/rad²
    pub m_qq: f64,
    /// kg m
    pub m_wdot: f64,
    /// kg m²/rad
    pub m_qdot: f64,
    /// kg m/rad
    pub m_uq: f64,
    /// kg m/rad
    pub m_vp: f64,
    /// kg m²/rad²
    pub m_rp: f64,
    /// kg
    pub m_uw: f64,
    /// kg
    pub n_vv: f64,
    /// kg m²/rad²
    pub n_rr: f64,
    /// kg m
    pub n_vdot: f64,
    /// kg m²/rad
    pub n_rdot: f64,
    /// kg m/rad
    pub n_ur: f64,
    /// kg m/rad
    pub n_wp: f64,
    /// kg m²/rad²
    pub n_pq: f64,
    /// kg
    pub n_uv: f64,
    /// kg/rad
    pub n_uudr: f64,
}

/// The mass shifter (dissertation §2.1.2 and Eq. 1): a mass on a linear guide along body x.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassShifter {
    /// Moving mass `m_m` (kg); part of `rigid_body.mass_kg`.
    pub mass_kg: f64,
    /// Half stroke (m): `x_m` stays in `[-stroke_m, +stroke_m]`.
    pub stroke_m: f64,
    /// Body position of the moving mass at `x_m = 0` (centre of stroke), from the CB (m).
    pub track_body_m: [f64; 3],
    /// Coulomb (dry) friction of the guide, also the breakaway force (N).
    pub coulomb_friction_n: f64,
    /// Viscous friction of the guide (N s/m).
    pub viscous_friction_n_s_per_m: f64,
    /// Largest motor force `|F_m|` (N); commands beyond it are clipped.
    pub max_motor_force_n: f64,
}

/// The drop weight: a lead weight hung under the hull that the hull monitor lets go on command
/// (for good), so that the vehicle rises even with the mass shifter stuck forward. A point mass;
/// part of `rigid_body.mass_kg` (and of its CG and inertia) while attached; its volume is
/// neglected, so the buoyancy does not change when it drops. `mass_kg = 0`: no drop weight.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropWeight {
    /// Mass `m_d` (kg); part of `rigid_body.mass_kg` while attached.
    pub mass_kg: f64,
    /// Where it hangs, `r_d`, in body axes from the CB (m).
    pub position_body_m: [f64; 3],
}

/// Whether the drop weight is still on the vehicle: the plant's mass, weight, CG, inertia and mass
/// matrix depend on it ([`VehicleParams::mass_kg`] and the methods beside it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DropWeightState {
    /// On the vehicle, as launched: `rigid_body` describes the vehicle as it is.
    #[default]
    Attached,
    /// Let go: the vehicle is `rigid_body` less the point mass `drop_weight.mass_kg` at
    /// `drop_weight.position_body_m`.
    Released,
}

/// The rudder behind the propeller, driven by an RX-28 servo through links.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rudder {
    /// Mechanical stop `|δr|` (rad).
    pub max_angle_rad: f64,
    /// Servo slew rate limit (rad/s).
    pub max_rate_rad_s: f64,
}

/// The ducted thruster.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thruster {
    /// Largest forward thrust (N).
    pub max_forward_n: f64,
    /// Largest reverse thrust, as a magnitude (N).
    pub max_reverse_n: f64,
    /// First-order lag of thrust behind its command (s).
    pub time_constant_s: f64,
    /// Roll moment per newton of thrust, `K_prop / X_prop` (N m per N).
    pub roll_moment_nm_per_n: f64,
}

/// The water the vehicle is in.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Water {
    /// Constant, uniform current over the ground, NED (m/s); the down component must be 0.
    pub current_ned_mps: [f64; 3],
}

/// The surface model: buoyancy and heave damping of a cylinder crossing the waterline.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Surface {
    /// Number of slices the hull is cut into along its length.
    pub slice_count: u32,
    /// Linear heave damping at the waterline when the whole length is cut at its widest
    /// (N s/m); each slice gets its share times its waterline width over the diameter.
    pub heave_damping_n_s_per_m: f64,
}

/// How fast the simulator steps the plant.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Integration {
    /// Plant step rate (Hz): one RK4 step per period.
    pub rate_hz: f64,
}

impl Default for VehicleParams {
    /// The shipped `configs/vehicle.toml`.
    fn default() -> Self {
        Self {
            rigid_body: RigidBody {
                mass_kg: 31.5,
                length_m: 1.67,
                diameter_m: 0.18,
                gravity_mps2: 9.81,
                buoyancy_n: 310.56,
                inertia_kg_m2: [0.1625, 5.621, 5.621],
                cg_body_m: [0.0, 0.0, 0.0196],
                gps_antenna_body_m: [0.25, 0.0, -0.14],
            },
            hydrodynamics: Hydrodynamics {
                x_uu: -1.62,
                x_udot: -0.93,
                x_wq: -35.5,
                x_qq: -1.93,
                x_vr: 35.5,
                x_rr: -1.93,
                y_vv: -131.0,
                y_rr: 0.632,
                y_vdot: -35.5,
                y_rdot: 1.93,
                y_ur: 5.22,
                y_wp: 35.5,
                y_pq: 1.93,
                y_uv: -28.6,
                y_uudr: 9.64,
                z_ww: -131.0,
                z_qq: -0.632,
                z_wdot: -35.5,
                z_qdot: -1.93,
                z_uq: -5.22,
                z_vp: -35.5,
                z_rp: 1.93,
                z_uw: -28.6,
                k_pp: -0.130,
                k_pdot: -0.0704,
                m_ww: 3.18,
                m_qq: -94.0,
                m_wdot: -1.93,
                m_qdot: -4.88,
                m_uq: -2.00,
                m_vp: -1.93,
                m_rp: 4.86,
                m_uw: 24.0,
                n_vv: -3.18,
                n_rr: -94.0,
                n_vdot: 1.93,
                n_rdot: -4.88,
                n_ur: -2.00,
                n_wp: -1.93,
                n_pq: -4.86,
                n_uv: -24.0,
                n_uudr: -6.15,
            },
            mass_shifter: MassShifter {
                mass_kg: 2.5,
                stroke_m: 0.1,
                track_body_m: [0.0, 0.0, 0.0],
                coulomb_friction_n: 1.0,
                viscous_friction_n_s_per_m: 5.0,
                max_motor_force_n: 50.0,
            },
            drop_weight: DropWeight {
                mass_kg: 1.0,
                position_body_m: [0.0, 0.0, 0.08],
            },
            rudder: Rudder {
                max_angle_rad: std::f64::consts::FRAC_PI_6,
                max_rate_rad_s: 3.5,
            },
            thruster: Thruster {
                max_forward_n: 36.28,
                max_reverse_n: 18.0,
                time_constant_s: 0.15,
                roll_moment_nm_per_n: -0.1407,
            },
            water: Water {
                current_ned_mps: [0.0, 0.0, 0.0],
            },
            surface: Surface {
                slice_count: 16,
                heave_damping_n_s_per_m: 400.0,
            },
            integration: Integration { rate_hz: 1000.0 },
        }
    }
}

impl VehicleParams {
    /// Parses and validates a TOML document. A wrong type, a missing or unknown field, or an
    /// unphysical value is an error naming the field by its dotted path.
    pub fn from_toml_str(text: &str) -> Result<Self, ParamsError> {
        let params: Self =
            auv_runtime::config::parse_toml(text).map_err(|e| ParamsError::Parse {
                field: e.path_text,
                message: at_line(e.line, e.message),
            })?;
        params.validate()?;
        Ok(params)
    }

    /// Reads, parses and validates a TOML file (see [`Self::from_toml_str`]).
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The mass that has left the vehicle (kg): `m_d` once released, 0 while attached.
    fn dropped_mass_kg(&self, drop_weight: DropWeightState) -> f64 {
        match drop_weight {
            DropWeightState::Attached => 0.0,
            DropWeightState::Released => self.drop_weight.mass_kg,
        }
    }

    /// Total mass (kg): `m` with the drop weight attached, `m - m_d` once it is released.
    pub fn mass_kg(&self, drop_weight: DropWeightState) -> f64 {
        match drop_weight {
            DropWeightState::Attached => self.rigid_body.mass_kg,
            DropWeightState::Released => self.rigid_body.mass_kg - self.drop_weight.mass_kg,
        }
    }

    /// Weight `W = m g` of Eq. 10 (N), with `m` of [`Self::mass_kg`]: `(m - m_d) g` once the drop
    /// weight is released.
    pub fn weight_n(&self, drop_weight: DropWeightState) -> f64 {
        self.mass_kg(drop_weight) * self.rigid_body.gravity_mps2
    }

    /// Step period for the configured rate (s).
    pub fn dt_s(&self) -> f64 {
        1.0 / self.integration.rate_hz
    }

    /// Centre of gravity `r_g` relative to the CB with the moving mass at `x_m` (m): Eq. 12 with
    /// the fixed part's offset `x_g0`, `r_g = r_g0 + (m_m x_m / m) e_x`; once the drop weight is
    /// released, the point mass `m_d` at `r_d` taken out of it,
    /// `r_g' = (m r_g - m_d r_d) / (m - m_d)`.
    pub fn cg_body_m(&self, mass_position_m: f64, drop_weight: DropWeightState) -> [f64; 3] {
        let [x, y, z] = self.rigid_body.cg_body_m;
        let shift = self.mass_shifter.mass_kg * mass_position_m / self.rigid_body.mass_kg;
        let attached = [x + shift, y, z];
        let dropped_kg = self.dropped_mass_kg(drop_weight);
        if dropped_kg == 0.0 {
            return attached;
        }
        let m = self.rigid_body.mass_kg;
        let r_d = self.drop_weight.position_body_m;
        std::array::from_fn(|i| (m * attached[i] - dropped_kg * r_d[i]) / (m - dropped_kg))
    }

    /// Inertia tensor about the CB (the `I_o` of Eq. 8) with the moving mass at `x_m`: the shipped
    /// principal moments plus the parallel-axis change of the point mass `m_m` moved from the
    /// centre of its stroke `r_0` to `r_0 + x_m e_x`, i.e.
    /// `I(x_m) = I_0 + m_m (S(r_0)S(r_0) - S(r)S(r))`; with the track on the axis that is
    /// `+m_m x_m²` on `Iyy` and `Izz`. Once the drop weight is released, its point-mass inertia
    /// about the CB, `m_d (|r_d|² 1 - r_d r_dᵀ)`, is taken off (kg m²).
    pub fn inertia_body_kg_m2(
        &self,
        mass_position_m: f64,
        drop_weight: DropWeightState,
    ) -> Matrix3<f64> {
        let [ixx, iyy, izz] = self.rigid_body.inertia_kg_m2;
        let i0 = Matrix3::from_diagonal(&Vector3::new(ixx, iyy, izz));
        let r0 = Vector3::from(self.mass_shifter.track_body_m);
        let r = r0 + Vector3::new(mass_position_m, 0.0, 0.0);
        let moving_kg = self.mass_shifter.mass_kg;
        let attached =
            i0 + point_mass_inertia_kg_m2(moving_kg, &r) - point_mass_inertia_kg_m2(moving_kg, &r0);
        let dropped_kg = self.dropped_mass_kg(drop_weight);
        if dropped_kg == 0.0 {
            return attached;
        }
        let r_d = Vector3::from(self.drop_weight.position_body_m);
        attached - point_mass_inertia_kg_m2(dropped_kg, &r_d)
    }

    /// The 6x6 mass matrix `M = M_RB(x_m) + M_A` of Eq. 8 and 9 on `ν = [u v w p q r]`, moving
    /// mass locked at `x_m`: rigid body with the CG coupling `[[m 1, -m S(r_g)], [m S(r_g), I]]`
    /// (`m`, `r_g`, `I` of [`Self::mass_kg`], [`Self::cg_body_m`], [`Self::inertia_body_kg_m2`]:
    /// without the drop weight once it is released) plus added mass `M_A = -[X_u̇ .. N_ṙ]` (the
    /// `Y_ṙ`, `N_v̇`, `Z_q̇`, `M_ẇ` couplings included; the same either way, the weight's volume
    /// being neglected).
    pub fn mass_matrix(&self, mass_position_m: f64, drop_weight: DropWeightState) -> Matrix6<f64> {
        let rg = Vector3::from(self.cg_body_m(mass_position_m, drop_weight));
        let inertia = self.inertia_body_kg_m2(mass_position_m, drop_weight);
        let mut mm =
            super::rigid_body::rigid_body_mass_matrix(self.mass_kg(drop_weight), &rg, &inertia);
        let h = &self.hydrodynamics;
        mm[(0, 0)] -= h.x_udot;
        mm[(1, 1)] -= h.y_vdot;
        mm[(1, 5)] -= h.y_rdot;
        mm[(2, 2)] -= h.z_wdot;
        mm[(2, 4)] -= h.z_qdot;
        mm[(3, 3)] -= h.k_pdot;
        mm[(4, 2)] -= h.m_wdot;
        mm[(4, 4)] -= h.m_qdot;
        mm[(5, 1)] -= h.n_vdot;
        mm[(5, 5)] -= h.n_rdot;
        mm
    }

    /// Checks every value; the error names the first bad field.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let rb = &self.rigid_body;
        positive("rigid_body.mass_kg", rb.mass_kg)?;
        if rb.mass_kg > MAX_MASS_KG {
            return invalid(
                "rigid_body.mass_kg",
                &format!("is {}; must be at most {MAX_MASS_KG} kg", rb.mass_kg),
            );
        }
        positive("rigid_body.length_m", rb.length_m)?;
        positive("rigid_body.diameter_m", rb.diameter_m)?;
        positive("rigid_body.gravity_mps2", rb.gravity_mps2)?;
        positive("rigid_body.buoyancy_n", rb.buoyancy_n)?;
        for (i, v) in rb.inertia_kg_m2.iter().enumerate() {
            positive(&format!("rigid_body.inertia_kg_m2[{i}]"), *v)?;
        }
        let [ixx, iyy, izz] = rb.inertia_kg_m2;
        if ixx + iyy < izz || iyy + izz < ixx || izz + ixx < iyy {
            return invalid(
                "rigid_body.inertia_kg_m2",
                "violates the triangle inequality (no physical body has these moments)",
            );
        }
        for (i, v) in rb.cg_body_m.iter().enumerate() {
            finite(&format!("rigid_body.cg_body_m[{i}]"), *v)?;
        }
        if rb.cg_body_m.iter().map(|v| v * v).sum::<f64>().sqrt() > 0.5 * rb.length_m {
            return invalid("rigid_body.cg_body_m", "lies outside the hull");
        }
        for (i, v) in rb.gps_antenna_body_m.iter().enumerate() {
            finite(&format!("rigid_body.gps_antenna_body_m[{i}]"), *v)?;
        }

        let h = &self.hydrodynamics;
        for (name, v) in h.named() {
            finite(&format!("hydrodynamics.{name}"), v)?;
        }
        for (name, v) in [
            ("x_uu", h.x_uu),
            ("y_vv", h.y_vv),
            ("z_ww", h.z_ww),
            ("k_pp", h.k_pp),
            ("m_qq", h.m_qq),
            ("n_rr", h.n_rr),
            ("x_udot", h.x_udot),
            ("y_vdot", h.y_vdot),
            ("z_wdot", h.z_wdot),
            ("k_pdot", h.k_pdot),
            ("m_qdot", h.m_qdot),
            ("n_rdot", h.n_rdot),
        ] {
            if v > 0.0 {
                return invalid(
                    &format!("hydrodynamics.{name}"),
                    &format!("is {v}; drag and added-mass coefficients are <= 0"),
                );
            }
        }
        if h.y_rdot != h.n_vdot {
            return invalid(
                "hydrodynamics.n_vdot",
                "must equal y_rdot (added mass of an ideal fluid is symmetric)",
            );
        }
        if h.z_qdot != h.m_wdot {
            return invalid(
                "hydrodynamics.m_wdot",
                "must equal z_qdot (added mass of an ideal fluid is symmetric)",
            );
        }

        let ms = &self.mass_shifter;
        positive("mass_shifter.mass_kg", ms.mass_kg)?;
        if ms.mass_kg >= rb.mass_kg {
            return invalid(
                "mass_shifter.mass_kg",
                "must be less than rigid_body.mass_kg",
            );
        }
        positive("mass_shifter.stroke_m", ms.stroke_m)?;
        if ms.stroke_m >= 0.5 * rb.length_m {
            return invalid(
                "mass_shifter.stroke_m",
                "must be less than half of rigid_body.length_m",
            );
        }
        for (i, v) in ms.track_body_m.iter().enumerate() {
            finite(&format!("mass_shifter.track_body_m[{i}]"), *v)?;
        }
        if ms.track_body_m.iter().map(|v| v * v).sum::<f64>().sqrt() > 0.5 * rb.length_m {
            return invalid("mass_shifter.track_body_m", "lies outside the hull");
        }
        non_negative("mass_shifter.coulomb_friction_n", ms.coulomb_friction_n)?;
        non_negative(
            "mass_shifter.viscous_friction_n_s_per_m",
            ms.viscous_friction_n_s_per_m,
        )?;
        positive("mass_shifter.max_motor_force_n", ms.max_motor_force_n)?;

        let dw = &self.drop_weight;
        non_negative("drop_weight.mass_kg", dw.mass_kg)?;
        if dw.mass_kg >= rb.mass_kg - ms.mass_kg {
            return invalid(
                "drop_weight.mass_kg",
                &format!(
                    "is {}; must be less than rigid_body.mass_kg less mass_shifter.mass_kg ({} kg)",
                    dw.mass_kg,
                    rb.mass_kg - ms.mass_kg
                ),
            );
        }
        for (i, v) in dw.position_body_m.iter().enumerate() {
            finite(&format!("drop_weight.position_body_m[{i}]"), *v)?;
        }
        let [x_d, y_d, z_d] = dw.position_body_m;
        if x_d.abs() > 0.5 * rb.length_m || y_d.hypot(z_d) > 0.5 * rb.diameter_m {
            return invalid(
                "drop_weight.position_body_m",
                "lies outside the hull (|x| <= length_m / 2, hypot(y, z) <= diameter_m / 2)",
            );
        }
        for x in [-ms.stroke_m, 0.0, ms.stroke_m] {
            if self
                .inertia_body_kg_m2(x, DropWeightState::Released)
                .cholesky()
                .is_none()
            {
                return invalid(
                    "drop_weight.mass_kg",
                    "taking it off leaves an inertia tensor that is not positive definite",
                );
            }
        }

        positive("rudder.max_angle_rad", self.rudder.max_angle_rad)?;
        if self.rudder.max_angle_rad >= std::f64::consts::FRAC_PI_2 {
            return invalid("rudder.max_angle_rad", "must be below π/2");
        }
        positive("rudder.max_rate_rad_s", self.rudder.max_rate_rad_s)?;

        let t = &self.thruster;
        non_negative("thruster.max_forward_n", t.max_forward_n)?;
        non_negative("thruster.max_reverse_n", t.max_reverse_n)?;
        positive("thruster.time_constant_s", t.time_constant_s)?;
        finite("thruster.roll_moment_nm_per_n", t.roll_moment_nm_per_n)?;

        for (i, v) in self.water.current_ned_mps.iter().enumerate() {
            finite(&format!("water.current_ned_mps[{i}]"), *v)?;
        }
        if self.water.current_ned_mps[2] != 0.0 {
            return invalid(
                "water.current_ned_mps[2]",
                "must be 0: a vertical current would carry the water through the fixed surface",
            );
        }

        if self.surface.slice_count == 0 {
            return invalid("surface.slice_count", "must be at least 1");
        }
        non_negative(
            "surface.heave_damping_n_s_per_m",
            self.surface.heave_damping_n_s_per_m,
        )?;
        let rate_hz = self.integration.rate_hz;
        if !(PLANT_RATE_HZ.contains(&rate_hz)) {
            return invalid(
                "integration.rate_hz",
                &format!(
                    "is {rate_hz}; must be in [{}, {}] Hz",
                    PLANT_RATE_HZ.start(),
                    PLANT_RATE_HZ.end()
                ),
            );
        }

        // The coupled mass matrix must be positive definite over the whole stroke (it is the
        // kinetic energy's form), with the drop weight on and off; with the moving mass free its
        // direction drops out, which keeps it positive definite if the locked one is.
        for x in [-ms.stroke_m, 0.0, ms.stroke_m] {
            if self
                .mass_matrix(x, DropWeightState::Attached)
                .cholesky()
                .is_none()
            {
                return invalid(
                    "hydrodynamics",
                    "mass matrix M_RB + M_A is not positive definite (check the added masses)",
                );
            }
            if self
                .mass_matrix(x, DropWeightState::Released)
                .cholesky()
                .is_none()
            {
                return invalid(
                    "drop_weight.mass_kg",
                    "mass matrix M_RB + M_A without the drop weight is not positive definite",
                );
            }
        }
        Ok(())
    }
}

impl Hydrodynamics {
    /// Every coefficient with its field name, for validation and documentation.
    pub fn named(&self) -> [(&'static str, f64); 42] {
        [
            ("x_uu", self.x_uu),
            ("x_udot", self.x_udot),
            ("x_wq", self.x_wq),
            ("x_qq", self.x_qq),
            ("x_vr", self.x_vr),
            ("x_rr", self.x_rr),
            ("y_vv", self.y_vv),
            ("y_rr", self.y_rr),
            ("y_vdot", self.y_vdot),
            ("y_rdot", self.y_rdot),
            ("y_ur", self.y_ur),
            ("y_wp", self.y_wp),
            ("y_pq", self.y_pq),
            ("y_uv", self.y_uv),
            ("y_uudr", self.y_uudr),
            ("z_ww", self.z_ww),
            ("z_qq", self.z_qq),
            ("z_wdot", self.z_wdot),
            ("z_qdot", self.z_qdot),
            ("z_uq", self.z_uq),
            ("z_vp", self.z_vp),
            ("z_rp", self.z_rp),
            ("z_uw", self.z_uw),
            ("k_pp", self.k_pp),
            ("k_pdot", self.k_pdot),
            ("m_ww", self.m_ww),
            ("m_qq", self.m_qq),
            ("m_wdot", self.m_wdot),
            ("m_qdot", self.m_qdot),
            ("m_uq", self.m_uq),
            ("m_vp", self.m_vp),
            ("m_rp", self.m_rp),
            ("m_uw", self.m_uw),
            ("n_vv", self.n_vv),
            ("n_rr", self.n_rr),
            ("n_vdot", self.n_vdot),
            ("n_rdot", self.n_rdot),
            ("n_ur", self.n_ur),
            ("n_wp", self.n_wp),
            ("n_pq", self.n_pq),
            ("n_uv", self.n_uv),
            ("n_uudr", self.n_uudr),
        ]
    }
}

/// "field `x`: " for error messages, nothing when no field is known.
pub(crate) fn at(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("field `{field}`: ")
    }
}

fn invalid(field: &str, reason: &str) -> Result<(), ParamsError> {
    Err(ParamsError::Invalid {
        field: field.to_string(),
        reason: reason.to_string(),
    })
}

fn finite(field: &str, v: f64) -> Result<(), ParamsError> {
    if v.is_finite() {
        Ok(())
    } else {
        invalid(field, &format!("is {v}; must be a finite number"))
    }
}

/// `message`, after its line when known.
pub(crate) fn at_line(line: Option<usize>, message: String) -> String {
    match line {
        Some(line) => format!("line {line}: {message}"),
        None => message,
    }
}

/// The heaviest vehicle the model takes (kg): beyond it the figures are a typing error.
pub const MAX_MASS_KG: f64 = 100_000.0;

/// The plant steps this often: below, the rigid body's fastest modes are not resolved; above,
/// one simulated second costs more steps than a real-time runner can take.
pub const PLANT_RATE_HZ: core::ops::RangeInclusive<f64> = 50.0..=20_000.0;

/// `m (|r|² 1 - r rᵀ)`: the inertia tensor about the CB of a point mass `m` at `r` (kg m²).
fn point_mass_inertia_kg_m2(mass_kg: f64, r: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * mass_kg
}

fn positive(field: &str, v: f64) -> Result<(), ParamsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        invalid(field, &format!("is {v}; must be > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), ParamsError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        invalid(field, &format!("is {v}; must be >= 0"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_mass_matrix_is_symmetric_positive_definite() {
        let p = VehicleParams::default();
        p.validate().unwrap();
        for drop_weight in [DropWeightState::Attached, DropWeightState::Released] {
            for x in [-0.1, 0.0, 0.1] {
                let m = p.mass_matrix(x, drop_weight);
                assert!((m - m.transpose()).norm() < 1e-15);
                assert!(m.cholesky().is_some());
            }
        }
        // Diagonal: m - X_u̇ = 32.43 kg (Eq. 57's m - X_u̇ for this vehicle's mass).
        assert!((p.mass_matrix(0.0, DropWeightState::Attached)[(0, 0)] - 32.43).abs() < 1e-12);
    }

    #[test]
    fn moving_mass_shifts_cg_and_adds_parallel_axis_inertia() {
        let p = VehicleParams::default();
        let cg = p.cg_body_m(0.1, DropWeightState::Attached);
        assert!((cg[0] - 2.5 * 0.1 / 31.5).abs() < 1e-15);
        assert_eq!(cg[2], 0.0196);
        let d = p.inertia_body_kg_m2(0.1, DropWeightState::Attached)
            - p.inertia_body_kg_m2(0.0, DropWeightState::Attached);
        let expect = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.0, 0.025, 0.025));
        assert!((d - expect).norm() < 1e-15, "{d}");
    }

    /// The shipped vehicle without its 1 kg drop weight at (0, 0, 0.08) m, by hand:
    /// m = 31.5 - 1 = 30.5 kg, W = 30.5 · 9.81 = 299.205 N; Eq. 12's CG
    /// z_g = (31.5 · 0.0196 - 1 · 0.08) / 30.5 = 0.5374 / 30.5 m, x_g = 2.5 x_m / 30.5; the
    /// parallel-axis part m_d z_d² = 0.0064 kg m² off Ixx and Iyy, nothing off Izz; Eq. 8's
    /// M_RB(0, 4) = m z_g = 0.5374 kg m, M(0, 0) = m - X_u̇ = 31.43 kg.
    #[test]
    fn released_drop_weight_leaves_the_hand_computed_mass_properties() {
        let p = VehicleParams::default();
        let released = DropWeightState::Released;
        assert_eq!(p.mass_kg(DropWeightState::Attached), 31.5);
        assert!((p.mass_kg(released) - 30.5).abs() < 1e-12);
        assert!((p.weight_n(released) - 299.205).abs() < 1e-9);
        let cg = p.cg_body_m(0.0, released);
        assert_eq!((cg[0], cg[1]), (0.0, 0.0));
        assert!((cg[2] - 0.5374 / 30.5).abs() < 1e-15, "{cg:?}");
        let cg_forward = p.cg_body_m(0.1, released);
        assert!(
            (cg_forward[0] - 0.25 / 30.5).abs() < 1e-15,
            "{cg_forward:?}"
        );
        assert!((cg_forward[2] - 0.5374 / 30.5).abs() < 1e-15);
        let inertia = p.inertia_body_kg_m2(0.0, released);
        let expect = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.1561, 5.6146, 5.621));
        assert!((inertia - expect).norm() < 1e-12, "{inertia}");
        let forward = p.inertia_body_kg_m2(0.1, released);
        let expect = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.1561, 5.6396, 5.646));
        assert!((forward - expect).norm() < 1e-12, "{forward}");
        let m6 = p.mass_matrix(0.0, released);
        assert!((m6[(0, 0)] - 31.43).abs() < 1e-12);
        assert!((m6[(0, 4)] - 0.5374).abs() < 1e-12, "{m6}");
        // The righting moment W z_g falls from 6.0567 to 9.81 · 0.5374 = 5.2719 N m.
        let righting_nm = p.weight_n(released) * cg[2];
        assert!((righting_nm - 9.81 * 0.5374).abs() < 1e-12, "{righting_nm}");
    }

    #[test]
    fn bad_drop_weights_name_their_field() {
        // (mass_kg, position_body_m, the field named)
        let cases = [
            (-0.5, [0.0, 0.0, 0.08], "drop_weight.mass_kg"),
            // Not less than the 31.5 kg less the 2.5 kg moving mass.
            (29.0, [0.0, 0.0, 0.08], "drop_weight.mass_kg"),
            (1.0, [0.0, f64::NAN, 0.08], "drop_weight.position_body_m[1]"),
            (1.0, [0.0, 0.0, 0.1], "drop_weight.position_body_m"),
            (1.0, [0.9, 0.0, 0.0], "drop_weight.position_body_m"),
        ];
        for (mass_kg, position_body_m, field) in cases {
            let p = VehicleParams {
                drop_weight: DropWeight {
                    mass_kg,
                    position_body_m,
                },
                ..VehicleParams::default()
            };
            let err = p.validate().expect_err(field).to_string();
            assert!(err.contains(&format!("`{field}`")), "{err}");
        }
        // Without a drop weight the released vehicle is the attached one, bit for bit.
        let mut p = VehicleParams::default();
        p.drop_weight.mass_kg = 0.0;
        p.validate().unwrap();
        assert_eq!(
            p.mass_matrix(0.1, DropWeightState::Released),
            p.mass_matrix(0.1, DropWeightState::Attached)
        );
    }
}
