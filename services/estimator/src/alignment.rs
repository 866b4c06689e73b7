//! Initial alignment, the dissertation's section 4.1.2 (Eq. 22-33) and the first block of
//! Fig. 4.7: average ("low-pass") the accelerometer and magnetometer over the alignment window
//! with the vehicle at rest, take roll and pitch from the mean specific force (Eq. 25) and the
//! tilt-compensated heading from the mean field (Eq. 33) with the declination; the mean gyro
//! reading over the window is the initial gyro bias.

use crate::math::wrap_pi;
use nalgebra::Vector3;

/// Roll and pitch from a specific-force vector at rest, Eq. 22-25.
///
/// At rest `f_b = −C_n^b g^n = −g x` (Eq. 24), with `x = (−sθ, cθ sφ, cθ cφ)` the third column of
/// `C_n^b`, so Eq. 25 reads `θ = asin(f_x / g)`, `φ = asin(−f_y / (g cθ))`. This is the same
/// relation in its four-quadrant form, normalised by the measured magnitude `|f|` instead of the
/// nominal `g`: `θ = atan2(f_x, √(f_y² + f_z²))`, `φ = atan2(−f_y, −f_z)`. Both agree exactly
/// when `|f| = g` and |φ| < 90°; this form stays defined for any roll and does not turn an error
/// in `|f|` (accelerometer scale, vertical bias) into a tilt error.
///
/// Returns `(roll, pitch)` in radians.
pub fn tilt_from_specific_force(f_b: &Vector3<f64>) -> (f64, f64) {
    let pitch = f_b.x.atan2((f_b.y * f_b.y + f_b.z * f_b.z).sqrt());
    let roll = (-f_b.y).atan2(-f_b.z);
    (roll, pitch)
}

/// Tilt-compensated heading from a body-frame magnetic field, Eq. 26-33.
///
/// `X = cθ m_xb + sφ sθ m_yb + cφ sθ m_zb` and `Y = cφ m_yb − sφ m_zb` (Eq. 30) are the
/// horizontal components of the field levelled with roll and pitch (`C_1^{-1} m_b` of Eq. 29).
/// Eq. 31-33 solve `[m_xn m_yn; m_yn −m_xn] (cψ, sψ)ᵀ = (X, Y)ᵀ` for ψ; with the reference
/// field's horizontal direction given by the declination `δ` (`m_xn ∝ cos δ`, `m_yn ∝ sin δ`;
/// its vertical component does not enter) the four-quadrant solution is
/// `ψ = atan2(m_yn X − m_xn Y, m_xn X + m_yn Y) = atan2(−Y, X) + δ`, wrapped to (−π, π].
///
/// `declination_rad` is positive east (the simulator's default field, 30.4 N / −4.3 E µT, has a
/// declination of −8.05°). Only the field's direction matters, so µT or gauss both work.
pub fn heading_from_magnetic_field(
    m_b: &Vector3<f64>,
    roll_rad: f64,
    pitch_rad: f64,
    declination_rad: f64,
) -> f64 {
    let (sr, cr) = roll_rad.sin_cos();
    let (sp, cp) = pitch_rad.sin_cos();
    let x = cp * m_b.x + sr * sp * m_b.y + cr * sp * m_b.z;
    let y = cr * m_b.y - sr * m_b.z;
    let (m_yn, m_xn) = declination_rad.sin_cos();
    wrap_pi((m_yn * x - m_xn * y).atan2(m_xn * x + m_yn * y))
}

/// What the alignment found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignmentResult {
    /// Roll, pitch (Eq. 25) and yaw (Eq. 33), radians.
    pub euler_rad: Vector3<f64>,
    /// Mean gyro reading over the window: the initial gyro bias (rad/s).
    pub gyro_bias_radps: Vector3<f64>,
    /// Mean specific force (m/s²) and field (µT) over the window, in body axes.
    pub mean_specific_force_mps2: Vector3<f64>,
    pub mean_magnetic_field_ut: Vector3<f64>,
    /// False when no magnetometer sample was usable: the yaw is then 0 and unknown.
    pub heading_from_magnetometer: bool,
    /// Samples averaged (IMU, and of them with a usable field).
    pub samples: u32,
    pub magnetometer_samples: u32,
    /// Standard deviation of the gyro per axis over the window (rad/s).
    pub gyro_std_radps: Vector3<f64>,
    /// Standard deviation of the specific-force magnitude over the window (m/s²).
    pub specific_force_norm_std_mps2: f64,
    /// Standard deviation of the specific force per body axis over the window (m/s²): the
    /// accelerometer's noise, and the tilt changing while the average was taken.
    pub specific_force_std_mps2: Vector3<f64>,
}

/// Running averages over the alignment window: the "low-pass filter" of Fig. 4.7. Sums are
/// accumulated about the first sample, so that a large constant (gravity) does not cost
/// precision in the variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aligner {
    start_ns: Option<u64>,
    last_ns: u64,
    n: u32,
    n_mag: u32,
    gyro_ref: Vector3<f64>,
    force_ref: Vector3<f64>,
    gyro_sum: Vector3<f64>,
    gyro_sum_sq: Vector3<f64>,
    force_sum: Vector3<f64>,
    force_sum_sq: Vector3<f64>,
    norm_ref: f64,
    norm_sum: f64,
    norm_sum_sq: f64,
    mag_sum: Vector3<f64>,
}

