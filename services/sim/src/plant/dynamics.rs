//! The equations of motion: kinematics (Eq. 6-7), rigid body with off-centre CG (Eq. 8),
//! hydrodynamic sums (Eq. 9), hydrostatics (Eq. 10) with the surface model, the mass shifter
//! (Eq. 1, 12) coupled to the hull, and the thruster lag. Everything here is a pure function of
//! the state vector and the inputs held over a step; nothing allocates.
//!
//! State vector layout (15): `[x y z φ θ ψ | u v w p q r | x_m ẋ_m | X_prop]`.

use nalgebra::{Matrix3, Matrix6, SVector, Vector3, Vector6};

use super::params::{DropWeightState, VehicleParams};
use super::surface;

pub(crate) type StateVec = SVector<f64, 15>;

pub(crate) const I_NU: usize = 6;
pub(crate) const I_XM: usize = 12;
pub(crate) const I_XMD: usize = 13;
pub(crate) const I_THRUST: usize = 14;

/// Inputs over one step (already saturated). The rudder slews from `rudder_start_rad` towards
/// `rudder_target_rad` at `rudder_rate_rad_s`, so inside the step its angle is the exact
/// rate-limited ramp ([`Held::rudder_at`]); thrust command and motor force are held.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Held {
    pub rudder_start_rad: f64,
    pub rudder_target_rad: f64,
    pub rudder_rate_rad_s: f64,
    pub thrust_cmd_n: f64,
    pub motor_force_n: f64,
}

impl Held {
    /// Rudder angle `t` seconds into the step.
    pub fn rudder_at(&self, t: f64) -> f64 {
        let slew = self.rudder_rate_rad_s * t;
        self.rudder_start_rad + (self.rudder_target_rad - self.rudder_start_rad).clamp(-slew, slew)
    }
}

/// How the moving mass moves during a step (decided at the start of the step, see
/// [`decide_mode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum MassMode {
    /// Held to the hull: by static friction or against an end stop. `ẍ_m = 0`.
    Locked,
    /// Sliding in direction `dir` (±1): Coulomb friction `-F_c dir` plus viscous `-b ẋ_m`.
    Sliding { dir: f64 },
}

/// One evaluation of the right-hand side.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Eval {
    pub deriv: StateVec,
    /// `ν̇` (water-relative, body axes).
    pub nu_dot: Vector6<f64>,
    /// With the mass locked: the force along the guide that would accelerate the mass relative
    /// to the hull if guide and friction let go (N, + forward). Zero when sliding.
    pub drive_n: f64,
    /// Buoyancy now over buoyancy fully submerged.
    pub submerged_fraction: f64,
}

/// `R = J1(η2)` of Eq. 6: body to NED.
pub(crate) fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Matrix3::new(
        cp * ct,
        -sp * cf + cp * st * sf,
        sp * sf + cp * st * cf,
        sp * ct,
        cp * cf + sp * st * sf,
        -cp * sf + sp * st * cf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// `J2(η2)` of Eq. 7: body rates to Euler-angle rates. `cos θ` is kept away from zero so the
/// singularity at θ = ±90° gives large but finite rates instead of NaN.
pub(crate) fn euler_rates(phi: f64, theta: f64, w: &Vector3<f64>) -> Vector3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let ct = if ct.abs() < 1e-9 {
        1e-9_f64.copysign(ct)
    } else {
        ct
    };
    let tt = st / ct;
    Vector3::new(
        w.x + sf * tt * w.y + cf * tt * w.z,
        cf * w.y - sf * w.z,
        (sf * w.y + cf * w.z) / ct,
    )
}

/// Direction of gravity in body axes, `R^T e_z = (-sin θ, cos θ sin φ, cos θ cos φ)`.
pub(crate) fn gravity_dir_body(phi: f64, theta: f64) -> Vector3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    Vector3::new(-st, ct * sf, ct * cf)
}

/// Solves `M a = f` for the (symmetric positive definite) mass matrix: Cholesky, LU as a
/// fallback. Fixed-size: no allocation.
pub(crate) fn solve6(m: &Matrix6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    if let Some(ch) = m.cholesky() {
        return ch.solve(f);
    }
    m.lu().solve(f).unwrap_or_else(Vector6::zeros)
}

