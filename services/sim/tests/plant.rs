//! Behaviour of the vehicle plant against hand calculations (docs/vehicle-model.md).
//!
//! Step sizes: the shipped rate is 1 kHz; runs longer than a minute of simulated time use a
//! coarser step (stated per test) to keep the unoptimised test build fast. RK4 at those steps is
//! far inside its accuracy for the modes involved (slowest-to-fastest periods 1-8 s vs steps of
//! 5-10 ms), and `rk4_at_1_khz_and_2_khz_agree` checks convergence at the shipped rate.

use std::f64::consts::FRAC_PI_6;

use auv_sim::plant::{
    ActuatorInputs, DropWeightState, Plant, PlantState, VehicleParams, floating_depth_m,
    linearised_diving, linearised_steering,
};

/// The shipped parameters with the buoyancy set equal to the weight: the vehicle neither rises
/// nor sinks, so a test can stay submerged at zero speed.
fn neutral() -> VehicleParams {
    let mut p = VehicleParams::default();
    p.rigid_body.buoyancy_n = p.weight_n(DropWeightState::Attached);
    p
}

fn idle() -> ActuatorInputs {
    ActuatorInputs::default()
}

/// A stiff PD position servo for the moving mass (what the mass-shifter service does), used
/// where a test needs the mass held near a position.
fn mass_servo(s: &PlantState, target_m: f64) -> f64 {
    -500.0 * (s.mass_position_m - target_m) - 60.0 * s.mass_velocity_mps
}

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

#[test]
fn shipped_config_parses_and_equals_default() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/vehicle.toml");
    let loaded = VehicleParams::load(&path).unwrap();
    assert_eq!(loaded, VehicleParams::default());
}

#[test]
fn bad_values_name_their_field() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/vehicle.toml"),
    )
    .unwrap();
    let cases = [
        ("mass_kg = 31.5", "mass_kg = -31.5", "rigid_body.mass_kg"),
        ("stroke_m = 0.1", "stroke_m = 0.0", "mass_shifter.stroke_m"),
        (
            "time_constant_s = 0.15",
            "time_constant_s = -1.0",
            "thruster.time_constant_s",
        ),
        ("z_ww = -131.0", "z_ww = 131.0", "hydrodynamics.z_ww"),
        ("slice_count = 16", "slice_count = 0", "surface.slice_count"),
        // Wrong type, unknown field, missing field: named by their path.
        (
            "mass_kg = 31.5",
            "mass_kg = \"heavy\"",
            "rigid_body.mass_kg",
        ),
        (
            "max_rate_rad_s = 3.5",
            "max_rate_rad_s = 3.5\nmax_rate_dps = 200.0",
            "max_rate_dps",
        ),
        ("rate_hz = 1000.0", "", "rate_hz"),
    ];
    for (from, to, field) in cases {
        assert!(text.contains(from), "{from}");
        let err = VehicleParams::from_toml_str(&text.replacen(from, to, 1))
            .expect_err(to)
            .to_string();
        assert!(err.contains(field), "`{to}` gave: {err}");
    }
    // Plant::new validates too.
    let mut p = VehicleParams::default();
    p.mass_shifter.mass_kg = 40.0;
    let err = Plant::new(p, PlantState::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("mass_shifter.mass_kg"), "{err}");
}

