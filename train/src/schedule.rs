//! Reduce-on-plateau learning-rate schedule (PyTorch semantics, mode "min", relative threshold),
//! which burn 0.22 does not ship. Serialisable so a resumed run continues the same schedule.

use serde::{Deserialize, Serialize};

/// Lowers the learning rate by `factor` when the validation loss stops improving.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReduceOnPlateau {
    /// Current learning rate.
    pub lr: f64,
    /// Multiplier applied on a plateau.
    pub factor: f64,
    /// Epochs without improvement tolerated before reducing.
    pub patience: usize,
    /// Floor of the learning rate.
    pub min_lr: f64,
    /// Relative improvement needed to count as better (PyTorch default 1e-4).
    pub threshold: f64,
    /// Best metric seen so far.
    pub best: Option<f64>,
    /// Consecutive epochs without improvement.
    pub bad_epochs: usize,
}

impl ReduceOnPlateau {
    /// New schedule starting at `lr`.
    pub fn new(lr: f64, factor: f64, patience: usize, min_lr: f64) -> Self {
        Self {
            lr,
            factor,
            patience,
            min_lr,
            threshold: 1e-4,
            best: None,
            bad_epochs: 0,
        }
    }

    /// Feeds one validation metric and returns the learning rate for the next epoch.
    pub fn step(&mut self, metric: f64) -> f64 {
        let better = match self.best {
            None => true,
            Some(b) => metric < b * (1.0 - self.threshold.copysign(b)),
        };
        if better {
            self.best = Some(metric);
            self.bad_epochs = 0;
        } else {
            self.bad_epochs += 1;
            if self.bad_epochs > self.patience {
                self.lr = (self.lr * self.factor).max(self.min_lr);
                self.bad_epochs = 0;
            }
        }
        self.lr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patience_zero_reduces_on_every_non_improving_epoch() {
        let mut s = ReduceOnPlateau::new(1e-4, 0.3, 0, 1e-9);
        assert_eq!(s.step(1.0), 1e-4); // first value is the best
        assert_eq!(s.step(0.9), 1e-4); // improved
        assert!((s.step(0.95) - 3e-5).abs() < 1e-15); // worse -> x0.3
        assert!((s.step(0.9) - 9e-6).abs() < 1e-15); // equal is not better -> x0.3
        assert!((s.step(0.5) - 9e-6).abs() < 1e-15); // improved, unchanged
    }

    #[test]
    fn patience_and_floor() {
        let mut s = ReduceOnPlateau::new(1.0, 0.5, 2, 0.3);
        s.step(1.0);
        assert_eq!(s.step(1.0), 1.0);
        assert_eq!(s.step(1.0), 1.0);
        assert_eq!(s.step(1.0), 0.5); // third bad epoch > patience 2
        for _ in 0..3 {
            s.step(2.0);
        }
        assert_eq!(s.lr, 0.3); // 0.25 floored at 0.3
        // Improvement within the relative threshold (1e-4) does not count.
        let mut t = ReduceOnPlateau::new(1.0, 0.5, 0, 0.0);
        t.step(1.0);
        assert_eq!(t.step(0.99995), 0.5);
    }
}
