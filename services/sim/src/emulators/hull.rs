//! The hull monitor on `auvbus` (docs/protocols.md): leak detectors, the air inside the hull,
//! the battery, and the drop weight's release.
//!
//! - Every valid hull command (`0x30`) is answered with one status (`0x31`) in the same cycle.
//!   A command with the release bit fires the drop weight's release, for good (flag 0): the
//!   plant lets the weight go before its next step ([`Context::release_drop_weight`]), and the
//!   vehicle is lighter by `[drop_weight] mass_kg` from then on.
//! - Battery: a charge in A h drawn by the hotel load and the thruster (`hotel_current_a +
//!   thrust_current_a_per_n × |T|`, T the plant's thrust); its voltage interpolated in the
//!   open-circuit curve `voltage_curve_v` (full to empty, evenly spaced in charge) less
//!   `internal_resistance_ohm` × the current.
//! - Hull air: at `sealed_pressure_kpa` and the water's temperature when sealed; it warms
//!   towards the water's temperature plus `heating_c_per_a` × the current with time constant
//!   `thermal_tau_s`, and its pressure follows the gas law: the temperature, and the volume that
//!   leaked water takes from `free_air_l`.
//! - Leak detectors: detector *i* is wet once `detector_thresholds_ml[i]` of water is in.
//!
//! Faults: `leak` lets water in at `value` ml/s while it lasts (what came in stays); `battery`
//! takes the charge down to `value` (a fraction, 0..=1) at once; `overheat` adds `value` °C to the
//! hull air while it lasts; `drop-weight-stuck` keeps the release from firing; `nan` sends NaN
//! floats in well-formed statuses; a `dropout` cuts the line both ways.

use super::{Context, Emulator};
use crate::link::Tx;
use auv_wire::auvbus::{
    self, AuvbusDecoder, HullStatus, MAX_BATTERY_VOLTAGE_V, Message, hull_action, hull_flag,
};
use auv_wire::{Decoded, Reject};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[hull]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HullConfig {
    /// Battery capacity (A h).
    pub capacity_ah: f64,
    /// Charge at start, a fraction of the capacity.
    pub initial_charge: f64,
    /// Open-circuit voltage from full to empty, evenly spaced in charge (V).
    pub voltage_curve_v: Vec<f64>,
    pub internal_resistance_ohm: f64,
    /// The electronics' draw (A).
    pub hotel_current_a: f64,
    /// The thruster's draw per newton of thrust (A/N).
    pub thrust_current_a_per_n: f64,
    /// The hull's air when sealed (kPa absolute).
    pub sealed_pressure_kpa: f64,
    /// Air inside the hull (litres).
    pub free_air_l: f64,
    /// The hull air's rise above the water per ampere drawn (°C/A), reached with
    /// `thermal_tau_s`.
    pub heating_c_per_a: f64,
    pub thermal_tau_s: f64,
    /// The water's temperature (°C).
    pub water_temperature_c: f64,
    /// Water inside the hull at which each detector reads wet (ml; one per detector, up to 8).
    pub detector_thresholds_ml: Vec<f64>,
}

impl Default for HullConfig {
    fn default() -> Self {
        Self {
            // A 4S lithium-ion pack.
            capacity_ah: 20.0,
            initial_charge: 1.0,
            voltage_curve_v: vec![
                16.8, 16.0, 15.4, 15.0, 14.7, 14.4, 14.1, 13.8, 13.3, 12.6, 11.2,
            ],
            internal_resistance_ohm: 0.05,
            hotel_current_a: 1.5,
            thrust_current_a_per_n: 0.25,
            sealed_pressure_kpa: 101.3,
            free_air_l: 4.0,
            heating_c_per_a: 1.0,
            thermal_tau_s: 600.0,
            water_temperature_c: 15.0,
            detector_thresholds_ml: vec![5.0, 50.0],
        }
    }
}

impl HullConfig {
    /// The first field that cannot be used, and why.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((field, "must be a positive number"))
            }
        };
        positive("capacity_ah", self.capacity_ah)?;
        positive("sealed_pressure_kpa", self.sealed_pressure_kpa)?;
        positive("free_air_l", self.free_air_l)?;
        positive("thermal_tau_s", self.thermal_tau_s)?;
        for (field, v) in [
            ("internal_resistance_ohm", self.internal_resistance_ohm),
            ("hotel_current_a", self.hotel_current_a),
            ("thrust_current_a_per_n", self.thrust_current_a_per_n),
            ("heating_c_per_a", self.heating_c_per_a),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((field, "must be a number ≥ 0"));
            }
        }
        if !(-5.0..=40.0).contains(&self.water_temperature_c) {
            return Err(("water_temperature_c", "must be in -5..=40 °C"));
        }
        if !(0.0..=1.0).contains(&self.initial_charge) {
            return Err(("initial_charge", "must be in 0..=1"));
        }
        let volts = 0.0..=f64::from(MAX_BATTERY_VOLTAGE_V);
        if self.voltage_curve_v.len() < 2 || self.voltage_curve_v.iter().any(|v| !volts.contains(v))
        {
            return Err(("voltage_curve_v", "at least two voltages in 0..=60 V"));
        }
        let thresholds = &self.detector_thresholds_ml;
        if thresholds.is_empty()
            || thresholds.len() > 8
            || thresholds.iter().any(|v| v.is_nan() || *v < 0.0)
        {
            return Err(("detector_thresholds_ml", "one to eight volumes ≥ 0 ml"));
        }
        Ok(())
    }
}