/// Released at rest at 2 m depth with zero inputs, the positively buoyant vehicle rises, does
/// not leave the water, and settles floating level at the equilibrium where the submerged
/// fraction of its section is W/B. Bounds: the heave mode at the surface has ω ≈ 3.1 rad/s and
/// damping ratio ≈ 0.28, so its time constant is about 1 s and 100 s after arrival nothing of it
/// is left above 1e-6 m; the bounds below leave room for the slow pitch/surge creep that
/// quadratic drag alone damps.
#[test]
fn released_at_depth_rises_and_settles_floating() {
    let p = VehicleParams::default();
    let z_eq = floating_depth_m(&p).unwrap();
    let radius = 0.5 * p.rigid_body.diameter_m;
    let mut plant = Plant::new(p, PlantState::at_rest([0.0, 0.0, 2.0], [0.0; 3])).unwrap();
    assert!(!plant.gps_antenna_out_of_water());
    let dt = 0.005;
    let mut min_depth = f64::INFINITY;
    let mut min_fraction: f64 = 1.0;
    let mut reached_surface_s = None;
    for _ in 0..(120.0 / dt) as usize {
        plant.step(idle(), dt);
        min_depth = min_depth.min(plant.depth_m());
        min_fraction = min_fraction.min(plant.kinematics().submerged_fraction);
        if reached_surface_s.is_none() && plant.depth_m() < radius {
            reached_surface_s = Some(plant.time_s());
        }
    }
    let s = *plant.state();
    println!(
        "floating: z_eq {z_eq:.6} m, final z {:.6} m, w {:.2e} m/s, theta {:.4} deg, phi {:.4} deg, \
         min z {min_depth:.4} m, min submerged fraction {min_fraction:.4}, surface reached at {:?} s",
        s.eta[2],
        s.nu[2],
        deg(s.eta[4]),
        deg(s.eta[3]),
        reached_surface_s
    );
    assert!((s.eta[2] - z_eq).abs() < 1e-3, "z {} vs {z_eq}", s.eta[2]);
    assert!(s.nu[2].abs() < 1e-3);
    assert!(deg(s.eta[4]).abs() < 0.1 && deg(s.eta[3]).abs() < 0.1);
    // Never out of the water: the overshoot above equilibrium stays a fraction of the radius.
    assert!(min_fraction > 0.8, "{min_fraction}");
    assert!(min_depth > z_eq - radius, "{min_depth}");
    assert!(plant.gps_antenna_out_of_water());
    // The terminal ascent speed sqrt((B - W)/|Z_ww|) = 0.109 m/s brings it up the 1.91 m to
    // the surface in roughly 18 s (plus the acceleration phase).
    let t = reached_surface_s.unwrap();
    assert!(t > 16.0 && t < 26.0, "{t}");
}

/// Placed at rest at the floating equilibrium, it stays there, and an ideal accelerometer at
/// the origin reads (0, 0, -g).
#[test]
fn at_rest_on_the_surface_stays_put_and_reads_minus_g() {
    let p = VehicleParams::default();
    let state = PlantState::floating(&p);
    let mut plant = Plant::new(p, state).unwrap();
    let f = plant.specific_force_body_mps2();
    assert!(
        f[0].abs() < 1e-9 && f[1].abs() < 1e-9 && (f[2] + 9.81).abs() < 1e-9,
        "{f:?}"
    );
    for _ in 0..10_000 {
        plant.step(idle(), 0.001);
    }
    assert!((plant.depth_m() - state.eta[2]).abs() < 1e-9);
    assert!(plant.state().nu.iter().all(|v| v.abs() < 1e-9));
    assert!(plant.gps_antenna_out_of_water());
}

/// How long (s) the shipped vehicle takes from rest 5 m deep, the mass held on its forward stop
/// (+0.1 m, nose down) and no thrust, with the drop weight on or let go at the start: to bring
/// its CB up to 1 m depth, and to break the surface (some of the hull out of the water); `None`
/// for what it does not do within `limit_s`. At the shipped 1 kHz.
fn rise_with_the_mass_forward_s(
    drop_weight: DropWeightState,
    limit_s: f64,
) -> (Option<f64>, Option<f64>) {
    let p = VehicleParams::default();
    let dt = p.dt_s();
    let mut state = PlantState::at_rest([0.0, 0.0, 5.0], [0.0; 3]);
    state.mass_position_m = 0.1;
    let mut plant = Plant::new(p, state).unwrap();
    if drop_weight == DropWeightState::Released {
        plant.release_drop_weight();
    }
    assert_eq!(plant.drop_weight(), drop_weight);
    // Stuck forward: the motor keeps it on the stop.
    let push = ActuatorInputs {
        mass_motor_force_n: 20.0,
        ..idle()
    };
    let (mut at_1_m_s, mut surfaced_s) = (None, None);
    let mut deepest_m = plant.depth_m();
    for _ in 0..(limit_s / dt) as usize {
        plant.step(push, dt);
        assert_eq!(plant.state().mass_position_m, 0.1);
        deepest_m = deepest_m.max(plant.depth_m());
        if at_1_m_s.is_none() && plant.depth_m() <= 1.0 {
            at_1_m_s = Some(plant.time_s());
            println!(
                "mass forward, drop weight {drop_weight:?}: 1 m depth at {:.2} s, pitch {:.1} deg",
                plant.time_s(),
                deg(plant.state().eta[4])
            );
        }
        if plant.kinematics().submerged_fraction < 1.0 {
            surfaced_s = Some(plant.time_s());
            break;
        }
    }
    println!(
        "mass forward, drop weight {drop_weight:?}: {} at {:.2} s, depth {:.3} m, pitch {:.1} deg, \
         deepest {deepest_m:.4} m",
        if surfaced_s.is_some() {
            "breaks the surface"
        } else {
            "still under"
        },
        plant.time_s(),
        plant.depth_m(),
        deg(plant.state().eta[4])
    );
    (at_1_m_s, surfaced_s)
}

