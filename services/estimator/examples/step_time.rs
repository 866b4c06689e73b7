//! The filter's compute per IMU step, without the bus: 200 000 steps of a vehicle at rest
//! turning slowly (3 °/s), a GPS fix every 20th step, timed one by one after the 10 s alignment
//! (2000 steps). `cargo run --release -p auv-estimator --example step_time` prints the mean and
//! percentiles in µs.

use auv_estimator::{Config, Estimator, GpsFix, ImuSample};
use std::time::Instant;

fn main() {
    let mut f = Estimator::new(Config::default()).unwrap();
    let mut rng: u64 = 0x9E3779B97F4A7C15;
    let mut noise = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let steps = 200_000u64;
    let mut times = Vec::with_capacity(steps as usize);
    for k in 0..steps {
        let stamp = k * 10_000_000;
        let s = ImuSample {
            stamp_ns: stamp,
            angular_rate_radps: [0.01 * noise(), 0.01 * noise(), 0.01 * noise() + 0.05],
            specific_force_mps2: [0.05 * noise(), 0.05 * noise(), -9.80665 + 0.05 * noise()],
            magnetic_field_ut: [30.4, -4.3, 39.6],
        };
        let t0 = Instant::now();
        let _ = f.process_imu(&s);
        if k % 20 == 0 {
            f.update_gps(&GpsFix {
                stamp_ns: stamp,
                position_ned_m: [noise(), noise(), noise()],
                velocity_ned_mps: Some([0.01 * noise(), 0.01 * noise(), 0.01 * noise()]),
                quality: None,
            });
        }
        let dt = t0.elapsed().as_nanos() as u64;
        if k > 2000 {
            times.push(dt);
        }
    }
    times.sort_unstable();
    let p = |q: f64| times[((times.len() - 1) as f64 * q) as usize] as f64 / 1000.0;
    let mean = times.iter().sum::<u64>() as f64 / times.len() as f64 / 1000.0;
    println!(
        "step (IMU + GPS every 20th) µs: mean {mean:.2} p50 {:.2} p99 {:.2} p99.9 {:.2}",
        p(0.5),
        p(0.99),
        p(0.999)
    );
}