/// The emulated hull monitor.
pub struct HullEmulator {
    decoder: AuvbusDecoder,
    core: Core,
}

struct Core {
    config: HullConfig,
    charge_ah: f64,
    current_a: f64,
    air_c: f64,
    water_ml: f64,
    released: bool,
    seq: u16,
    rx_error: bool,
    rejected_command: bool,
    crc_errors: u64,
}

impl HullEmulator {
    pub fn new(config: HullConfig) -> Self {
        Self {
            decoder: AuvbusDecoder::new(),
            core: Core {
                charge_ah: config.capacity_ah * config.initial_charge,
                current_a: config.hotel_current_a,
                air_c: config.water_temperature_c,
                water_ml: 0.0,
                released: false,
                seq: 0,
                rx_error: false,
                rejected_command: false,
                crc_errors: 0,
                config,
            },
        }
    }

    /// Charge left (A h).
    pub fn charge_ah(&self) -> f64 {
        self.core.charge_ah
    }

    /// Water inside the hull (ml).
    pub fn water_ml(&self) -> f64 {
        self.core.water_ml
    }

    /// Whether the drop weight's release has fired.
    pub fn released(&self) -> bool {
        self.core.released
    }
}

auvbus_board!(HullEmulator, SimDevice::Hull);

impl Core {
    fn handle(&mut self, result: Decoded<Message>, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        match result {
            Decoded::Frame(Message::HullCommand(command)) => {
                self.seq = command.seq;
                if command.actions & hull_action::RELEASE_DROP_WEIGHT != 0
                    && !cx.faults.is(SimFaultKind::DropWeightStuck)
                {
                    self.released = true;
                    *cx.release_drop_weight = true;
                }
                self.status(cx, tx);
            }
            Decoded::Rejected(Reject::Range) => {
                self.rejected_command = true;
                self.status(cx, tx);
            }
            Decoded::Rejected(Reject::Checksum) => {
                self.rx_error = true;
                self.crc_errors += 1;
            }
            Decoded::Frame(_) | Decoded::Rejected(Reject::Framing) => {}
        }
    }

    /// One plant step of the battery, the hull air and the water let in.
    fn drive(&mut self, cx: &mut Context<'_>) {
        let c = &self.config;
        let dt_s = cx.dt_s;
        self.current_a = c.hotel_current_a + c.thrust_current_a_per_n * cx.truth.thrust_n.abs();
        self.charge_ah = (self.charge_ah - self.current_a * dt_s / 3600.0).max(0.0);
        if let Some(fraction) = cx.faults.value(SimFaultKind::Battery) {
            self.charge_ah = self.charge_ah.min(fraction.clamp(0.0, 1.0) * c.capacity_ah);
        }
        let target_c = c.water_temperature_c + c.heating_c_per_a * self.current_a;
        self.air_c += (target_c - self.air_c) * (dt_s / c.thermal_tau_s).min(1.0);
        if let Some(rate_mlps) = cx.faults.value(SimFaultKind::Leak) {
            // At most nine tenths of the air's volume: the pressure stays finite.
            self.water_ml = (self.water_ml + rate_mlps.max(0.0) * dt_s).min(900.0 * c.free_air_l);
        }
    }

    fn voltage_v(&self) -> f64 {
        let c = &self.config;
        let curve = &c.voltage_curve_v;
        let used = 1.0 - self.charge_ah / c.capacity_ah;
        let x = used.clamp(0.0, 1.0) * (curve.len() - 1) as f64;
        let i = (x.floor() as usize).min(curve.len() - 2);
        let open_circuit = curve[i] + (curve[i + 1] - curve[i]) * (x - i as f64);
        (open_circuit - c.internal_resistance_ohm * self.current_a).max(0.0)
    }

    fn status(&mut self, cx: &Context<'_>, tx: &mut Tx<'_>) {
        let c = &self.config;
        let air_c = self.air_c + cx.faults.value(SimFaultKind::Overheat).unwrap_or(0.0);
        let kelvin = |celsius: f64| celsius + 273.15;
        let air_l = (c.free_air_l - self.water_ml * 1e-3).max(0.1 * c.free_air_l);
        let pressure_kpa = c.sealed_pressure_kpa * (c.free_air_l / air_l) * kelvin(air_c)
            / kelvin(c.water_temperature_c);
        let leaks = c
            .detector_thresholds_ml
            .iter()
            .enumerate()
            .filter(|(_, at_ml)| self.water_ml >= **at_ml && self.water_ml > 0.0)
            .fold(0u8, |bits, (i, _)| bits | 1 << i);
        let mut flags = 0;
        if self.released {
            flags |= hull_flag::DROP_WEIGHT_RELEASED;
        }
        if self.rx_error {
            flags |= hull_flag::RX_ERROR;
        }
        if self.rejected_command {
            flags |= hull_flag::COMMAND_REJECTED;
        }
        self.rx_error = false;
        self.rejected_command = false;
        let nan = cx.faults.is(SimFaultKind::Nan);
        let f = |v: f64| if nan { f32::NAN } else { v as f32 };
        let status = Message::HullStatus(HullStatus {
            leaks,
            flags,
            internal_pressure_kpa: f(pressure_kpa.min(400.0)),
            internal_temperature_c: f(air_c.clamp(-150.0, 150.0)),
            battery_voltage_v: f(self.voltage_v()),
            battery_current_a: f(self.current_a.min(100.0)),
            seq: self.seq,
        });
        tx.frame(|out| auvbus::encode(out, &status));
    }
}
