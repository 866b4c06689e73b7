//! `auv-hull`: the hull monitor on `auvbus` (docs/protocols.md): the leak detectors, the air
//! inside the hull, the battery, and the drop weight's release.
//!
//! The driver polls the board at `rate_hz` with a hull command and publishes each status as
//! `sensor/hull`, with the battery current integrated into the charge drawn since it started.
//! One command is outstanding at a time; a status not complete within `reply_timeout_ms` is a
//! `timeout`. A status whose seq is not the command's is late and not used. The commands carry
//! no action: releasing the drop weight is the safety supervisor's decision.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_range};
use crate::driver::{Device, DeviceIo, FrameOutcome, HealthLimits};
use crate::serial::PortSettings;
use auv_runtime::{Bus, BusError, OverrideLatch};
use auv_wire::Reject;
use auv_wire::auvbus::{
    self, AuvbusDecoder, HullCommand, HullStatus, Message, hull_action, hull_flag,
};
use ipc_types::{Header, HullState, Topic, source, status};
use serde::Deserialize;
use tracing::warn;

const MS: u64 = 1_000_000;

/// The `[hull]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HullConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    /// Polls per second (Hz).
    pub rate_hz: f64,
    /// Time for a status to be complete after its command (ms).
    pub reply_timeout_ms: u64,
    /// Leak detectors fitted (1..=8): bits beyond them are counted as `unfitted_leak_bit` and
    /// left out of the published state.
    pub leak_detectors: u8,
}

crate::driver::patched_tables!(HullConfig);

impl Default for HullConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(115_200),
            health: HealthLimits::with(500, 0),
            rate_hz: 10.0,
            reply_timeout_ms: 40,
            leak_detectors: 2,
        }
    }
}

impl Validate for HullConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        check_range("rate_hz", self.rate_hz, 1.0..=100.0, "Hz")?;
        if self.reply_timeout_ms == 0 || self.reply_timeout_ms as f64 >= 1000.0 / self.rate_hz {
            return Err(FieldError::new(
                "reply_timeout_ms",
                format!(
                    "must be positive and shorter than the poll period ({:.0} ms)",
                    1000.0 / self.rate_hz
                ),
            ));
        }
        if !(1..=8).contains(&self.leak_detectors) {
            return Err(FieldError::new(
                "leak_detectors",
                format!("{} is not in 1..=8", self.leak_detectors),
            ));
        }
        Ok(())
    }
}

/// Counter indices of [`HullDevice`].
const C_UNFITTED_LEAK_BIT: usize = 0;
const C_LATE: usize = 1;
const C_BOARD_RX_ERROR: usize = 2;

/// The hull monitor's driver logic.
pub struct HullDevice {
    decoder: AuvbusDecoder,
    config: HullConfig,
    period_ns: u64,
    next_poll_ns: u64,
    seq: u16,
    /// The seq and send time of the command waiting for its status.
    pending: Option<(u16, u64)>,
    /// The last status's stamp and current, for the charge integral.
    last_current: Option<(u64, f64)>,
    consumed_ah: f64,
    warned_released: bool,
    /// The supervisor's override, whose `drop_weight` orders the release (`None` in tests
    /// that order it by [`HullDevice::release_drop_weight`]).
    override_latch: Option<OverrideLatch>,
    /// The release is ordered: every poll carries it until the board reports it fired.
    release_ordered: bool,
    released: bool,
}

impl HullDevice {
    pub fn new(config: &HullConfig) -> Self {
        Self {
            decoder: AuvbusDecoder::new(),
            period_ns: (1e9 / config.rate_hz) as u64,
            config: config.clone(),
            next_poll_ns: 0,
            seq: 0,
            pending: None,
            last_current: None,
            consumed_ah: 0.0,
            warned_released: false,
            override_latch: None,
            release_ordered: false,
            released: false,
        }
    }

    /// Orders the drop weight's release: irreversible, sent with every poll until the board
    /// reports it released.
    pub fn release_drop_weight(&mut self) {
        if !self.release_ordered {
            warn!("releasing the drop weight");
        }
        self.release_ordered = true;
    }

    /// Charge drawn since the driver started (A h).
    pub fn consumed_ah(&self) -> f64 {
        self.consumed_ah
    }

