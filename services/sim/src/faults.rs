//! Fault knobs of the simulated devices: set from the simulator's config (scheduled) or at run
//! time by a `SimFault` on the bus (`auv inject` will send those).

use crate::sensors::Noise;
use ipc_types::{SimDevice, SimFault, SimFaultKind};
use serde::Deserialize;

const KINDS: usize = 12;

fn kind_index(kind: SimFaultKind) -> usize {
    kind as usize
}

/// One lasting fault: until when, and its parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    until_s: f64,
    value: f64,
}

/// The faults of one device.
#[derive(Debug, Clone, Default)]
pub struct DeviceFaults {
    active: [Option<Active>; KINDS],
}

impl DeviceFaults {
    /// Applies a fault at sim time `now_s`. `Clear` ends them all; a duration of 0 or less
    /// lasts until cleared.
    pub fn apply(&mut self, kind: SimFaultKind, duration_s: f64, value: f64, now_s: f64) {
        if kind == SimFaultKind::Clear {
            self.active = [None; KINDS];
            return;
        }
        let until_s = if duration_s > 0.0 {
            now_s + duration_s
        } else {
            f64::INFINITY
        };
        self.active[kind_index(kind)] = Some(Active { until_s, value });
    }

    /// Ends the faults whose time is up; returns how many ended.
    pub fn expire(&mut self, now_s: f64) -> usize {
        let mut ended = 0;
        for slot in &mut self.active {
            if slot.is_some_and(|a| now_s >= a.until_s) {
                *slot = None;
                ended += 1;
            }
        }
        ended
    }

    /// True while `kind` is active.
    pub fn is(&self, kind: SimFaultKind) -> bool {
        self.active[kind_index(kind)].is_some()
    }

    /// The parameter of `kind` while it is active.
    pub fn value(&self, kind: SimFaultKind) -> Option<f64> {
        self.active[kind_index(kind)].map(|a| a.value)
    }

    /// True when no fault is active.
    pub fn none(&self) -> bool {
        self.active.iter().all(Option::is_none)
    }

    /// Damages an outgoing frame in place: drops its second half (`Truncate`) and flips bytes
    /// with the `Corrupt` probability. Returns how many bytes were damaged or cut.
    pub fn mangle(&self, frame: &mut Vec<u8>, noise: &mut Noise) -> usize {
        let mut damaged = 0;
        if self.is(SimFaultKind::Truncate) && frame.len() > 1 {
            let keep = frame.len() / 2;
            damaged += frame.len() - keep;
            frame.truncate(keep);
        }
        if let Some(rate) = self.value(SimFaultKind::Corrupt) {
            for byte in frame.iter_mut() {
                if noise.uniform() < rate {
                    // Flip one to eight bits: never a no-op.
                    *byte ^= (noise.uniform() * 255.0) as u8 | 1;
                    damaged += 1;
                }
            }
        }
        damaged
    }
}

/// The faults of every device.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    devices: [DeviceFaults; SimDevice::ALL.len()],
}

impl Faults {
    pub fn device(&self, device: SimDevice) -> &DeviceFaults {
        &self.devices[device as usize]
    }

    pub fn device_mut(&mut self, device: SimDevice) -> &mut DeviceFaults {
        &mut self.devices[device as usize]
    }

    pub fn apply(&mut self, fault: &SimFault, now_s: f64) {
        self.device_mut(fault.device)
            .apply(fault.kind, fault.duration_s, fault.value, now_s);
    }

    /// Ends the faults whose time is up; returns how many ended.
    pub fn expire(&mut self, now_s: f64) -> usize {
        self.devices.iter_mut().map(|d| d.expire(now_s)).sum()
    }
}

/// A fault scheduled in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledFault {
    /// Device name: imu, dvl, gps, depth, sonar, rudder, thruster, mass-shifter.
    pub device: String,
    /// dropout, corrupt, truncate, stuck, glitch, bottom-lock-loss, nan, clear.
    pub kind: String,
    /// Sim time at which it starts (s).
    pub at_s: f64,
    /// How long it lasts (s); 0: until cleared.
    #[serde(default)]
    pub duration_s: f64,
    #[serde(default)]
    pub value: f64,
}