/// What the drop weight is for: rising even with the mass stuck forward. Attached, the shipped
/// vehicle is only 0.5 % buoyant (B - W = 1.55 N): nose down (13-19°), it still creeps up,
/// sliding aft along its axis (measured: 5 m to 1 m in 25.9 s, the surface broken at 29.3 s).
/// Without its 1 kg, B - W = 11.36 N (7.3 times as much) and it rises about twice as fast
/// (12.5 s, 15.2 s), flatter: the faster oblique rise's Munk moment holds the nose up against
/// the CG. Bounds with margins on both:
/// released, 1 m within 15 s; attached, not within 20 s; and released, it breaks the surface
/// first.
#[test]
fn releasing_the_drop_weight_brings_the_vehicle_up_faster_with_the_mass_stuck_forward() {
    let limit_s = 60.0;
    let (attached_1_m_s, attached_surface_s) =
        rise_with_the_mass_forward_s(DropWeightState::Attached, limit_s);
    let (released_1_m_s, released_surface_s) =
        rise_with_the_mass_forward_s(DropWeightState::Released, limit_s);
    println!(
        "from 5 m with the mass forward, to 1 m: attached {attached_1_m_s:?} s, released \
         {released_1_m_s:?} s; to the surface: attached {attached_surface_s:?} s, released \
         {released_surface_s:?} s"
    );
    let released_1_m_s = released_1_m_s.expect("released, it reaches 1 m");
    assert!(released_1_m_s < 15.0, "released: {released_1_m_s} s");
    let attached_1_m_s = attached_1_m_s.unwrap_or(f64::INFINITY);
    assert!(attached_1_m_s > 20.0, "attached: {attached_1_m_s} s");
    let released_surface_s = released_surface_s.expect("released, it surfaces");
    assert!(released_surface_s < attached_surface_s.unwrap_or(f64::INFINITY));
}

/// Held submerged at zero speed (neutral buoyancy) with the mass against either end stop, the
/// pitch settles where M_HS = -z_g W sin θ - x_g W cos θ = 0: tan θ = -x_g / z_g with
/// x_g = m_m x_m / m (x_g0 = 0): θ = ∓22.04° for x_m = ±0.1 m (mass forward → nose down).
/// Tolerance 0.5° on the angle at 300 s: all that is left then is the tail of the pitch
/// oscillation (ω = 0.76 rad/s; at zero speed only the quadratic M_qq damps it), estimated
/// below 0.1°; and 0.05° on the middle of that swing.
#[test]
fn static_pitch_at_full_stroke_matches_hand_calculation() {
    let p = neutral();
    let dt = 0.01;
    for x_m in [0.1, -0.1] {
        let mut state = PlantState::at_rest([0.0, 0.0, 10.0], [0.0; 3]);
        state.mass_position_m = x_m;
        let mut plant = Plant::new(p.clone(), state).unwrap();
        // Keep pushing the mass into its stop.
        let push = ActuatorInputs {
            mass_motor_force_n: 20.0 * x_m.signum(),
            ..idle()
        };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let steps = (300.0 / dt) as usize;
        for i in 0..steps {
            plant.step(push, dt);
            // The last 20 s span more than two periods of the residual oscillation (8.3 s).
            if i >= steps - (20.0 / dt) as usize {
                lo = lo.min(plant.state().eta[4]);
                hi = hi.max(plant.state().eta[4]);
            }
        }
        let x_g = p.mass_shifter.mass_kg * x_m / p.rigid_body.mass_kg;
        let expected = (-x_g / p.rigid_body.cg_body_m[2]).atan();
        let theta = plant.state().eta[4];
        let mid = 0.5 * (lo + hi);
        println!(
            "static pitch x_m {x_m:+}: {:.3} deg at 300 s, {:.4} deg mid-swing over the last 20 s \
             (residual swing ±{:.3} deg), hand {:.4} deg",
            deg(theta),
            deg(mid),
            deg(0.5 * (hi - lo)),
            deg(expected),
        );
        assert_eq!(plant.state().mass_position_m, x_m);
        assert!(
            (deg(theta - expected)).abs() < 0.5,
            "{} vs {}",
            deg(theta),
            deg(expected)
        );
        assert!(
            (deg(mid - expected)).abs() < 0.05,
            "{} vs {}",
            deg(mid),
            deg(expected)
        );
        assert_eq!(
            theta.signum(),
            -x_m.signum(),
            "mass forward must pitch the nose down"
        );
    }
}