    fn state(&mut self, s: &HullStatus, stamp_ns: u64, io: &mut DeviceIo<'_>) -> HullState {
        let fitted = (1u16 << self.config.leak_detectors) - 1;
        let fitted = fitted as u8;
        if s.leaks & !fitted != 0 {
            io.count(C_UNFITTED_LEAK_BIT);
        }
        if s.flags & hull_flag::RX_ERROR != 0 {
            io.count(C_BOARD_RX_ERROR);
        }
        let current_a = f64::from(s.battery_current_a);
        // Trapezoids between readings; a gap of more than a second is not bridged.
        if let Some((then_ns, then_a)) = self.last_current {
            let dt_s = stamp_ns.saturating_sub(then_ns) as f64 * 1e-9;
            if dt_s <= 1.0 {
                self.consumed_ah += 0.5 * (then_a + current_a) * dt_s / 3600.0;
            }
        }
        self.last_current = Some((stamp_ns, current_a));
        let released = s.flags & hull_flag::DROP_WEIGHT_RELEASED != 0;
        self.released = released;
        if released && !self.warned_released {
            self.warned_released = true;
            warn!("the hull monitor reports the drop weight released");
        }
        let mut header = Header::stamped(stamp_ns, source::HULL);
        header.status = status::VALID;
        HullState {
            header,
            internal_pressure_pa: f64::from(s.internal_pressure_kpa) * 1e3,
            internal_temperature_c: f64::from(s.internal_temperature_c),
            battery_voltage_v: f64::from(s.battery_voltage_v),
            battery_current_a: current_a,
            consumed_ah: self.consumed_ah,
            leak_detectors: s.leaks & fitted,
            drop_weight_released: released,
            reserved: [0; 6],
        }
    }
}

