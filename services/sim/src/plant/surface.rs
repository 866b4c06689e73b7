//! The surface model: how much of the hull is under water, the buoyancy and its moment, and the
//! heave damping at the waterline.
//!
//! The hull is a cylinder of the vehicle's length and diameter, its axis through the CB, cut
//! into `surface.slice_count` equal slices along its length. The full buoyancy `B` is spread
//! evenly over the slices (so fully submerged it acts at the CB, as Eq. 10 assumes). Slice `i`,
//! centred at body `(s_i, 0, 0)`, has its axis at depth `z_i = z + s_i (R^T e_z)_x = z - s_i
//! sin θ` and carries `B/N` times the submerged fraction of a circle of the hull's radius whose
//! centre is at `z_i` (the exact circular-segment area; the slice's tilt is ignored). Each
//! slice's buoyancy acts vertically at its centre, so a hull with its nose out of water gets a
//! nose-down moment, and at the surface the waterplane gives pitch stiffness. Where a slice
//! crosses the waterline it also gets a linear vertical damping force `-c/N · (width/diameter) ·
//! ż_i` (`c = surface.heave_damping_n_s_per_m`), standing in for the wave-making damping that
//! makes a floating body settle; it vanishes when the slice is fully under or fully out of water.

use nalgebra::{Vector3, Vector6};

use super::params::{DropWeightState, VehicleParams};

/// Fraction of a circle of radius `radius_m` under water when its centre is at depth
/// `axis_depth_m` (negative: above the surface). 0 above `-radius`, 1 below `+radius`.
pub fn submerged_fraction(axis_depth_m: f64, radius_m: f64) -> f64 {
    let z = axis_depth_m / radius_m;
    if z >= 1.0 {
        1.0
    } else if z <= -1.0 {
        0.0
    } else {
        ((-z).acos() + z * (1.0 - z * z).sqrt()) / std::f64::consts::PI
    }
}

/// Width of the waterline chord over the diameter for the same circle (0 when it does not
/// cross the surface, 1 when its centre is on it).
pub fn waterline_width_fraction(axis_depth_m: f64, radius_m: f64) -> f64 {
    let z = axis_depth_m / radius_m;
    if z.abs() >= 1.0 {
        0.0
    } else {
        (1.0 - z * z).sqrt()
    }
}