/// Straight run at constant thrust: Eq. 56/57, (m - X_u̇) u̇ = X_u|u| u|u| + X_prop, so the
/// steady speed is sqrt(X_prop / |X_u|u||) (Eq. 57's 0.032/0.052 gives 1.625 for |X_u|u||;
/// the shipped REMUS value is 1.62, 0.15 % apart in speed) and from rest
/// u(t) = U tanh(t / τ) with τ = (m - X_u̇) / (|X_u|u|| U). Bounds: 1 % against Eq. 57 as
/// specified; 0.1 % against the shipped X_u|u|; τ within 1 % (a τ built on m alone, without
/// the added mass, would be 2.9 % off).
///
/// Eq. 57 assumes the run stays straight (v, w, q, r negligible). Open loop this vehicle does
/// not: the REMUS coefficients make it unstable in yaw and, at these speeds, in pitch (the Munk
/// moments beat the fins and the CG's righting moment, docs/vehicle-model.md), and the
/// thruster's roll moment and the CG's pitch lag under acceleration seed those modes, so within
/// seconds it circles and porpoises; so does the moving mass, which the acceleration pushes aft
/// (1.5 N at 20 N of thrust, more than the guide's 1 N of friction) and which then pitches the
/// nose up. With K_prop = 0, the CG on the axis (z_g = 0) and the mass clamped (guide friction
/// 1 kN) nothing breaks the symmetry of a straight run, which is then exactly the surge channel
/// Eq. 57 describes, through the full 6-DOF code (the clamped mass still counts in m).
#[test]
fn straight_run_reaches_the_eq57_speed() {
    let mut p = neutral();
    p.thruster.roll_moment_nm_per_n = 0.0;
    p.rigid_body.cg_body_m = [0.0; 3];
    p.mass_shifter.coulomb_friction_n = 1000.0;
    let m_eff = p.rigid_body.mass_kg - p.hydrodynamics.x_udot;
    let xuu = -p.hydrodynamics.x_uu;
    let dt = 0.005;
    for thrust in [10.0, 20.0] {
        let mut state = PlantState::at_rest([0.0, 0.0, 20.0], [0.0; 3]);
        state.thrust_n = thrust; // no motor lag, so the tanh law applies exactly
        let mut plant = Plant::new(p.clone(), state).unwrap();
        let u_ss = (thrust / xuu).sqrt();
        let tau = m_eff / (xuu * u_ss);
        let mut t_cross = None;
        let mut prev = (0.0, 0.0);
        let mut accel_check = None;
        for i in 0..(60.0 / dt) as usize {
            let s = *plant.state();
            let inputs = ActuatorInputs {
                thrust_cmd_n: thrust,
                ..idle()
            };
            if i == (2.0 / dt) as usize {
                // Accelerometer x at t = 2 s (level, no rotation: reads u̇) against a forward
                // difference of u.
                let f_x = plant.specific_force_body_mps2()[0];
                let u0 = s.nu[0];
                let mut probe = plant.clone();
                probe.step(inputs, dt);
                let u1 = probe.state().nu[0];
                accel_check = Some((f_x, (u1 - u0) / dt));
            }
            plant.step(inputs, dt);
            let (t, u) = (plant.time_s(), plant.state().nu[0]);
            let target = u_ss * 1f64.tanh();
            if t_cross.is_none() && u >= target {
                t_cross = Some(prev.0 + (t - prev.0) * (target - prev.1) / (u - prev.1));
            }
            prev = (t, u);
        }
        let u = plant.state().nu[0];
        let eq57 = (thrust / 1.625).sqrt();
        let t_cross = t_cross.unwrap();
        let (f_x, du) = accel_check.unwrap();
        println!(
            "surge X_prop {thrust} N: u {u:.5} m/s, Eq. 57 {eq57:.5} m/s ({:+.3} %), \
             tau measured {t_cross:.4} s vs {tau:.4} s, accel x {f_x:.5} vs du/dt {du:.5}",
            100.0 * (u / eq57 - 1.0),
        );
        let s = plant.state();
        assert!(
            s.nu[1..].iter().all(|v| *v == 0.0),
            "the run must stay straight: {s:?}"
        );
        assert!((u / eq57 - 1.0).abs() < 0.01);
        assert!((u / u_ss - 1.0).abs() < 0.001);
        assert!((t_cross / tau - 1.0).abs() < 0.01, "{t_cross} vs {tau}");
        // Forward one-sided difference over 5 ms: O(dt u̇') ≈ 1e-4 m/s².
        assert!((f_x - du).abs() < 1e-3, "{f_x} vs {du}");
    }
}

