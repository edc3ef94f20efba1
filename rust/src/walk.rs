//! A person's walk through the cell, as the Python side draws it
//! (`mldenv.sim.people.Walk`): along a straight lane from its start to its end at a
//! constant speed, a pause there, and back; absent before and after.

use crate::error::{check_finite, GeometryError, Result};

/// One walk, on the world's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walk {
    /// Where the person appears and, later, leaves (floor x, y, metres).
    pub start: [f64; 2],
    /// Where the person turns back.
    pub end: [f64; 2],
    /// Walking speed, m/s, > 0.
    pub speed: f64,
    /// Seconds standing at the end, >= 0.
    pub pause: f64,
    /// Seconds from `begins` until the person appears, >= 0.
    pub delay: f64,
    /// World time at which the walk was drawn (its clock's zero).
    pub begins: f64,
}

/// Where a walk has its person at some time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Place {
    pub xy: [f64; 2],
    /// Facing, rad about z.
    pub heading: f64,
    /// Whether the person is in the scene.
    pub present: bool,
}

impl Walk {
    pub fn new(
        start: [f64; 2],
        end: [f64; 2],
        speed: f64,
        pause: f64,
        delay: f64,
        begins: f64,
    ) -> Result<Self> {
        check_finite("walk", &[start[0], start[1], end[0], end[1], begins])?;
        if !(speed.is_finite() && speed > 0.0) {
            return Err(GeometryError::range(
                "speed",
                format!("must be finite and > 0, got {speed}"),
            ));
        }
        for (arg, v) in [("pause", pause), ("delay", delay)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GeometryError::range(
                    arg,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        let length = (end[0] - start[0]).hypot(end[1] - start[1]);
        if length < 1e-6 {
            return Err(GeometryError::range(
                "walk",
                format!("needs distinct start and end, got {start:?}"),
            ));
        }
        Ok(Self {
            start,
            end,
            speed,
            pause,
            delay,
            begins,
        })
    }

    fn leg(&self) -> f64 {
        (self.end[0] - self.start[0]).hypot(self.end[1] - self.start[1]) / self.speed
    }

    /// World times at which the person appears and leaves.
    pub fn presence(&self) -> (f64, f64) {
        let appear = self.begins + self.delay;
        (appear, appear + 2.0 * self.leg() + self.pause)
    }

    /// Where the person is at world time `t` (the arithmetic of the Python `Walk.position`,
    /// term for term, so both give the same floats).
    pub fn at(&self, t: f64) -> Place {
        let [x0, y0] = self.start;
        let [x1, y1] = self.end;
        let heading = (y1 - y0).atan2(x1 - x0);
        let walk = self.leg();
        let s = (t - self.begins) - self.delay;
        if s < 0.0 || s > 2.0 * walk + self.pause {
            return Place {
                xy: [x0, y0],
                heading,
                present: false,
            };
        }
        if s <= walk {
            let f = s / walk;
            return Place {
                xy: [x0 + (x1 - x0) * f, y0 + (y1 - y0) * f],
                heading,
                present: true,
            };
        }
        if s <= walk + self.pause {
            return Place {
                xy: [x1, y1],
                heading,
                present: true,
            };
        }
        let f = (s - walk - self.pause) / walk;
        Place {
            xy: [x1 + (x0 - x1) * f, y1 + (y0 - y1) * f],
            heading: heading + std::f64::consts::PI,
            present: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_pause_and_out_again() {
        let w = Walk::new([0.0, -3.0], [0.0, -1.0], 1.0, 2.0, 0.5, 10.0).unwrap();
        assert_eq!(w.presence(), (10.5, 10.5 + 4.0 + 2.0));
        assert!(!w.at(10.4).present && !w.at(16.6).present);
        let p = w.at(11.5);
        assert!(p.present && (p.xy[1] + 2.0).abs() < 1e-12);
        assert!((p.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(w.at(13.0).xy, [0.0, -1.0]);
        let back = w.at(15.5);
        assert!((back.xy[1] + 2.0).abs() < 1e-12);
        assert!((back.heading - 1.5 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn bad_walks_are_named() {
        let bad = |s, p, d, end| Walk::new([0.0, 0.0], end, s, p, d, 0.0).unwrap_err();
        assert!(bad(0.0, 1.0, 0.0, [1.0, 0.0])
            .to_string()
            .starts_with("speed"));
        assert!(bad(1.0, -1.0, 0.0, [1.0, 0.0])
            .to_string()
            .starts_with("pause"));
        assert!(bad(1.0, 1.0, f64::NAN, [1.0, 0.0])
            .to_string()
            .starts_with("delay"));
        assert!(bad(1.0, 1.0, 0.0, [0.0, 0.0])
            .to_string()
            .contains("distinct"));
    }
}