/// Everything in Eq. 8 that is not an acceleration term (Coriolis and centripetal):
/// `[m (ω×v + ω×(ω×r_g)); ω×(Iω) + m r_g×(ω×v)]`, so that Eq. 8 reads
/// `M_RB ν̇ + rigid_body_coriolis = τ`.
pub(crate) fn rigid_body_coriolis(
    m: f64,
    r_g: &Vector3<f64>,
    inertia: &Matrix3<f64>,
    v: &Vector3<f64>,
    om: &Vector3<f64>,
) -> Vector6<f64> {
    let wxv = om.cross(v);
    let lin = (wxv + om.cross(&om.cross(r_g))) * m;
    let ang = om.cross(&(inertia * om)) + r_g.cross(&wxv) * m;
    Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
}

/// The weight's part of Eq. 10: `W` along `g_b = R^T e_z` at the CG, moment `r_g × W g_b` about
/// the CB. (The buoyancy's part, `-B g_b` at the CB, comes from the surface model.)
pub(crate) fn weight_wrench(weight_n: f64, r_g: &Vector3<f64>, g_b: &Vector3<f64>) -> Vector6<f64> {
    let f = g_b * weight_n;
    let mo = r_g.cross(&f);
    Vector6::new(f.x, f.y, f.z, mo.x, mo.y, mo.z)
}

/// Position of the moving mass in body axes (from the CB).
pub(crate) fn mass_point(p: &VehicleParams, x_m: f64) -> Vector3<f64> {
    Vector3::from(p.mass_shifter.track_body_m) + Vector3::new(x_m, 0.0, 0.0)
}

/// `b = m_m [e_x; r_m × e_x]`: how the moving mass's relative acceleration along the guide
/// enters the hull's six equations (and, transposed, how the hull's acceleration enters the
/// mass's equation).
pub(crate) fn coupling(p: &VehicleParams, x_m: f64) -> Vector6<f64> {
    let r = mass_point(p, x_m);
    let mm = p.mass_shifter.mass_kg;
    // r × e_x = (0, r_z, -r_y)
    Vector6::new(mm, 0.0, 0.0, 0.0, mm * r.z, -mm * r.y)
}

/// The hydrodynamic sums of Eq. 9 without the added-mass acceleration terms (those are in the
/// mass matrix), on the water-relative velocity `ν`, plus `X_prop` and `K_prop`.
fn hydrodynamic_forces(
    p: &VehicleParams,
    nu: &Vector6<f64>,
    rudder: f64,
    thrust: f64,
) -> Vector6<f64> {
    let h = &p.hydrodynamics;
    let (u, v, w, pr, q, r) = (nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]);
    let uu = u * u;
    let x = h.x_uu * u * u.abs()
        + h.x_wq * w * q
        + h.x_qq * q * q
        + h.x_vr * v * r
        + h.x_rr * r * r
        + thrust;
    let y = h.y_vv * v * v.abs()
        + h.y_rr * r * r.abs()
        + h.y_ur * u * r
        + h.y_wp * w * pr
        + h.y_pq * pr * q
        + h.y_uv * u * v
        + h.y_uudr * uu * rudder;
    let z = h.z_ww * w * w.abs()
        + h.z_qq * q * q.abs()
        + h.z_uq * u * q
        + h.z_vp * v * pr
        + h.z_rp * r * pr
        + h.z_uw * u * w;
    let k = h.k_pp * pr * pr.abs() + p.thruster.roll_moment_nm_per_n * thrust;
    let m = h.m_ww * w * w.abs()
        + h.m_qq * q * q.abs()
        + h.m_uq * u * q
        + h.m_vp * v * pr
        + h.m_rp * r * pr
        + h.m_uw * u * w;
    let n = h.n_vv * v * v.abs()
        + h.n_rr * r * r.abs()
        + h.n_ur * u * r
        + h.n_wp * w * pr
        + h.n_pq * pr * q
        + h.n_uv * u * v
        + h.n_uudr * uu * rudder;
    Vector6::new(x, y, z, k, m, n)
}