/// With zero inputs from a moving start (neutral buoyancy, deep, no current) the mechanical
/// energy (kinetic incl. added mass and the moving mass, plus the hydrostatic potential of the
/// CG below the CB) never increases: every non-conservative term of the REMUS set is
/// dissipative for u > 0 (docs/vehicle-model.md), the added-mass Coriolis terms do no work.
/// Tolerance per step: 1e-9 J against about 40 J (RK4's energy error per 1 ms step is orders
/// below this).
#[test]
fn energy_never_increases_without_inputs() {
    let p = neutral();
    let mut state = PlantState::at_rest([0.0, 0.0, 50.0], [0.2, 0.1, 0.0]);
    state.nu = [1.5, 0.2, -0.1, 0.3, 0.1, -0.2];
    let mut plant = Plant::new(p, state).unwrap();
    let e0 = plant.energy().total_j();
    let mut last = e0;
    let mut worst_rise: f64 = f64::NEG_INFINITY;
    for _ in 0..20_000 {
        plant.step(idle(), 0.001);
        let e = plant.energy().total_j();
        worst_rise = worst_rise.max(e - last);
        assert!(
            e <= last + 1e-9,
            "energy rose by {} J at t = {}",
            e - last,
            plant.time_s()
        );
        last = e;
    }
    println!("energy: {e0:.4} J -> {last:.4} J in 20 s, largest step change {worst_rise:.3e} J");
    assert!(last < 0.5 * e0);
}

/// Rudder +δ and -δ give mirror-image trajectories: y, φ, ψ, v, p, r change sign, the rest is
/// identical. The thruster's roll moment breaks the symmetry on purpose (it rolls one way), so
/// it is set to 0 here. Tolerance 1e-9 (the arithmetic is symmetric; anything above rounding is
/// a sign error).
#[test]
fn rudder_mirror_symmetry() {
    let mut p = neutral();
    p.thruster.roll_moment_nm_per_n = 0.0;
    let run = |delta: f64| {
        let mut state = PlantState::at_rest([0.0, 0.0, 10.0], [0.0; 3]);
        state.nu[0] = 1.5;
        state.thrust_n = 3.65;
        let mut plant = Plant::new(p.clone(), state).unwrap();
        let mut traj = Vec::new();
        for i in 0..12_000 {
            let s = *plant.state();
            let cmd = if i < 5000 { delta } else { -0.5 * delta };
            plant.step(
                ActuatorInputs {
                    rudder_cmd_rad: cmd,
                    thrust_cmd_n: 3.65,
                    mass_motor_force_n: mass_servo(&s, 0.0),
                },
                0.001,
            );
            if i % 100 == 0 {
                traj.push(*plant.state());
            }
        }
        traj
    };
    let (a, b) = (run(0.3), run(-0.3));
    let mut max_turn: f64 = 0.0;
    for (sa, sb) in a.iter().zip(&b) {
        for (i, sign) in [
            (0, 1.0),
            (1, -1.0),
            (2, 1.0),
            (3, -1.0),
            (4, 1.0),
            (5, -1.0),
        ] {
            assert!((sa.eta[i] - sign * sb.eta[i]).abs() < 1e-9, "eta[{i}]");
            assert!((sa.nu[i] - sign * sb.nu[i]).abs() < 1e-9, "nu[{i}]");
        }
        assert!((sa.rudder_rad + sb.rudder_rad).abs() < 1e-12);
        max_turn = max_turn.max(sa.eta[5].abs());
    }
    println!("mirror: largest heading change {:.1} deg", deg(max_turn));
    assert!(max_turn > 0.3, "the rudder must actually turn the vehicle");
}

/// Released at rest with 20° of roll, the roll oscillation (ω = sqrt(W z_g / (I_xx - K_ṗ)) =
/// 5.1 rad/s) decays: each 2 s window's peak is below the previous one's, and after 60 s the
/// amplitude is below 2° (the quadratic-damping estimate A0 / (1 + 0.43 (K_pp/I) ω A0 t) gives
/// 0.8°).
#[test]
fn roll_release_decays() {
    let p = neutral();
    let mut plant = Plant::new(
        p,
        PlantState::at_rest([0.0, 0.0, 10.0], [20f64.to_radians(), 0.0, 0.0]),
    )
    .unwrap();
    let dt = 0.005;
    let window = (2.0 / dt) as usize;
    let mut peaks = Vec::new();
    let mut peak: f64 = 0.0;
    for i in 1..=(60.0 / dt) as usize {
        plant.step(idle(), dt);
        peak = peak.max(plant.state().eta[3].abs());
        if i % window == 0 {
            peaks.push(peak);
            peak = 0.0;
        }
    }
    println!(
        "roll decay: window peaks {:.2} .. {:.2} deg",
        deg(peaks[0]),
        deg(*peaks.last().unwrap())
    );
    for w in peaks.windows(2) {
        assert!(w[1] < w[0], "{peaks:?}");
    }
    assert!(deg(*peaks.last().unwrap()) < 2.0);
}

