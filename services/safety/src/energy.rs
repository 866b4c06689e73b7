//! The battery's charge as the supervisor counts it: at the first reading, the charge the
//! open-circuit curve gives for the voltage (the measured voltage raised by I R); from then on,
//! the measured current integrated between readings.

use crate::config::BatteryModel;
use crate::matrix::HullReading;

/// A gap between readings longer than this is not integrated (s): the current in it is unknown.
const MAX_GAP_S: f64 = 5.0;

#[derive(Debug, Clone)]
pub struct BatteryCount {
    capacity_ah: f64,
    curve_v: [f64; 32],
    curve_len: usize,
    resistance_ohm: f64,
    remaining_ah: f64,
    last: Option<(u64, f64)>,
}

impl BatteryCount {
    pub fn new(model: &BatteryModel) -> Self {
        let mut curve_v = [0.0; 32];
        let curve_len = model.voltage_curve_v.len().min(curve_v.len());
        curve_v[..curve_len].copy_from_slice(&model.voltage_curve_v[..curve_len]);
        Self {
            capacity_ah: model.capacity_ah,
            curve_v,
            curve_len,
            resistance_ohm: model.internal_resistance_ohm,
            remaining_ah: f64::NAN,
            last: None,
        }
    }

    /// A predecessor's count.
    pub fn resume(&mut self, remaining_ah: f64) {
        if remaining_ah.is_finite() && remaining_ah >= 0.0 {
            self.remaining_ah = remaining_ah.min(self.capacity_ah);
        }
    }

    /// The charge left (A h); NaN before the first reading.
    pub fn remaining_ah(&self) -> f64 {
        self.remaining_ah
    }

    /// The charge the curve gives for an open-circuit voltage (A h).
    pub fn charge_at_ah(&self, open_circuit_v: f64) -> f64 {
        let curve = &self.curve_v[..self.curve_len];
        let steps = (curve.len() - 1) as f64;
        let used = match curve.windows(2).position(|w| open_circuit_v >= w[1]) {
            _ if open_circuit_v >= curve[0] => 0.0,
            Some(i) => {
                let (hi, lo) = (curve[i], curve[i + 1]);
                let within = if hi > lo {
                    (hi - open_circuit_v) / (hi - lo)
                } else {
                    0.0
                };
                (i as f64 + within) / steps
            }
            None => 1.0,
        };
        (1.0 - used) * self.capacity_ah
    }

    pub fn on_reading(&mut self, reading: &HullReading) {
        let (v, i) = (reading.battery_voltage_v, reading.battery_current_a);
        if !(v.is_finite() && i.is_finite()) {
            return;
        }
        if self.remaining_ah.is_nan() {
            self.remaining_ah = self.charge_at_ah(v + i * self.resistance_ohm);
        } else if let Some((stamp_ns, last_a)) = self.last {
            let dt_s = reading.stamp_ns.saturating_sub(stamp_ns) as f64 * 1e-9;
            if dt_s <= MAX_GAP_S {
                let drawn = 0.5 * (i + last_a) * dt_s / 3600.0;
                self.remaining_ah = (self.remaining_ah - drawn).clamp(0.0, self.capacity_ah);
            }
        }
        self.last = Some((reading.stamp_ns, i));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(stamp_s: f64, voltage_v: f64, current_a: f64) -> HullReading {
        HullReading {
            stamp_ns: (stamp_s * 1e9) as u64,
            leak_detectors: 0,
            internal_pressure_pa: 1e5,
            internal_temperature_c: 20.0,
            battery_voltage_v: voltage_v,
            battery_current_a: current_a,
        }
    }

    #[test]
    fn the_count_starts_from_the_curve_and_integrates_the_current() {
        let mut count = BatteryCount::new(&BatteryModel::default());
        assert_eq!(count.charge_at_ah(17.0), 20.0);
        assert_eq!(count.charge_at_ah(11.0), 0.0);
        // Halfway between 14.4 (50 % used) and 14.1 (60 %): 55 % used.
        assert!((count.charge_at_ah(14.25) - 9.0).abs() < 1e-9);
        // 16.7 V under 2 A is 16.8 V open circuit: full.
        count.on_reading(&reading(0.0, 16.7, 2.0));
        assert_eq!(count.remaining_ah(), 20.0);
        // An hour at 2 A draws 2 A h, read at 10 Hz.
        for k in 1..=36_000 {
            count.on_reading(&reading(k as f64 * 0.1, 16.0, 2.0));
        }
        assert!(
            (count.remaining_ah() - 18.0).abs() < 1e-6,
            "{}",
            count.remaining_ah()
        );
        // A gap is not integrated.
        count.on_reading(&reading(3700.0, 16.0, 2.0));
        assert!((count.remaining_ah() - 18.0).abs() < 1e-6);
    }
}
