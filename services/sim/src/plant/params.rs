//! Vehicle parameters: this vehicle's mass properties, the REMUS 100 hydrodynamic coefficients
//! (Prestero 2001) of the dissertation's Eq. 9, the actuators, the water, the surface model and
//! the integration rate. Loaded from `configs/vehicle.toml`; [`VehicleParams::default`] is the
//! shipped file (a test keeps the two equal). Every value, its unit and its source is in
//! `docs/vehicle-model.md`.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix6};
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
    pub rudder: Rudder,
    pub thruster: Thruster,
    pub water: Water,
    pub surface: Surface,
    pub integration: Integration,
}

/// Mass properties of the whole vehicle (moving mass included, at the centre of its stroke).
/// The body origin is the centre of buoyancy (CB), as in the dissertation's Eq. 8, so the CB
/// offsets `x_b, y_b, z_b` of Eq. 10 are zero by construction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBody {
    /// Total mass `m` including the moving mass (kg).
    pub mass_kg: f64,
    /// Hull length (m); the surface model spreads the buoyancy over it, centred on the CB.
    pub length_m: f64,
    /// Hull diameter (m); the surface model's cylinder.
    pub diameter_m: f64,
    /// Gravitational acceleration `g` (m/s²); the weight is `W = m g`.
    pub gravity_mps2: f64,
    /// Buoyancy `B` when fully submerged (N). Slightly more than `W`: the vehicle floats.
    pub buoyancy_n: f64,
    /// Principal moments of inertia `[Ixx, Iyy, Izz]` about the CB, moving mass at the centre of
    /// its stroke (kg m²). Products of inertia are zero there.
    pub inertia_kg_m2: [f64; 3],
    /// Centre of gravity relative to the CB, moving mass at the centre of its stroke:
    /// `[x_g0, y_g0, z_g0]` (m). Eq. 12 adds `m_m x_m / m` to `x_g0`.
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

    /// Weight `W = m g` (N).
    pub fn weight_n(&self) -> f64 {
        self.rigid_body.mass_kg * self.rigid_body.gravity_mps2
    }

    /// Step period for the configured rate (s).
    pub fn dt_s(&self) -> f64 {
        1.0 / self.integration.rate_hz
    }

    /// Centre of gravity relative to the CB with the moving mass at `x_m` (Eq. 12 with the
    /// fixed part's offset `x_g0`): `r_g = r_g0 + (m_m x_m / m) e_x` (m).
    pub fn cg_body_m(&self, mass_position_m: f64) -> [f64; 3] {
        let [x, y, z] = self.rigid_body.cg_body_m;
        let shift = self.mass_shifter.mass_kg * mass_position_m / self.rigid_body.mass_kg;
        [x + shift, y, z]
    }

    /// Inertia tensor about the CB with the moving mass at `x_m`: the shipped principal
    /// moments plus the parallel-axis change of the point mass `m_m` moved from the centre of
    /// its stroke `r_0` to `r_0 + x_m e_x`, i.e. `I(x_m) = I_0 + m_m (S(r_0)S(r_0) - S(r)S(r))`;
    /// with the track on the axis that is `+m_m x_m²` on `Iyy` and `Izz` (kg m²).
    pub fn inertia_body_kg_m2(&self, mass_position_m: f64) -> Matrix3<f64> {
        let [ixx, iyy, izz] = self.rigid_body.inertia_kg_m2;
        let i0 = Matrix3::from_diagonal(&nalgebra::Vector3::new(ixx, iyy, izz));
        let r0 = nalgebra::Vector3::from(self.mass_shifter.track_body_m);
        let r = r0 + nalgebra::Vector3::new(mass_position_m, 0.0, 0.0);
        let point = |a: &nalgebra::Vector3<f64>| {
            // m (|a|² 1 - a aᵀ): the inertia tensor of a point mass at a.
            (Matrix3::identity() * a.norm_squared() - a * a.transpose()) * self.mass_shifter.mass_kg
        };
        i0 + point(&r) - point(&r0)
    }

    /// The 6x6 mass matrix `M = M_RB(x_m) + M_A` of Eq. 8 and 9 on `ν = [u v w p q r]`, moving
    /// mass locked at `x_m`: rigid body with the CG coupling `[[m 1, -m S(r_g)], [m S(r_g), I]]`
    /// plus added mass `M_A = -[X_u̇ .. N_ṙ]` (the `Y_ṙ`, `N_v̇`, `Z_q̇`, `M_ẇ` couplings included).
    pub fn mass_matrix(&self, mass_position_m: f64) -> Matrix6<f64> {
        let rg = nalgebra::Vector3::from(self.cg_body_m(mass_position_m));
        let inertia = self.inertia_body_kg_m2(mass_position_m);
        let mut mm =
            super::rigid_body::rigid_body_mass_matrix(self.rigid_body.mass_kg, &rg, &inertia);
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
        // kinetic energy's form); with the moving mass free its direction drops out, which
        // keeps it positive definite if the locked one is.
        for x in [-ms.stroke_m, 0.0, ms.stroke_m] {
            if self.mass_matrix(x).cholesky().is_none() {
                return invalid(
                    "hydrodynamics",
                    "mass matrix M_RB + M_A is not positive definite (check the added masses)",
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
        for x in [-0.1, 0.0, 0.1] {
            let m = p.mass_matrix(x);
            assert!((m - m.transpose()).norm() < 1e-15);
            assert!(m.cholesky().is_some());
        }
        // Diagonal: m - X_u̇ = 32.43 kg (Eq. 57's m - X_u̇ for this vehicle's mass).
        assert!((p.mass_matrix(0.0)[(0, 0)] - 32.43).abs() < 1e-12);
    }

    #[test]
    fn moving_mass_shifts_cg_and_adds_parallel_axis_inertia() {
        let p = VehicleParams::default();
        let cg = p.cg_body_m(0.1);
        assert!((cg[0] - 2.5 * 0.1 / 31.5).abs() < 1e-15);
        assert_eq!(cg[2], 0.0196);
        let d = p.inertia_body_kg_m2(0.1) - p.inertia_body_kg_m2(0.0);
        let expect = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.0, 0.025, 0.025));
        assert!((d - expect).norm() < 1e-15, "{d}");
    }
}