/// Evaluates the right-hand side at `x`, `t_in_step` seconds into the step, with the inputs
/// `held` and the moving mass in `mode`. Mass, weight, CG, inertia and mass matrix are those with
/// the drop weight as `drop_weight` says.
pub(crate) fn evaluate(
    p: &VehicleParams,
    drop_weight: DropWeightState,
    x: &StateVec,
    held: &Held,
    t_in_step: f64,
    mode: MassMode,
) -> Eval {
    let (phi, theta, psi) = (x[3], x[4], x[5]);
    let rot = rotation(phi, theta, psi);
    let v = Vector3::new(x[I_NU], x[I_NU + 1], x[I_NU + 2]);
    let om = Vector3::new(x[I_NU + 3], x[I_NU + 4], x[I_NU + 5]);
    let nu = Vector6::new(v.x, v.y, v.z, om.x, om.y, om.z);
    let x_m = x[I_XM];
    let xd_m = match mode {
        MassMode::Locked => 0.0,
        MassMode::Sliding { .. } => x[I_XMD],
    };
    let thrust = x[I_THRUST];

    let m = p.mass_kg(drop_weight);
    let mm = p.mass_shifter.mass_kg;
    let g = p.rigid_body.gravity_mps2;
    let g_b = gravity_dir_body(phi, theta);
    let r_g = Vector3::from(p.cg_body_m(x_m, drop_weight));
    let inertia = p.inertia_body_kg_m2(x_m, drop_weight);

    // Eq. 6 (plus the current: ν is relative to the water) and Eq. 7.
    let pos_dot = rot * v + Vector3::from(p.water.current_ned_mps);
    let euler_dot = euler_rates(phi, theta, &om);

    // External forces: Eq. 9 and the actuators ...
    let mut f = hydrodynamic_forces(p, &nu, held.rudder_at(t_in_step), thrust);
    // ... Eq. 10: weight W at the CG, buoyancy at the CB reduced by the surface model, and the
    // surface's heave damping.
    f += weight_wrench(p.weight_n(drop_weight), &r_g, &g_b);
    let hs = surface::buoyancy_and_damping(p, x[2], &g_b, &v, &om);
    f += hs.force;

    // Rigid-body Coriolis and centripetal terms of Eq. 8, moved to the right-hand side.
    f -= rigid_body_coriolis(m, &r_g, &inertia, &v, &om);
    // The moving mass's motion relative to the hull adds its Coriolis force 2 m_m ω×(ẋ_m e_x)
    // (and its moment about the CB) to the hull's equations.
    let r_m = mass_point(p, x_m);
    let cor = om.cross(&Vector3::new(2.0 * mm * xd_m, 0.0, 0.0));
    let c_rel_ang = r_m.cross(&cor);
    f -= Vector6::new(cor.x, cor.y, cor.z, c_rel_ang.x, c_rel_ang.y, c_rel_ang.z);
    let wxv = om.cross(&v);

    // The moving mass along the guide (Eq. 1, body x forward):
    //   m_m (ẍ_m + e_x·a_hull(r_m)) = F_m + F_f + P_1,  P_1 = m_m g e_x·(R^T e_z) = -m_m g sin θ,
    // where a_hull(r_m) = v̇ + ω̇×r_m + ω×v + ω×(ω×r_m) is the hull's acceleration at the mass.
    // The velocity-only part of e_x·a_hull goes to the right-hand side here; the ν̇ part is
    // `coupling()ᵀ ν̇ / m_m`.
    let a_vel = wxv + om.cross(&om.cross(&r_m));
    let f7_no_friction = held.motor_force_n + mm * g * g_b.x - mm * a_vel.x;

    let mass_matrix = p.mass_matrix(x_m, drop_weight);
    let b = coupling(p, x_m);
    let (nu_dot, xdd_m, drive_n) = match mode {
        MassMode::Locked => {
            let a = solve6(&mass_matrix, &f);
            (a, 0.0, f7_no_friction - b.dot(&a))
        }
        MassMode::Sliding { dir } => {
            let friction = -p.mass_shifter.coulomb_friction_n * dir
                - p.mass_shifter.viscous_friction_n_s_per_m * xd_m;
            let f7 = f7_no_friction + friction;
            // Eliminate ẍ_m from [[M, b], [bᵀ, m_m]] [ν̇; ẍ_m] = [f; f7] (Schur complement).
            let m_eff = mass_matrix - b * b.transpose() / mm;
            let a = solve6(&m_eff, &(f - b * (f7 / mm)));
            (a, (f7 - b.dot(&a)) / mm, 0.0)
        }
    };

    let mut deriv = StateVec::zeros();
    deriv[0] = pos_dot.x;
    deriv[1] = pos_dot.y;
    deriv[2] = pos_dot.z;
    deriv[3] = euler_dot.x;
    deriv[4] = euler_dot.y;
    deriv[5] = euler_dot.z;
    for i in 0..6 {
        deriv[I_NU + i] = nu_dot[i];
    }
    deriv[I_XM] = xd_m;
    deriv[I_XMD] = xdd_m;
    deriv[I_THRUST] = (held.thrust_cmd_n - thrust) / p.thruster.time_constant_s;
    Eval {
        deriv,
        nu_dot,
        drive_n,
        submerged_fraction: hs.submerged_fraction,
    }
}

