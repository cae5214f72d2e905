//! A motor's output angle accumulated across encoder wraps: the cable
//! displacement the telemetry reports is this angle times the spool radius.

/// Accumulates a motor's output angle across encoder wraps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Unwrapper {
    last: Option<f64>,
    output_rad: f64,
}

impl Unwrapper {
    /// Takes a reported angle, rad. `gear: Some(g)`: a single-turn encoder
    /// angle in [0, 2π) on the rotor, `g` encoder turns per output turn (the
    /// step between readings is taken as the shorter way round, so the rotor
    /// must turn less than half a turn per reading); `None`: the output angle
    /// itself, multi-turn.
    pub fn update(&mut self, angle_rad: f64, gear: Option<f64>) {
        if !angle_rad.is_finite() {
            return;
        }
        if let Some(prev) = self.last {
            let d = angle_rad - prev;
            self.output_rad += match gear {
                Some(g) => {
                    let tau = std::f64::consts::TAU;
                    ((d + tau / 2.0).rem_euclid(tau) - tau / 2.0) / g
                }
                None => d,
            };
        }
        self.last = Some(angle_rad);
    }

    /// Output angle turned since the first reading, rad (None before it).
    pub fn output_angle_rad(&self) -> Option<f64> {
        self.last.map(|_| self.output_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A V1.62 encoder on a 9:1 rotor: 2.5 output turns forward in steps of
    /// 0.3 rad of rotor angle wrap many times; the unwrapped output angle is
    /// the sum of the steps over 9 (reference: the exact sum; tolerance 1e-9
    /// rad, rounding of 150 additions).
    #[test]
    fn unwraps_a_rotor_encoder() {
        let mut u = Unwrapper::default();
        let mut rotor = 0.0f64;
        assert_eq!(u.output_angle_rad(), None);
        for _ in 0..=471 {
            u.update(rotor.rem_euclid(std::f64::consts::TAU), Some(9.0));
            rotor += 0.3;
        }
        let want = 471.0 * 0.3 / 9.0;
        let got = u.output_angle_rad().expect("read");
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        let mut v = Unwrapper::default();
        v.update(1.0, None);
        v.update(-7.5, None);
        assert_eq!(v.output_angle_rad(), Some(-8.5));
    }
}
