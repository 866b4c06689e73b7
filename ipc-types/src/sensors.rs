//! Raw sensor samples, as the drivers publish them: SI units, vehicle body frame (x forward,
//! y starboard, z down), after the mounting rotation and lever arm from config.

use crate::header::Header;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// One IMU measurement (Xsens MTi), 100 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::ImuSample@1")]
#[repr(C)]
pub struct ImuSample {
    pub header: Header,
    /// Body angular rate p, q, r (rad/s).
    pub angular_rate_radps: [f64; 3],
    /// Specific force (accelerometer reading, gravity included) in body axes (m/s²). At rest and
    /// level it reads (0, 0, −9.81): the reaction to gravity points up, and z is down.
    pub specific_force_mps2: [f64; 3],
    /// Magnetic field in body axes (µT).
    pub magnetic_field_ut: [f64; 3],
    /// Sensor temperature (°C).
    pub temperature_c: f64,
    /// The device's own packet counter; a jump means frames were lost on the wire.
    pub device_counter: u32,
    #[serde(skip)]
    pub reserved: u32,
}

/// One DVL bottom-track ensemble (Teledyne PD0 or Water Linked A50), about 5 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::DvlSample@1")]
#[repr(C)]
pub struct DvlSample {
    pub header: Header,
    /// Vehicle velocity over the ground in body axes (m/s), at the DVL: rotated by its mounting;
    /// the lever-arm term (ω × r, which needs the body rate) is left to the estimator.
    pub velocity_body_mps: [f64; 3],
    /// Altitude above the seafloor (m), the mean of the valid beams' ranges, slant-corrected.
    pub altitude_m: f64,
    /// Figure of merit: the device's estimate of the velocity's standard deviation (m/s).
    pub figure_of_merit_mps: f64,
    /// Bottom lock: the velocity may be used.
    pub velocity_valid: bool,
    /// The altitude may be used.
    pub altitude_valid: bool,
    /// Number of beams with bottom lock (0–4).
    pub beams_valid: u8,
    #[serde(skip)]
    pub reserved: [u8; 5],
}

/// GGA fix quality.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub enum GpsFixQuality {
    /// No fix (underwater, or no satellites).
    #[default]
    NoFix = 0,
    Gps = 1,
    Dgps = 2,
    Rtk = 4,
    FloatRtk = 5,
    DeadReckoning = 6,
}

/// One GNSS fix (NMEA GGA + RMC/VTG), about 5 Hz, surfaced only.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::GpsFix@1")]
#[repr(C)]
pub struct GpsFix {
    pub header: Header,
    /// WGS-84 latitude (degrees, north positive).
    pub latitude_deg: f64,
    /// WGS-84 longitude (degrees, east positive).
    pub longitude_deg: f64,
    /// Antenna altitude above mean sea level (m).
    pub altitude_m: f64,
    /// Position of the antenna relative to the navigation origin in NED (m); the antenna's
    /// lever arm (which needs the attitude) is left to the estimator.
    pub position_ned_m: [f64; 3],
    /// Velocity over ground in NED (m/s), from speed and course over ground; down is NaN (not
    /// measured: NMEA has no vertical velocity).
    pub velocity_ned_mps: [f64; 3],
    /// Horizontal dilution of precision.
    pub hdop: f64,
    pub fix_quality: GpsFixQuality,
    /// Satellites used in the fix.
    pub satellites: u32,
}

/// One pressure-sensor reading (Keller), 20 Hz polled.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::DepthSample@1")]
#[repr(C)]
pub struct DepthSample {
    pub header: Header,
    /// Absolute pressure (Pa).
    pub pressure_pa: f64,
    /// Depth of the vehicle's origin below the surface (m, down positive), from gauge pressure,
    /// water density and the sensor's lever arm.
    pub depth_m: f64,
    /// Water temperature at the sensor (°C).
    pub temperature_c: f64,
}

