//! The navigation origin convention shared by everything that converts between WGS-84 and the
//! bus's NED frame (the GPS driver, the simulator's receiver, the ground link): a local tangent
//! plane at the origin, with the WGS-84 radii of curvature there. Over the few kilometres a
//! mission spans it agrees with an exact geodetic conversion to centimetres.

const WGS84_A_M: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;
const DEG: f64 = core::f64::consts::PI / 180.0;

/// The WGS-84 radii of curvature at `latitude_deg`: (meridian, prime vertical), metres.
pub fn earth_radii_m(latitude_deg: f64) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = (latitude_deg * DEG).sin();
    let w = (1.0 - e2 * s * s).sqrt();
    (WGS84_A_M * (1.0 - e2) / (w * w * w), WGS84_A_M / w)
}

/// The navigation origin: NED (0, 0, 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Height of the origin above mean sea level (m).
    pub altitude_m: f64,
}

impl Origin {
    /// NED north and east offsets (m) → latitude, longitude (degrees).
    pub fn to_geodetic(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let (meridian, prime_vertical) = earth_radii_m(self.latitude_deg);
        (
            self.latitude_deg + north_m / meridian / DEG,
            self.longitude_deg + east_m / (prime_vertical * (self.latitude_deg * DEG).cos()) / DEG,
        )
    }

    /// Latitude, longitude (degrees) and altitude above MSL (m) → NED (m).
    pub fn to_ned(&self, latitude_deg: f64, longitude_deg: f64, altitude_m: f64) -> [f64; 3] {
        let (meridian, prime_vertical) = earth_radii_m(self.latitude_deg);
        [
            (latitude_deg - self.latitude_deg) * DEG * meridian,
            (longitude_deg - self.longitude_deg)
                * DEG
                * prime_vertical
                * (self.latitude_deg * DEG).cos(),
            self.altitude_m - altitude_m,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_matches_known_distances() {
        let origin = Origin {
            latitude_deg: 35.1,
            longitude_deg: 129.1,
            altitude_m: 0.0,
        };
        let (lat, lon) = origin.to_geodetic(1234.5, -678.9);
        let ned = origin.to_ned(lat, lon, -2.0);
        assert!((ned[0] - 1234.5).abs() < 1e-6 && (ned[1] + 678.9).abs() < 1e-6);
        assert!((ned[2] - 2.0).abs() < 1e-12);
        // One minute of latitude is about one nautical mile (1852 m) at mid latitudes.
        let north = origin.to_ned(35.1 + 1.0 / 60.0, 129.1, 0.0)[0];
        assert!((north - 1849.0).abs() < 5.0, "{north}");
    }
}