impl Device for HullDevice {
    type Decoder = AuvbusDecoder;
    type Message = HullState;
    const COUNTERS: &'static [&'static str] = &["unfitted_leak_bit", "late", "board_rx_error"];
    const NAME: &'static str = "hull";

    fn decoder(&mut self) -> &mut AuvbusDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        byte == auvbus::START_1
    }

    fn max_frame_bytes(&self) -> usize {
        4 + 20 + 2
    }

    fn on_open(&mut self, now_ns: u64, _io: &mut DeviceIo<'_>) {
        self.pending = None;
        self.next_poll_ns = now_ns;
    }

    fn on_tick(&mut self, now_ns: u64, io: &mut DeviceIo<'_>) {
        if let Some((_, sent_ns)) = self.pending {
            if now_ns.saturating_sub(sent_ns) < self.config.reply_timeout_ms * MS {
                return;
            }
            io.timeout();
            self.pending = None;
        }
        if let Some(latch) = &mut self.override_latch
            && latch.poll().ok().flatten().is_some_and(|o| o.drop_weight)
        {
            self.release_drop_weight();
        }
        if now_ns < self.next_poll_ns {
            return;
        }
        self.seq = self.seq.wrapping_add(1);
        let command = HullCommand {
            actions: if self.release_ordered && !self.released {
                hull_action::RELEASE_DROP_WEIGHT
            } else {
                0
            },
            seq: self.seq,
        };
        auvbus::encode(io.requests(), &Message::HullCommand(command));
        self.pending = Some((self.seq, now_ns));
        // On a fixed schedule, without catching up a backlog.
        self.next_poll_ns += self.period_ns;
        if self.next_poll_ns <= now_ns {
            self.next_poll_ns = now_ns + self.period_ns;
        }
    }

    fn on_frame(
        &mut self,
        message: Message,
        stamp_ns: u64,
        _now_ns: u64,
        io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<HullState> {
        let Message::HullStatus(status) = message else {
            return FrameOutcome::Ignore; // another board's frame, or our own command echoed
        };
        match self.pending {
            Some((seq, _)) if seq == status.seq => {
                self.pending = None;
                FrameOutcome::Publish {
                    message: self.state(&status, stamp_ns, io),
                    fingerprint: None,
                }
            }
            _ => {
                io.count(C_LATE);
                FrameOutcome::Ignore
            }
        }
    }

    fn on_reject(&mut self, _reason: Reject, _now_ns: u64, _io: &mut DeviceIo<'_>) {}
}

/// The hull monitor's process.
pub struct HullDriver;

impl Driver for HullDriver {
    const NAME: &'static str = "auv-hull";
    const ABOUT: &'static str =
        "hull monitor driver: leaks, hull air and battery on auvbus on a serial port, on the bus";
    const SECTION: &'static str = "hull";
    const TOPIC: Topic<HullState> = ipc_types::topics::HULL;
    type Config = HullConfig;
    type Device = HullDevice;

    fn tick_ns(config: &HullConfig) -> u64 {
        // A tenth of the poll period, at most 10 ms: the schedule's jitter.
        ((1e9 / config.rate_hz) as u64 / 10).clamp(MS, 10 * MS)
    }

    fn device(config: &HullConfig) -> HullDevice {
        HullDevice::new(config)
    }

    /// The device, obeying the supervisor's `safety/override` for the drop weight.
    fn device_on_bus(config: &HullConfig, bus: &Bus) -> Result<HullDevice, BusError> {
        let mut device = HullDevice::new(config);
        device.override_latch = Some(OverrideLatch::new(bus)?);
        Ok(device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(seq: u16, leaks: u8, current_a: f32) -> Message {
        Message::HullStatus(HullStatus {
            leaks,
            flags: 0,
            internal_pressure_kpa: 101.0,
            internal_temperature_c: 30.0,
            battery_voltage_v: 16.0,
            battery_current_a: current_a,
            seq,
        })
    }

    fn sent(bytes: &[u8]) -> Vec<Message> {
        crate::driver::frames_in(AuvbusDecoder::new(), bytes)
    }

    #[test]
    fn polls_at_the_rate_and_publishes_each_answered_status() {
        let mut device = HullDevice::new(&HullConfig::default());
        let mut requests = Vec::new();
        device.on_open(0, &mut DeviceIo::new(&mut requests));
        let mut published = Vec::new();
        for k in 0..100u64 {
            let now_ns = k * 10 * MS;
            requests.clear();
            device.on_tick(now_ns, &mut DeviceIo::new(&mut requests));
            for m in sent(&requests) {
                let Message::HullCommand(c) = m else {
                    panic!("{m:?}")
                };
                assert_eq!(c.actions, 0);
                let mut io_buf = Vec::new();
                let outcome = device.on_frame(
                    status(c.seq, 0b01, 2.0),
                    now_ns + MS,
                    now_ns + MS,
                    &mut DeviceIo::new(&mut io_buf),
                );
                if let FrameOutcome::Publish { message, .. } = outcome {
                    published.push(message);
                }
            }
        }
        // 1 s at 10 Hz.
        assert_eq!(published.len(), 10);
        let last = published.last().unwrap();
        assert_eq!(last.leak_detectors, 0b01);
        assert_eq!(last.internal_pressure_pa, 101_000.0);
        // 2 A for 0.9 s between the first and the last reading.
        assert!(
            (last.consumed_ah - 2.0 * 0.9 / 3600.0).abs() < 1e-9,
            "{}",
            last.consumed_ah
        );
    }

    #[test]
    fn an_ordered_release_goes_with_every_poll_until_the_board_reports_it() {
        let mut device = HullDevice::new(&HullConfig::default());
        let mut requests = Vec::new();
        device.on_open(0, &mut DeviceIo::new(&mut requests));
        let mut actions = Vec::new();
        for k in 0..12u64 {
            if k == 3 {
                device.release_drop_weight();
            }
            let now_ns = k * 100 * MS;
            requests.clear();
            device.on_tick(now_ns, &mut DeviceIo::new(&mut requests));
            for m in sent(&requests) {
                let Message::HullCommand(c) = m else {
                    panic!("{m:?}")
                };
                actions.push(c.actions);
                let Message::HullStatus(mut answer) = status(c.seq, 0, 2.0) else {
                    unreachable!()
                };
                if k >= 6 {
                    answer.flags = hull_flag::DROP_WEIGHT_RELEASED;
                }
                let outcome = device.on_frame(
                    Message::HullStatus(answer),
                    now_ns + MS,
                    now_ns + MS,
                    &mut DeviceIo::new(&mut Vec::new()),
                );
                if let FrameOutcome::Publish { message, .. } = outcome {
                    assert_eq!(message.drop_weight_released, k >= 6);
                }
            }
        }
        let release = hull_action::RELEASE_DROP_WEIGHT;
        assert_eq!(
            actions,
            [0, 0, 0, release, release, release, release, 0, 0, 0, 0, 0],
            "from the order until the first status that reports it fired"
        );
    }

    #[test]
    fn a_late_status_is_not_used_and_a_silent_board_times_out() {
        let mut device = HullDevice::new(&HullConfig::default());
        let mut requests = Vec::new();
        let mut io = DeviceIo::new(&mut requests);
        device.on_open(0, &mut io);
        device.on_tick(0, &mut io);
        assert_eq!(io.timeouts(), 0);
        // No answer within 40 ms.
        device.on_tick(41 * MS, &mut io);
        assert_eq!(io.timeouts(), 1);
        // The answer to that first command comes after the next one went out: late.
        device.on_tick(100 * MS, &mut io);
        let late = device.on_frame(status(1, 0, 0.0), 101 * MS, 101 * MS, &mut io);
        assert!(matches!(late, FrameOutcome::Ignore));
        assert_eq!(io.counted(C_LATE), 1);
        let ok = device.on_frame(status(2, 0, 0.0), 102 * MS, 102 * MS, &mut io);
        assert!(matches!(ok, FrameOutcome::Publish { .. }));
    }

    #[test]
    fn leak_bits_beyond_the_fitted_detectors_are_counted_and_left_out() {
        let mut device = HullDevice::new(&HullConfig::default());
        let mut requests = Vec::new();
        let mut io = DeviceIo::new(&mut requests);
        device.on_open(0, &mut io);
        device.on_tick(0, &mut io);
        let outcome = device.on_frame(status(1, 0b110, 0.0), MS, MS, &mut io);
        let FrameOutcome::Publish { message, .. } = outcome else {
            panic!("not published")
        };
        assert_eq!(message.leak_detectors, 0b010);
        assert_eq!(io.counted(C_UNFITTED_LEAK_BIT), 1);
    }

    #[test]
    fn a_bad_config_names_its_field() {
        let bad = HullConfig {
            leak_detectors: 0,
            ..HullConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "leak_detectors");
        let bad = HullConfig {
            reply_timeout_ms: 100,
            ..HullConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "reply_timeout_ms");
    }
}