/// A 10 s manoeuvre: thrust, a slow rudder sweep, the mass moved forward at 4 s by a PD servo.
/// The commands are computed every 10 ms and held in between (as the control loop and the
/// mass-shifter servo do on the vehicle), so runs at different step sizes see the same inputs.
fn maneuver(
    plant: &mut Plant,
    dt: f64,
    seconds: f64,
    record_every_s: f64,
) -> Vec<(f64, PlantState)> {
    let mut out = Vec::new();
    let every = (record_every_s / dt).round() as usize;
    let per_tick = (0.01 / dt).round() as usize;
    let mut inputs = idle();
    for i in 0..(seconds / dt).round() as usize {
        if i % per_tick == 0 {
            // Time from the tick count, not the summed step lengths, so that every step size
            // switches at the same tick.
            let t = (i / per_tick) as f64 * 0.01;
            let s = *plant.state();
            inputs = ActuatorInputs {
                rudder_cmd_rad: if t < 2.0 { 0.0 } else { 0.3 * (0.5 * t).sin() },
                thrust_cmd_n: 8.0,
                mass_motor_force_n: mass_servo(&s, if t < 4.0 { 0.0 } else { 0.06 }),
            };
        }
        plant.step(inputs, dt);
        if (i + 1) % every == 0 {
            out.push((plant.time_s(), *plant.state()));
        }
    }
    out
}

/// Same parameters, initial state and inputs: bit-identical trajectories.
#[test]
fn same_inputs_give_bit_identical_trajectories() {
    let start = {
        let mut s = PlantState::at_rest([0.0, 0.0, 5.0], [0.0; 3]);
        s.nu[0] = 1.0;
        s
    };
    let run = || {
        let mut plant = Plant::new(VehicleParams::default(), start).unwrap();
        maneuver(&mut plant, 0.001, 6.0, 0.01)
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), b.len());
    for ((ta, sa), (tb, sb)) in a.iter().zip(&b) {
        assert_eq!(ta.to_bits(), tb.to_bits());
        for i in 0..6 {
            assert_eq!(sa.eta[i].to_bits(), sb.eta[i].to_bits());
            assert_eq!(sa.nu[i].to_bits(), sb.nu[i].to_bits());
        }
        assert_eq!(sa.mass_position_m.to_bits(), sb.mass_position_m.to_bits());
        assert_eq!(sa.thrust_n.to_bits(), sb.thrust_n.to_bits());
    }
}

/// RK4 at 1 kHz and at 2 kHz agree over a 10 s manoeuvre (rudder, thrust, mass moves with
/// stick-slip, the vehicle dives and turns through 110°): position within 0.1 mm, angles within
/// 5e-5 rad (a margin of about 5 over the difference between the two, although the open-loop
/// vehicle is unstable and amplifies any difference), and the 2 ms step is further off than the
/// 1 ms one, i.e. the integration converges. (The rudder reaching its target inside a step is a
/// kink RK4 sees at first order; the rest is fourth order.)
#[test]
fn rk4_at_1_khz_and_2_khz_agree() {
    let start = {
        let mut s = PlantState::at_rest([0.0, 0.0, 5.0], [0.0; 3]);
        s.nu[0] = 1.2;
        s
    };
    let run = |dt: f64| {
        let mut plant = Plant::new(VehicleParams::default(), start).unwrap();
        maneuver(&mut plant, dt, 10.0, 0.1)
    };
    let (a, b, c) = (run(0.001), run(0.0005), run(0.002));
    let diff = |x: &[(f64, PlantState)], y: &[(f64, PlantState)]| {
        let (mut pos, mut ang): (f64, f64) = (0.0, 0.0);
        for ((tx, sx), (ty, sy)) in x.iter().zip(y) {
            assert!((tx - ty).abs() < 1e-9);
            for i in 0..3 {
                pos = pos.max((sx.eta[i] - sy.eta[i]).abs());
                ang = ang.max((sx.eta[3 + i] - sy.eta[3 + i]).abs());
            }
        }
        (pos, ang)
    };
    let (pos, ang) = diff(&a, &b);
    let (pos2, ang2) = diff(&c, &b);
    let last = a.last().unwrap().1;
    println!(
        "convergence: 1 kHz vs 2 kHz: {pos:.2e} m, {ang:.2e} rad; 500 Hz vs 2 kHz: {pos2:.2e} m, {ang2:.2e} rad; \
         final x {:.2} y {:.2} z {:.2} psi {:.1} deg",
        last.eta[0],
        last.eta[1],
        last.eta[2],
        deg(last.eta[5])
    );
    assert!(pos < 1e-4 && ang < 5e-5);
    assert!(pos2 > pos && ang2 > ang);
}

