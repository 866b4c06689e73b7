//! `auv-sim linearise`: the plant's linearised steering (Eq. 15) and diving (Eq. 13) models at a
//! surge speed, printed as the `[models]` table `auv-control` reads (`configs/control.toml`,
//! `auv_control::file::Models`) for designed gains.

use crate::plant::{
    ActuatorInputs, Plant, PlantState, VehicleParams, linearised_diving, linearised_steering,
};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};
use std::fmt::Write as _;

/// Straight flight at constant depth and speed: what the vertical plane needs to hold it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trim {
    pub speed_mps: f64,
    /// Heave velocity w (m/s): the angle of attack that makes the lift carry `B − W`.
    pub heave_mps: f64,
    pub pitch_rad: f64,
    /// Mass position that balances the Munk moment of that angle of attack (m).
    pub mass_position_m: f64,
    pub thrust_n: f64,
}

/// The vertical plane linearised about a [`Trim`]: `ẋ = A x + B x_m` on `x = [w, q, θ, z]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalLinear {
    pub trim: Trim,
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
}

/// `[u̇, ẇ, q̇, θ̇, ż]` of the nonlinear plant at `[u, w, q, θ, z]` (level, no sway, no roll),
/// the mass held at `mass_position_m` and the thrust at `thrust_n`, from one 1 µs RK4 step.
fn vertical_derivative(
    p: &VehicleParams,
    x: &[f64; 5],
    mass_position_m: f64,
    thrust_n: f64,
) -> [f64; 5] {
    let mut s = PlantState::at_rest([0.0, 0.0, x[4]], [0.0, x[3], 0.0]);
    s.nu[0] = x[0];
    s.nu[2] = x[1];
    s.nu[4] = x[2];
    s.mass_position_m = mass_position_m;
    s.thrust_n = thrust_n;
    let Ok(mut plant) = Plant::new(p.clone(), s) else {
        return [f64::NAN; 5];
    };
    // The motor holds the mass against gravity along its guide.
    let hold = p.mass_shifter.mass_kg * p.rigid_body.gravity_mps2 * x[3].sin();
    let h = 1e-6;
    plant.step(
        ActuatorInputs {
            rudder_cmd_rad: 0.0,
            thrust_cmd_n: thrust_n,
            mass_motor_force_n: hold,
        },
        h,
    );
    let a = plant.state();
    [
        (a.nu[0] - s.nu[0]) / h,
        (a.nu[2] - s.nu[2]) / h,
        (a.nu[4] - s.nu[4]) / h,
        (a.eta[4] - s.eta[4]) / h,
        (a.eta[2] - s.eta[2]) / h,
    ]
}

/// Trims the nonlinear plant for straight, level flight at `u_mps` 10 m deep (Newton on
/// `u̇ = ẇ = q̇ = ż = 0` for w, θ, x_m and the thrust) and linearises its vertical plane there
/// by central differences. `None` when no trim exists within the actuators (too fast for the
/// mass shifter to hold the Munk moment, or too slow to carry the buoyancy).
pub fn vertical_model(p: &VehicleParams, u_mps: f64) -> Option<VerticalLinear> {
    let z0 = 10.0;
    let eval = |y: &[f64; 4]| {
        let r = vertical_derivative(p, &[u_mps, y[0], 0.0, y[1], z0], y[2], y[3]);
        [r[0], r[1], r[2], r[4]]
    };
    let mut y = [0.0, 0.0, 0.0, -p.hydrodynamics.x_uu * u_mps * u_mps];
    for _ in 0..40 {
        let r0 = eval(&y);
        let mut j = Matrix4::zeros();
        for k in 0..4 {
            let mut yp = y;
            yp[k] += 1e-6;
            let rp = eval(&yp);
            for i in 0..4 {
                j[(i, k)] = (rp[i] - r0[i]) / 1e-6;
            }
        }
        let dy = j.lu().solve(&Vector4::from(r0))?;
        for k in 0..4 {
            y[k] -= dy[k];
        }
        if dy.norm() < 1e-12 {
            break;
        }
    }
    let residual = eval(&y).iter().map(|v| v.abs()).fold(0.0, f64::max);
    let stroke = p.mass_shifter.stroke_m;
    if !(residual < 1e-6 && y[2].abs() <= stroke && y.iter().all(|v| v.is_finite())) {
        return None;
    }
    let trim = Trim {
        speed_mps: u_mps,
        heave_mps: y[0],
        pitch_rad: y[1],
        mass_position_m: y[2],
        thrust_n: y[3],
    };
    let x0 = [u_mps, y[0], 0.0, y[1], z0];
    let mut a = Matrix4::zeros();
    let d = 1e-5;
    for k in 0..4 {
        let (mut xp, mut xn) = (x0, x0);
        xp[k + 1] += d;
        xn[k + 1] -= d;
        let (fp, fnn) = (
            vertical_derivative(p, &xp, y[2], y[3]),
            vertical_derivative(p, &xn, y[2], y[3]),
        );
        for i in 0..4 {
            a[(i, k)] = (fp[i + 1] - fnn[i + 1]) / (2.0 * d);
        }
    }
    let (fp, fnn) = (
        vertical_derivative(p, &x0, y[2] + d, y[3]),
        vertical_derivative(p, &x0, y[2] - d, y[3]),
    );
    let b = Vector4::from_fn(|i, _| (fp[i + 1] - fnn[i + 1]) / (2.0 * d));
    Some(VerticalLinear { trim, a, b })
}

fn row(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.9}")).collect();
    format!("[{}]", items.join(", "))
}