/// The hull monitor's reading (leak detectors, the air inside the hull, the battery), polled at
/// 10 Hz.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("auv::HullState@1")]
#[repr(C)]
pub struct HullState {
    pub header: Header,
    /// Absolute pressure inside the hull (Pa).
    pub internal_pressure_pa: f64,
    /// Temperature inside the hull (°C).
    pub internal_temperature_c: f64,
    pub battery_voltage_v: f64,
    /// Battery current (A, positive while discharging).
    pub battery_current_a: f64,
    /// Charge drawn since the driver started (A h): the current integrated over the readings.
    pub consumed_ah: f64,
    /// One bit per leak detector, set while it reads wet (bit 0: detector 1), as the board
    /// reports it.
    pub leak_detectors: u8,
    /// The drop weight's release has fired.
    pub drop_weight_released: bool,
    #[serde(skip)]
    pub reserved: [u8; 6],
}

/// One echo turned into a contact by the sonar driver.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct SonarContact {
    /// Slant range from the transducer (m).
    pub range_m: f32,
    /// Bearing in body axes (rad, positive to starboard, 0 ahead).
    pub bearing_rad: f32,
    /// Elevation in body axes (rad, positive down).
    pub elevation_rad: f32,
    /// Normalised echo strength, 0–1.
    pub strength: f32,
}

impl SonarContact {
    pub const EMPTY: Self = Self {
        range_m: 0.0,
        bearing_rad: 0.0,
        elevation_rad: 0.0,
        strength: 0.0,
    };
}

/// The contacts of one sonar ping (forward-looking Ping360 profile).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("auv::SonarContacts@2")]
#[repr(C)]
pub struct SonarContacts {
    pub header: Header,
    /// Bearing the transducer pointed at for this ping (rad, body axes).
    pub beam_bearing_rad: f32,
    /// The range the ping was configured for (m).
    pub max_range_m: f32,
    /// Number of valid entries in `contacts`.
    pub count: u32,
    /// Elevation the transducer pointed at (rad, body axes, positive down): 0 for a head
    /// scanning the horizontal plane, the head's angle for one scanning the vertical plane.
    pub beam_elevation_rad: f32,
    pub contacts: [SonarContact; SonarContacts::CAPACITY],
}

impl SonarContacts {
    pub const CAPACITY: usize = 64;

    /// The valid contacts.
    pub fn contacts(&self) -> &[SonarContact] {
        &self.contacts[..(self.count as usize).min(Self::CAPACITY)]
    }

    /// Appends a contact; false when full.
    pub fn push(&mut self, contact: SonarContact) -> bool {
        let index = self.count as usize;
        if index >= Self::CAPACITY {
            return false;
        }
        self.contacts[index] = contact;
        self.count += 1;
        true
    }
}

impl Default for SonarContacts {
    fn default() -> Self {
        Self {
            header: Header::default(),
            beam_bearing_rad: 0.0,
            max_range_m: 0.0,
            count: 0,
            beam_elevation_rad: 0.0,
            contacts: [SonarContact::EMPTY; Self::CAPACITY],
        }
    }
}

impl Serialize for SonarContacts {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct View<'a> {
            header: &'a Header,
            beam_bearing_rad: f32,
            max_range_m: f32,
            count: u32,
            beam_elevation_rad: f32,
            contacts: &'a [SonarContact],
        }
        View {
            header: &self.header,
            beam_bearing_rad: self.beam_bearing_rad,
            max_range_m: self.max_range_m,
            count: self.count,
            beam_elevation_rad: self.beam_elevation_rad,
            contacts: self.contacts(),
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SonarContacts {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        struct Owned {
            header: Header,
            beam_bearing_rad: f32,
            max_range_m: f32,
            #[serde(default)]
            beam_elevation_rad: f32,
            contacts: Vec<SonarContact>,
        }
        let owned = Owned::deserialize(deserializer)?;
        let mut ping = Self {
            header: owned.header,
            beam_bearing_rad: owned.beam_bearing_rad,
            beam_elevation_rad: owned.beam_elevation_rad,
            max_range_m: owned.max_range_m,
            ..Self::default()
        };
        ping.count = crate::json::fill("contacts", &mut ping.contacts, &owned.contacts)?;
        Ok(ping)
    }
}
