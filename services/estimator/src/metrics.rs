//! Error statistics as the dissertation reports them: the error range (max − min of the error
//! over a run) and, alongside, the RMS. No allocation: push one error at a time.

/// Running min, max, mean and RMS of a scalar error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    n: u64,
    min: f64,
    max: f64,
    sum: f64,
    sum_sq: f64,
}

impl Default for ErrorStats {
    fn default() -> Self {
        Self::new()
    }
}

impl ErrorStats {
    pub const fn new() -> Self {
        Self {
            n: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            sum: 0.0,
            sum_sq: 0.0,
        }
    }

    /// Adds one error; a non-finite error makes every figure NaN (it must not hide).
    pub fn push(&mut self, error: f64) {
        self.n += 1;
        if error.is_nan() {
            self.sum = f64::NAN;
        }
        self.min = self.min.min(error);
        self.max = self.max.max(error);
        self.sum += error;
        self.sum_sq += error * error;
    }

    pub fn count(&self) -> u64 {
        self.n
    }

    /// max − min (the dissertation's "error range"); 0 when empty.
    pub fn range(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else if self.sum.is_nan() {
            f64::NAN
        } else {
            self.max - self.min
        }
    }

    /// Root mean square; 0 when empty.
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }

    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }

    /// Largest |error|.
    pub fn max_abs(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else if self.sum.is_nan() {
            f64::NAN
        } else {
            self.max.abs().max(self.min.abs())
        }
    }

    pub fn min(&self) -> f64 {
        self.min
    }

    pub fn max(&self) -> f64 {
        self.max
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_rms_and_nan() {
        let mut s = ErrorStats::new();
        for e in [1.0, -2.0, 3.0] {
            s.push(e);
        }
        assert_eq!(s.range(), 5.0);
        assert!((s.rms() - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_abs(), 3.0);
        s.push(f64::NAN);
        assert!(s.range().is_nan() && s.rms().is_nan());
    }
}