fn matrix(m: &Matrix3<f64>) -> String {
    let rows: Vec<String> = (0..3)
        .map(|i| row(&[m[(i, 0)], m[(i, 1)], m[(i, 2)]]))
        .collect();
    format!("[{}]", rows.join(", "))
}

fn vector(v: &Vector3<f64>) -> String {
    row(&[v[0], v[1], v[2]])
}

fn matrix4(m: &Matrix4<f64>) -> String {
    let rows: Vec<String> = (0..4)
        .map(|i| row(&[m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]]))
        .collect();
    format!("[{}]", rows.join(", "))
}

/// The `[models]` table for `params` linearised at `u_mps` (TOML, with a comment saying how it
/// was made). The steering input is δr in the plant's (REMUS) sign; `auv-control` turns the
/// designed law into its bow-to-starboard convention by the sign of `steering_b[1]`.
pub fn models_toml(params: &VehicleParams, u_mps: f64) -> String {
    let (sa, sb) = linearised_steering(params, u_mps);
    let (da, db) = linearised_diving(params, u_mps);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# The plant's linearised models at U = {u_mps} m/s (`auv-sim linearise --speed {u_mps}`):"
    );
    let _ = writeln!(
        out,
        "# steering Eq. 15, x = [v r psi], input rudder (REMUS sign); diving Eq. 13, x = [q theta z], input x_m."
    );
    let _ = writeln!(out, "[models]");
    let _ = writeln!(out, "steering_a = {}", matrix(&sa));
    let _ = writeln!(out, "steering_b = {}", vector(&sb));
    let _ = writeln!(out, "diving_a = {}", matrix(&da));
    let _ = writeln!(out, "diving_b = {}", vector(&db));
    match vertical_model(params, u_mps) {
        Some(v) => {
            let t = &v.trim;
            let _ = writeln!(
                out,
                "# The plant's vertical plane about its trim (w {:.4} m/s, pitch {:.2}°, x_m {:.4} m, thrust {:.2} N),",
                t.heave_mps,
                t.pitch_rad.to_degrees(),
                t.mass_position_m,
                t.thrust_n
            );
            let _ = writeln!(
                out,
                "# x = [w q theta z], input x_m: the heave-integral depth law's model."
            );
            let _ = writeln!(out, "vertical_a = {}", matrix4(&v.a));
            let _ = writeln!(
                out,
                "vertical_b = {}",
                row(&[v.b[0], v.b[1], v.b[2], v.b[3]])
            );
        }
        None => {
            let _ = writeln!(
                out,
                "# No trim at {u_mps} m/s within the mass shifter's stroke: no vertical model."
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::DropWeightState;

    #[test]
    fn the_table_parses_back_into_the_models() {
        #[derive(serde::Deserialize)]
        struct File {
            models: Models,
        }
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct Models {
            steering_a: [[f64; 3]; 3],
            steering_b: [f64; 3],
            diving_a: [[f64; 3]; 3],
            diving_b: [f64; 3],
        }
        let p = VehicleParams::default();
        let text = models_toml(&p, 1.543);
        let f: File = toml::from_str(&text).unwrap();
        let (sa, _) = linearised_steering(&p, 1.543);
        let (_, db) = linearised_diving(&p, 1.543);
        assert!((f.models.steering_a[1][0] - sa[(1, 0)]).abs() < 1e-8);
        assert!((f.models.diving_b[0] - db[0]).abs() < 1e-8);
        // docs/vehicle-model.md §5: A2[1][0] = −3.66699, B1 = −2.33549.
        assert!((f.models.steering_a[1][0] + 3.66699).abs() < 1e-4);
        assert!((f.models.diving_b[0] + 2.33549).abs() < 1e-4);
    }

    #[test]
    fn the_plant_trims_with_the_mass_aft_and_is_unstable_in_pitch() {
        let p = VehicleParams::default();
        let v = vertical_model(&p, 1.5).unwrap();
        // B − W = 1.55 N is carried by lift at a small negative angle of attack (w = −(B − W) /
        // (|Z_uw| U) ≈ −0.036 m/s, −0.033 with the other terms); its Munk moment needs the mass
        // aft, −0.043 m (docs/vehicle-model.md caveat 5).
        assert!(
            v.trim.heave_mps < -0.03 && v.trim.heave_mps > -0.04,
            "{v:?}"
        );
        assert!(
            v.trim.mass_position_m < -0.035 && v.trim.mass_position_m > -0.05,
            "{v:?}"
        );
        // ẇ/w from the lift, q̇/w from the Munk moment (positive: unstable), q̇/x_m = M_xm/(I_y − M_q̇).
        assert!(v.a[(0, 0)] < -0.5 && v.a[(1, 0)] > 3.0, "{}", v.a);
        assert!((v.b[1] + 2.33).abs() < 0.05, "{}", v.b);
        // ż = w − U θ.
        assert!((v.a[(3, 0)] - 1.0).abs() < 0.01 && (v.a[(3, 2)] + 1.5).abs() < 0.01);
        // Neutral buoyancy trims level with the mass centred.
        let mut neutral = p.clone();
        neutral.rigid_body.buoyancy_n = neutral.weight_n(DropWeightState::Attached);
        let n = vertical_model(&neutral, 1.5).unwrap();
        assert!(n.trim.mass_position_m.abs() < 1e-6 && n.trim.pitch_rad.abs() < 1e-6);
        let text = models_toml(&p, 1.5);
        assert!(text.contains("vertical_a = [[") && text.contains("vertical_b = ["));
    }
}
