//! Fixed rings of the newest samples (no allocation): the rest detector's window for the
//! zero-angular-rate update, and the window of gravity innovations.

use nalgebra::Vector3;

/// Ring capacity (samples): 1.28 s at 100 Hz.
pub const CAPACITY: usize = 128;

/// The newest `CAPACITY` values of `T`, oldest overwritten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ring<T> {
    buf: [T; CAPACITY],
    head: usize,
    len: usize,
}

impl<T: Copy> Ring<T> {
    /// An empty ring, its slots set to `blank`.
    pub const fn filled(blank: T) -> Self {
        Self {
            buf: [blank; CAPACITY],
            head: 0,
            len: 0,
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(&mut self, value: T) {
        self.buf[self.head] = value;
        self.head = (self.head + 1) % CAPACITY;
        self.len = (self.len + 1).min(CAPACITY);
    }

    /// The `k`-th newest value (0 = newest; `k` below [`Self::len`]).
    pub fn newest(&self, k: usize) -> T {
        self.buf[(self.head + CAPACITY - 1 - k) % CAPACITY]
    }
}

/// One IMU step in the rest detector's window: body rate, specific force, and the attitude
/// increment the step would have applied (kept for the catch-up when a hold ends).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestSample {
    pub rate: Vector3<f64>,
    pub force: Vector3<f64>,
    pub increment: Vector3<f64>,
}

const ZERO: Vector3<f64> = Vector3::new(0.0, 0.0, 0.0);

/// The newest IMU steps.
pub type Window = Ring<RestSample>;

/// The newest vectors, for windowed means.
pub type VectorRing = Ring<Vector3<f64>>;

impl Default for Window {
    fn default() -> Self {
        Self::new()
    }
}

/// Statistics of the newest `n` samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStats {
    pub n: usize,
    /// Mean of `|ω − b|²` (rad²/s²).
    pub rate_energy: f64,
    /// Mean of `ω − b` (rad/s).
    pub rate_mean: Vector3<f64>,
    /// Mean of `|f − mean f|²` ((m/s²)²).
    pub force_energy: f64,
    /// Mean of `f` (m/s²).
    pub force_mean: Vector3<f64>,
}

impl Window {
    pub const fn new() -> Self {
        Self::filled(RestSample {
            rate: ZERO,
            force: ZERO,
            increment: ZERO,
        })
    }

    /// Statistics of the newest `n` samples (fewer if fewer are held), with the gyro bias `bias`
    /// removed. Two passes, so the large constant in the specific force (gravity) costs no
    /// precision.
    pub fn stats(&self, n: usize, bias: &Vector3<f64>) -> WindowStats {
        let n = n.min(self.len).max(1);
        let mut rate_sum = Vector3::zeros();
        let mut rate_sq = 0.0;
        let mut force_sum = Vector3::zeros();
        for k in 0..n {
            let sample = self.newest(k);
            let w = sample.rate - bias;
            rate_sum += w;
            rate_sq += w.norm_squared();
            force_sum += sample.force;
        }
        let nf = n as f64;
        let force_mean = force_sum / nf;
        let mut force_sq = 0.0;
        for k in 0..n {
            force_sq += (self.newest(k).force - force_mean).norm_squared();
        }
        WindowStats {
            n,
            rate_energy: rate_sq / nf,
            rate_mean: rate_sum / nf,
            force_energy: force_sq / nf,
            force_mean,
        }
    }

    /// The attitude increment of the `k`-th newest sample (0 = newest).
    pub fn increment(&self, k: usize) -> Vector3<f64> {
        self.newest(k).increment
    }

    /// Mean of the newest `n` specific forces, each less the centripetal term `(ω − b) × v` of
    /// its own rate at the body velocity `velocity_body` (zero when unknown), and turned into
    /// the newest sample's body axes by the attitude increments after it, so a rotation within
    /// the window does not tilt the mean.
    pub fn force_mean_in_newest_axes(
        &self,
        n: usize,
        bias: &Vector3<f64>,
        velocity_body: &Vector3<f64>,
    ) -> Vector3<f64> {
        let n = n.min(self.len).max(1);
        let mut to_newest = nalgebra::UnitQuaternion::identity();
        let mut sum = Vector3::zeros();
        for k in 0..n {
            let sample = self.newest(k);
            let centripetal = (sample.rate - bias).cross(velocity_body);
            sum += to_newest.inverse() * (sample.force - centripetal);
            to_newest = crate::math::exp_rotation(&sample.increment) * to_newest;
        }
        sum / n as f64
    }
}

impl Default for VectorRing {
    fn default() -> Self {
        Self::new()
    }
}

impl VectorRing {
    pub const fn new() -> Self {
        Self::filled(ZERO)
    }

    /// Mean of the newest `n` (fewer if fewer are held; zero when empty) and how many.
    pub fn mean(&self, n: usize) -> (Vector3<f64>, usize) {
        let n = n.min(self.len);
        if n == 0 {
            return (Vector3::zeros(), 0);
        }
        let mut sum = Vector3::zeros();
        for k in 0..n {
            sum += self.newest(k);
        }
        (sum / n as f64, n)
    }
}