impl Default for Aligner {
    fn default() -> Self {
        Self::new()
    }
}

impl Aligner {
    pub const fn new() -> Self {
        Self {
            start_ns: None,
            last_ns: 0,
            n: 0,
            n_mag: 0,
            gyro_ref: Vector3::new(0.0, 0.0, 0.0),
            force_ref: Vector3::new(0.0, 0.0, 0.0),
            gyro_sum: Vector3::new(0.0, 0.0, 0.0),
            gyro_sum_sq: Vector3::new(0.0, 0.0, 0.0),
            force_sum: Vector3::new(0.0, 0.0, 0.0),
            force_sum_sq: Vector3::new(0.0, 0.0, 0.0),
            norm_ref: 0.0,
            norm_sum: 0.0,
            norm_sum_sq: 0.0,
            mag_sum: Vector3::new(0.0, 0.0, 0.0),
        }
    }

    /// Adds one sample (body axes). `field_ut` is `None` when the magnetometer part was unusable.
    pub fn add(
        &mut self,
        stamp_ns: u64,
        rate_radps: &Vector3<f64>,
        force_mps2: &Vector3<f64>,
        field_ut: Option<&Vector3<f64>>,
    ) {
        if self.start_ns.is_none() {
            self.start_ns = Some(stamp_ns);
            self.gyro_ref = *rate_radps;
            self.force_ref = *force_mps2;
            self.norm_ref = force_mps2.norm();
        }
        self.last_ns = stamp_ns;
        self.n += 1;
        let dw = rate_radps - self.gyro_ref;
        self.gyro_sum += dw;
        self.gyro_sum_sq += dw.component_mul(&dw);
        let df = force_mps2 - self.force_ref;
        self.force_sum += df;
        self.force_sum_sq += df.component_mul(&df);
        let dn = force_mps2.norm() - self.norm_ref;
        self.norm_sum += dn;
        self.norm_sum_sq += dn * dn;
        if let Some(m) = field_ut {
            self.n_mag += 1;
            self.mag_sum += m;
        }
    }

    /// Time covered so far (s).
    pub fn elapsed_s(&self) -> f64 {
        match self.start_ns {
            Some(start) => self.last_ns.saturating_sub(start) as f64 * 1e-9,
            None => 0.0,
        }
    }

    /// Samples so far.
    pub fn samples(&self) -> u32 {
        self.n
    }

    /// Stamp of the first sample, if any.
    pub fn start_ns(&self) -> Option<u64> {
        self.start_ns
    }

    /// The attitude and bias from the samples so far (Eq. 25 and Eq. 33 on the means);
    /// `None` before the first sample.
    pub fn result(&self, declination_rad: f64) -> Option<AlignmentResult> {
        if self.n == 0 {
            return None;
        }
        let n = f64::from(self.n);
        let gyro_mean_dev = self.gyro_sum / n;
        let gyro_var = (self.gyro_sum_sq / n - gyro_mean_dev.component_mul(&gyro_mean_dev))
            .map(|v| v.max(0.0) * n / (n - 1.0).max(1.0));
        let norm_mean_dev = self.norm_sum / n;
        let norm_var = (self.norm_sum_sq / n - norm_mean_dev * norm_mean_dev).max(0.0) * n
            / (n - 1.0).max(1.0);
        let force_mean_dev = self.force_sum / n;
        let force_var = (self.force_sum_sq / n - force_mean_dev.component_mul(&force_mean_dev))
            .map(|v| v.max(0.0) * n / (n - 1.0).max(1.0));
        let force = self.force_ref + force_mean_dev;
        let (roll, pitch) = tilt_from_specific_force(&force);
        let (field, yaw, from_mag) = if self.n_mag > 0 {
            let field = self.mag_sum / f64::from(self.n_mag);
            let yaw = heading_from_magnetic_field(&field, roll, pitch, declination_rad);
            (field, yaw, true)
        } else {
            (Vector3::zeros(), 0.0, false)
        };
        Some(AlignmentResult {
            euler_rad: Vector3::new(roll, pitch, yaw),
            gyro_bias_radps: self.gyro_ref + gyro_mean_dev,
            mean_specific_force_mps2: force,
            mean_magnetic_field_ut: field,
            heading_from_magnetometer: from_mag,
            samples: self.n,
            magnetometer_samples: self.n_mag,
            gyro_std_radps: gyro_var.map(f64::sqrt),
            specific_force_norm_std_mps2: norm_var.sqrt(),
            specific_force_std_mps2: force_var.map(f64::sqrt),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::DEG;
    use nalgebra::Rotation3;

    #[test]
    fn eq_25_four_quadrant_form_equals_the_printed_asin_form() {
        let g = 9.80665;
        for &(r, p) in &[(10.0, 20.0), (-35.0, 5.0), (60.0, -45.0), (-80.0, -10.0)] {
            let rot = Rotation3::from_euler_angles(r * DEG, p * DEG, 0.7);
            let f = rot.inverse() * Vector3::new(0.0, 0.0, -g);
            let theta = (f.x / g).asin();
            let phi = (-f.y / (g * theta.cos())).asin();
            let (roll, pitch) = tilt_from_specific_force(&f);
            assert!((pitch - theta).abs() < 1e-12);
            assert!((roll - phi).abs() < 1e-12);
        }
    }
}