/// Depth of the CB (m) at which the level vehicle, drop weight attached, floats: where the
/// submerged fraction equals `W/B`. `None` if it does not float (`B <= W`).
pub fn floating_depth_m(p: &VehicleParams) -> Option<f64> {
    let target = p.weight_n(DropWeightState::Attached) / p.rigid_body.buoyancy_n;
    if target >= 1.0 {
        return None;
    }
    let r = 0.5 * p.rigid_body.diameter_m;
    let (mut lo, mut hi) = (-r, r);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if submerged_fraction(mid, r) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Buoyancy force and moment (and the waterline damping), in body axes about the CB.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hydrostatic {
    pub force: Vector6<f64>,
    pub submerged_fraction: f64,
}

/// See the module documentation. `depth_m` is the CB's depth, `g_b = R^T e_z`, `v` and `om` the
/// body velocity and rates.
pub(crate) fn buoyancy_and_damping(
    p: &VehicleParams,
    depth_m: f64,
    g_b: &Vector3<f64>,
    v: &Vector3<f64>,
    om: &Vector3<f64>,
) -> Hydrostatic {
    let b = p.rigid_body.buoyancy_n;
    let radius = 0.5 * p.rigid_body.diameter_m;
    let length = p.rigid_body.length_m;
    // Fully submerged (every slice centre at least a radius deep): B at the CB, no moment.
    if depth_m - g_b.x.abs() * 0.5 * length >= radius {
        let fb = -g_b * b;
        return Hydrostatic {
            force: Vector6::new(fb.x, fb.y, fb.z, 0.0, 0.0, 0.0),
            submerged_fraction: 1.0,
        };
    }
    let n = p.surface.slice_count.max(1);
    let nf = f64::from(n);
    let c = p.surface.heave_damping_n_s_per_m / nf;
    let (mut frac_sum, mut frac_moment) = (0.0, 0.0);
    let (mut damp_sum, mut damp_moment) = (0.0, 0.0);
    for i in 0..n {
        let s = length * ((f64::from(i) + 0.5) / nf - 0.5);
        let z_i = depth_m + g_b.x * s;
        let f = submerged_fraction(z_i, radius);
        frac_sum += f;
        frac_moment += f * s;
        let width = waterline_width_fraction(z_i, radius);
        if width > 0.0 {
            // Vertical (NED) velocity of the slice centre: (R (v + ω × s e_x))_z.
            let zdot = g_b.dot(&(v + Vector3::new(0.0, om.z * s, -om.y * s)));
            let fz = -c * width * zdot;
            damp_sum += fz;
            damp_moment += fz * s;
        }
    }
    // Buoyancy: Σ -(B/N) f_i g_b, moment Σ s_i e_x × (-(B/N) f_i g_b).
    // Damping: Σ fz_i g_b, moment Σ s_i e_x × (fz_i g_b). With e_x × g_b = (0, -g_z, g_y).
    let vertical = damp_sum - b / nf * frac_sum;
    let moment_arm = damp_moment - b / nf * frac_moment;
    let force = g_b * vertical;
    Hydrostatic {
        force: Vector6::new(
            force.x,
            force.y,
            force.z,
            0.0,
            -g_b.z * moment_arm,
            g_b.y * moment_arm,
        ),
        submerged_fraction: frac_sum / nf,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_fraction_and_waterline() {
        let r = 0.09;
        assert_eq!(submerged_fraction(0.2, r), 1.0);
        assert_eq!(submerged_fraction(-0.2, r), 0.0);
        assert!((submerged_fraction(0.0, r) - 0.5).abs() < 1e-15);
        // Symmetry: f(z) + f(-z) = 1; monotonic.
        let mut last = 0.0;
        for i in 0..=100 {
            let z = -r + 2.0 * r * f64::from(i) / 100.0;
            let f = submerged_fraction(z, r);
            assert!((f + submerged_fraction(-z, r) - 1.0).abs() < 1e-12);
            assert!(f >= last);
            last = f;
        }
        assert_eq!(waterline_width_fraction(0.0, r), 1.0);
        assert_eq!(waterline_width_fraction(0.1, r), 0.0);
    }

    #[test]
    fn floats_with_the_hull_top_just_out_of_water() {
        let p = VehicleParams::default();
        let z = floating_depth_m(&p).unwrap();
        let r = 0.5 * p.rigid_body.diameter_m;
        let w = p.weight_n(DropWeightState::Attached);
        assert!((submerged_fraction(z, r) - w / p.rigid_body.buoyancy_n).abs() < 1e-12);
        // W/B = 0.990: 1 % of the section is dry, a cap about 6 mm high.
        assert!(z > 0.08 && z < r, "{z}");
        let mut sinks = p.clone();
        sinks.rigid_body.buoyancy_n = sinks.weight_n(DropWeightState::Attached);
        assert!(floating_depth_m(&sinks).is_none());
    }

    /// Level and at rest at the floating depth the forces balance; slices with the nose out
    /// give a nose-down moment.
    #[test]
    fn buoyancy_balances_at_the_floating_depth_and_pitches_an_emerged_nose_down() {
        let p = VehicleParams::default();
        let z = floating_depth_m(&p).unwrap();
        let g_b = Vector3::new(0.0, 0.0, 1.0);
        let h = buoyancy_and_damping(&p, z, &g_b, &Vector3::zeros(), &Vector3::zeros());
        assert!((h.force[2] + p.weight_n(DropWeightState::Attached)).abs() < 1e-9);
        assert!(h.force[4].abs() < 1e-12);
        // Nose up 10°: the nose rises out of the water, its buoyancy is lost: M < 0.
        let theta: f64 = 10f64.to_radians();
        let g_b = Vector3::new(-theta.sin(), 0.0, theta.cos());
        let h = buoyancy_and_damping(&p, z, &g_b, &Vector3::zeros(), &Vector3::zeros());
        assert!(h.force[4] < -1.0, "{}", h.force[4]);
    }
}