/// A huge motor force is clipped, and the mass stops at the end stops without penetrating,
/// its velocity zeroed there; then it goes to the other stop.
#[test]
fn mass_stroke_limits_hold_under_a_large_motor_force() {
    let p = neutral();
    let max_f = p.mass_shifter.max_motor_force_n;
    let mut plant = Plant::new(p, PlantState::at_rest([0.0, 0.0, 10.0], [0.0; 3])).unwrap();
    let dt = 0.001;
    let mut arrival = None;
    for force in [1000.0, -1000.0] {
        let stop = 0.1 * f64::signum(force);
        for _ in 0..3000 {
            plant.step(
                ActuatorInputs {
                    mass_motor_force_n: force,
                    ..idle()
                },
                dt,
            );
            let s = plant.state();
            assert!(s.mass_position_m.abs() <= 0.1, "{}", s.mass_position_m);
            assert_eq!(
                plant.applied_inputs().mass_motor_force_n,
                max_f * force.signum()
            );
            if s.mass_position_m == stop && arrival.is_none() {
                arrival = Some(plant.time_s());
            }
        }
        let s = plant.state();
        assert_eq!(s.mass_position_m, stop);
        assert_eq!(s.mass_velocity_mps, 0.0);
        assert!(plant.kinematics().mass_locked);
    }
    // From rest at mid-stroke: (50 - 1) N / 2.5 kg ≈ 19.6 m/s² (less the hull's recoil share)
    // covers 0.1 m in about 0.1 s.
    let t = arrival.unwrap();
    println!("mass reached the forward stop after {t:.3} s");
    assert!(t > 0.08 && t < 0.13, "{t}");
}

/// The rudder never passes ±30° and never slews faster than its rate limit; it reaches the stop
/// after (π/6) / 3.5 = 0.150 s.
#[test]
fn rudder_respects_stop_and_rate_limit() {
    let p = neutral();
    let rate = p.rudder.max_rate_rad_s;
    let mut state = PlantState::at_rest([0.0, 0.0, 10.0], [0.0; 3]);
    state.nu[0] = 1.5;
    let mut plant = Plant::new(p, state).unwrap();
    let dt = 0.001;
    let mut last = 0.0;
    let mut at_stop = None;
    for i in 0..1000 {
        let cmd = if i < 500 { 2.0 } else { -2.0 };
        plant.step(
            ActuatorInputs {
                rudder_cmd_rad: cmd,
                ..idle()
            },
            dt,
        );
        let d = plant.state().rudder_rad;
        assert!(d.abs() <= FRAC_PI_6 + 1e-15, "{d}");
        assert!((d - last).abs() <= rate * dt + 1e-15);
        if at_stop.is_none() && d == FRAC_PI_6 {
            at_stop = Some(plant.time_s());
        }
        last = d;
    }
    assert_eq!(plant.state().rudder_rad, -FRAC_PI_6);
    let t = at_stop.unwrap();
    assert!((t - FRAC_PI_6 / rate).abs() <= dt, "{t}");
}

/// Thrust follows a first-order lag: 1 - 1/e of a step after one time constant (RK4 on a linear
/// ODE at dt/τ = 1/150: error ~1e-12), and saturates at +36.28 N / -18 N.
#[test]
fn thrust_follows_first_order_lag_and_saturates() {
    let p = neutral();
    let tau = p.thruster.time_constant_s;
    let (fwd, rev) = (p.thruster.max_forward_n, p.thruster.max_reverse_n);
    let mut plant = Plant::new(p, PlantState::at_rest([0.0, 0.0, 10.0], [0.0; 3])).unwrap();
    let dt = 0.001;
    let cmd = |t: f64| ActuatorInputs {
        thrust_cmd_n: t,
        ..idle()
    };
    for _ in 0..(tau / dt).round() as usize {
        plant.step(cmd(20.0), dt);
    }
    let expected = 20.0 * (1.0 - (-1.0f64).exp());
    assert!(
        (plant.state().thrust_n - expected).abs() < 1e-9,
        "{}",
        plant.state().thrust_n
    );
    let mut peak: f64 = 0.0;
    for _ in 0..3000 {
        plant.step(cmd(1000.0), dt);
        peak = peak.max(plant.state().thrust_n);
    }
    assert!(peak <= fwd && (plant.state().thrust_n - fwd).abs() < 1e-6);
    for _ in 0..3000 {
        plant.step(cmd(-1000.0), dt);
    }
    assert!((plant.state().thrust_n + rev).abs() < 1e-6);
}