/// Decides how the moving mass moves over the next step (Karnopp-style stick-slip with end
/// stops), from the state at the start of the step (or of the part of it after an event):
/// - moving (`ẋ_m ≠ 0`): sliding, friction against the motion;
/// - at rest against the forward stop and pushed forward (or the aft stop and pushed aft):
///   locked;
/// - at rest and the force that would move it is within the breakaway force: locked;
/// - otherwise: breaks away, sliding in the direction it is pushed.
///
/// Returns the mode and, when locked, the evaluation already made (it is the step's first
/// RK4 stage).
pub(crate) fn decide_mode(
    p: &VehicleParams,
    drop_weight: DropWeightState,
    x: &StateVec,
    held: &Held,
    t_in_step: f64,
) -> (MassMode, Option<Eval>) {
    let xd = x[I_XMD];
    if xd != 0.0 {
        return (MassMode::Sliding { dir: xd.signum() }, None);
    }
    let locked = evaluate(p, drop_weight, x, held, t_in_step, MassMode::Locked);
    let g = locked.drive_n;
    let stroke = p.mass_shifter.stroke_m;
    let x_m = x[I_XM];
    let hold = (x_m >= stroke && g >= 0.0)
        || (x_m <= -stroke && g <= 0.0)
        || g.abs() <= p.mass_shifter.coulomb_friction_n;
    if hold {
        (MassMode::Locked, Some(locked))
    } else {
        (MassMode::Sliding { dir: g.signum() }, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::rigid_body::rigid_body_mass_matrix;

    /// The vector form used here equals the dissertation's printed Eq. 8, term by term, for an
    /// arbitrary state, CG and full inertia tensor.
    #[test]
    fn rigid_body_terms_equal_printed_eq8() {
        let m = 31.5;
        let (xg, yg, zg) = (0.013, -0.004, 0.0196);
        let (ixx, iyy, izz, ixy, ixz, iyz) = (0.16, 5.6, 5.7, 0.011, -0.023, 0.007);
        let (u, v, w, p, q, r) = (1.4, -0.3, 0.2, 0.25, -0.15, 0.35);
        let (ud, vd, wd, pd, qd, rd) = (0.3, -0.7, 0.45, 1.1, -0.6, 0.8);
        let inertia = Matrix3::new(ixx, -ixy, -ixz, -ixy, iyy, -iyz, -ixz, -iyz, izz);
        let rg = Vector3::new(xg, yg, zg);
        let lhs = rigid_body_mass_matrix(m, &rg, &inertia) * Vector6::new(ud, vd, wd, pd, qd, rd)
            + rigid_body_coriolis(
                m,
                &rg,
                &inertia,
                &Vector3::new(u, v, w),
                &Vector3::new(p, q, r),
            );
        let printed = [
            m * (ud - v * r + w * q - xg * (q * q + r * r) + yg * (p * q - rd) + zg * (p * r + qd)),
            m * (vd - w * p + u * r - yg * (r * r + p * p) + zg * (q * r - pd) + xg * (q * p + rd)),
            m * (wd - u * q + v * p - zg * (p * p + q * q) + xg * (r * p - qd) + yg * (r * q + pd)),
            ixx * pd + (izz - iyy) * q * r - (rd + p * q) * ixz
                + (r * r - q * q) * iyz
                + (p * r - qd) * ixy
                + m * (yg * (wd - u * q + v * p) - zg * (vd - w * p + u * r)),
            iyy * qd + (ixx - izz) * r * p - (pd + q * r) * ixy
                + (p * p - r * r) * ixz
                + (q * p - rd) * iyz
                + m * (zg * (ud - v * r + w * q) - xg * (wd - u * q + v * p)),
            izz * rd + (iyy - ixx) * p * q - (qd + r * p) * iyz
                + (q * q - p * p) * ixy
                + (r * q - pd) * ixz
                + m * (xg * (vd - w * p + u * r) - yg * (ud - v * r + w * q)),
        ];
        for i in 0..6 {
            assert!(
                (lhs[i] - printed[i]).abs() < 1e-12,
                "row {i}: {} vs {}",
                lhs[i],
                printed[i]
            );
        }
    }

    /// Weight at the CG plus buoyancy at the CB equals the printed Eq. 10 (x_b = y_b = z_b = 0).
    #[test]
    fn hydrostatics_equal_printed_eq10() {
        let p = VehicleParams::default();
        let (w, b) = (
            p.weight_n(DropWeightState::Attached),
            p.rigid_body.buoyancy_n,
        );
        let (xg, yg, zg) = (0.008, -0.003, 0.0196);
        let (phi, theta) = (0.3, -0.4);
        let g_b = gravity_dir_body(phi, theta);
        let rg = Vector3::new(xg, yg, zg);
        let deep = super::surface::buoyancy_and_damping(
            &p,
            50.0,
            &g_b,
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        let ours = weight_wrench(w, &rg, &g_b) + deep.force;
        let (sf, cf, st, ct) = (phi.sin(), phi.cos(), theta.sin(), theta.cos());
        let printed = [
            -(w - b) * st,
            (w - b) * ct * sf,
            (w - b) * ct * cf,
            (yg * w) * ct * cf - (zg * w) * ct * sf,
            -(zg * w) * st - (xg * w) * ct * cf,
            (xg * w) * ct * sf + (yg * w) * st,
        ];
        for i in 0..6 {
            assert!((ours[i] - printed[i]).abs() < 1e-12, "row {i}");
        }
    }

    /// J1 of Eq. 6 is a rotation and its third row is the gravity direction in body axes.
    #[test]
    fn rotation_is_orthonormal_and_consistent_with_gravity_direction() {
        let r = rotation(0.3, -0.5, 2.0);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-14);
        assert!((r.determinant() - 1.0).abs() < 1e-14);
        let g = gravity_dir_body(0.3, -0.5);
        assert!((r.transpose() * Vector3::z() - g).norm() < 1e-15);
    }

    /// Eq. 1 sign: nose up (θ > 0) with the guide frictionless and no motor force, the mass
    /// runs aft (ẍ_m < 0), with about g sin θ (a little more, since the hull recoils).
    #[test]
    fn mass_slides_aft_when_nose_up() {
        let mut p = VehicleParams::default();
        p.mass_shifter.coulomb_friction_n = 0.0;
        p.rigid_body.buoyancy_n = p.weight_n(DropWeightState::Attached);
        let theta = 20f64.to_radians();
        let mut x = StateVec::zeros();
        x[2] = 10.0;
        x[4] = theta;
        let held = Held {
            rudder_start_rad: 0.0,
            rudder_target_rad: 0.0,
            rudder_rate_rad_s: 1.0,
            thrust_cmd_n: 0.0,
            motor_force_n: 0.0,
        };
        let attached = DropWeightState::Attached;
        let (mode, _) = decide_mode(&p, attached, &x, &held, 0.0);
        assert_eq!(mode, MassMode::Sliding { dir: -1.0 });
        let ev = evaluate(&p, attached, &x, &held, 0.0, mode);
        let simple = -p.rigid_body.gravity_mps2 * theta.sin();
        let xdd = ev.deriv[I_XMD];
        assert!(xdd < simple && xdd > 1.2 * simple, "{xdd} vs {simple}");
        // The hull is pushed forward by the mass running aft.
        assert!(ev.nu_dot[0] > 0.0);
    }
}