/// Parses a fault kind's name.
pub fn kind_from_name(name: &str) -> Option<SimFaultKind> {
    Some(match name {
        "clear" => SimFaultKind::Clear,
        "dropout" => SimFaultKind::Dropout,
        "corrupt" => SimFaultKind::Corrupt,
        "truncate" => SimFaultKind::Truncate,
        "stuck" => SimFaultKind::Stuck,
        "glitch" => SimFaultKind::Glitch,
        "bottom-lock-loss" => SimFaultKind::BottomLockLoss,
        "nan" => SimFaultKind::Nan,
        "leak" => SimFaultKind::Leak,
        "battery" => SimFaultKind::Battery,
        "overheat" => SimFaultKind::Overheat,
        "drop-weight-stuck" => SimFaultKind::DropWeightStuck,
        _ => return None,
    })
}

impl ScheduledFault {
    /// The fault as a bus message, or an error naming the bad field.
    pub fn to_message(&self) -> Result<SimFault, String> {
        let device = SimDevice::from_name(&self.device)
            .ok_or_else(|| format!("field `device`: no device `{}`", self.device))?;
        let kind = kind_from_name(&self.kind)
            .ok_or_else(|| format!("field `kind`: no fault kind `{}`", self.kind))?;
        Ok(SimFault {
            device,
            kind,
            duration_s: self.duration_s,
            value: self.value,
            ..SimFault::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_last_their_duration_and_clear_ends_them_all() {
        let mut faults = DeviceFaults::default();
        faults.apply(SimFaultKind::Dropout, 2.0, 0.0, 10.0);
        faults.apply(SimFaultKind::Corrupt, 0.0, 0.1, 10.0);
        faults.expire(11.9);
        assert!(faults.is(SimFaultKind::Dropout));
        faults.expire(12.0);
        assert!(!faults.is(SimFaultKind::Dropout));
        assert_eq!(faults.value(SimFaultKind::Corrupt), Some(0.1));
        faults.expire(1e9);
        assert!(
            faults.is(SimFaultKind::Corrupt),
            "no duration: until cleared"
        );
        faults.apply(SimFaultKind::Clear, 0.0, 0.0, 20.0);
        assert!(faults.none());
    }

    #[test]
    fn mangling_truncates_and_corrupts_at_the_given_rate() {
        let mut noise = Noise::new(1, 0);
        let mut faults = DeviceFaults::default();
        faults.apply(SimFaultKind::Corrupt, 0.0, 0.05, 0.0);
        let original = vec![0x55u8; 100_000];
        let mut frame = original.clone();
        let damaged = faults.mangle(&mut frame, &mut noise);
        let differing = frame.iter().zip(&original).filter(|(a, b)| a != b).count();
        assert_eq!(damaged, differing, "every corruption changes its byte");
        assert!((4000..6000).contains(&differing), "{differing}");
        faults.apply(SimFaultKind::Clear, 0.0, 0.0, 0.0);
        faults.apply(SimFaultKind::Truncate, 0.0, 0.0, 0.0);
        let mut frame = vec![1u8; 10];
        faults.mangle(&mut frame, &mut noise);
        assert_eq!(frame.len(), 5);
    }

    #[test]
    fn scheduled_faults_name_bad_fields() {
        let fault = ScheduledFault {
            device: "gps".into(),
            kind: "glitch".into(),
            at_s: 5.0,
            duration_s: 1.0,
            value: 30.0,
        };
        let message = fault.to_message().unwrap();
        assert_eq!(message.device, SimDevice::Gps);
        assert_eq!(message.kind, SimFaultKind::Glitch);
        let bad = ScheduledFault {
            device: "radar".into(),
            ..fault.clone()
        };
        assert!(bad.to_message().unwrap_err().contains("field `device`"));
        let bad = ScheduledFault {
            kind: "melt".into(),
            ..fault
        };
        assert!(bad.to_message().unwrap_err().contains("field `kind`"));
    }
}