/// With a current, a vehicle at rest relative to the water drifts with it: ground velocity =
/// current, water velocity 0, position moves by current · t exactly.
#[test]
fn current_carries_a_vehicle_at_rest_in_the_water() {
    let mut p = neutral();
    p.water.current_ned_mps = [0.3, -0.2, 0.0];
    let mut plant = Plant::new(p, PlantState::at_rest([0.0, 0.0, 10.0], [0.0, 0.0, 1.0])).unwrap();
    for _ in 0..10_000 {
        plant.step(idle(), 0.001);
    }
    let s = plant.state();
    assert!((s.eta[0] - 3.0).abs() < 1e-9 && (s.eta[1] + 2.0).abs() < 1e-9);
    let k = plant.kinematics();
    assert!(
        (k.velocity_ned_mps[0] - 0.3).abs() < 1e-12 && (k.velocity_ned_mps[1] + 0.2).abs() < 1e-12
    );
    assert!(k.water_velocity_ned_mps.iter().all(|v| v.abs() < 1e-12));
    // In body axes (ψ = 1 rad): R^T (0.3, -0.2, 0).
    let (s1, c1) = 1f64.sin_cos();
    assert!((k.ground_velocity_body_mps[0] - (0.3 * c1 - 0.2 * s1)).abs() < 1e-12);
    assert!((k.ground_velocity_body_mps[1] - (-0.3 * s1 - 0.2 * c1)).abs() < 1e-12);
    assert!(plant.set_current_ned_mps([0.0, 0.0, 0.1]).is_err());
}

/// Eq. 13 and Eq. 15 entries equal the hand computation from the parameters, and the
/// open-loop structure holds (z and ψ are pure integrators: third columns zero).
#[test]
fn linearised_models_match_hand_computation() {
    let p = VehicleParams::default();
    let u = 1.543;
    let (a, b) = linearised_diving(&p, u);
    // By hand: I_y - M_q̇ = 5.621 + 4.88 = 10.501; M_q = 1.543 (-2.00) = -3.086;
    // W z_g = 309.015 (0.0196) = 6.056694; M_xm = -309.015 (2.5) / 31.5 = -24.525.
    let iy = 5.621 + 4.88;
    let expect_a = [
        [-3.086 / iy, -309.015 * 0.0196 / iy, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.543, 0.0],
    ];
    let expect_b = [-309.015 * 2.5 / 31.5 / iy, 0.0, 0.0];
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (a[(i, j)] - expect_a[i][j]).abs() < 1e-9,
                "A1[{i}][{j}] = {}",
                a[(i, j)]
            );
        }
        assert!((b[i] - expect_b[i]).abs() < 1e-9);
    }
    assert!((a[(0, 0)] + 0.29388).abs() < 1e-4 && (a[(0, 1)] + 0.57677).abs() < 1e-4);
    assert!((b[0] + 2.33549).abs() < 1e-4);
    assert!(b[0] < 0.0, "mass forward must pitch nose down");

    let (a, b) = linearised_steering(&p, u);
    // By hand: [[m - Y_v̇, -Y_ṙ], [-N_v̇, I_z - N_ṙ]] = [[67.0, -1.93], [-1.93, 10.501]],
    // inverse = [[10.501, 1.93], [1.93, 67.0]] / det, det = 67.0 (10.501) - 1.93² = 699.8421.
    let det = 67.0 * iy - 1.93 * 1.93;
    let inv = [[iy / det, 1.93 / det], [1.93 / det, 67.0 / det]];
    let n = [[u * -28.6, u * 5.22 - 31.5 * u], [u * -24.0, u * -2.00]];
    let d = [u * u * 9.64, u * u * -6.15];
    for i in 0..2 {
        for j in 0..2 {
            let e = inv[i][0] * n[0][j] + inv[i][1] * n[1][j];
            assert!((a[(i, j)] - e).abs() < 1e-9, "A2[{i}][{j}]");
        }
        let e = inv[i][0] * d[0] + inv[i][1] * d[1];
        assert!((b[i] - e).abs() < 1e-9, "B2[{i}]");
        assert_eq!(a[(i, 2)], 0.0);
    }
    assert_eq!([a[(2, 0)], a[(2, 1)], a[(2, 2)]], [0.0, 1.0, 0.0]);
    assert_eq!(b[2], 0.0);
    println!(
        "A1 = {a:.5}B1 = {b:.5}",
        a = linearised_diving(&p, u).0,
        b = linearised_diving(&p, u).1
    );
    println!("A2 = {a:.5}B2 = {b:.5}");
}
