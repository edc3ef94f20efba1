//! Speed and separation monitoring (ISO/TS 15066 5.5.4): the largest scale of an arm's
//! commanded joint velocities that keeps every person beyond the protective separation
//! distance, or a protective stop when no scale does.
//!
//! The protective separation distance (ISO/TS 15066 Eq. 1, the terms as Marvel and
//! Norcross, Robotics and CIM 44, 2017, spell them out) is
//! `S_p = S_h + S_r + S_s + C + Z_d + Z_r`:
//! - `S_h = v_h (T_r + T_s)`: how far the person walks while the arm reacts and stops, at
//!   the person's speed `v_h` (ISO 13855's 1.6 m/s where it is not measured);
//! - `S_r + S_s`: how far the arm moves while it reacts (its command is held for the
//!   reaction time `T_r`: a control period and any latency) and while it brakes to rest
//!   within the stopping time `T_s` (at constant deceleration);
//! - `C`: the intrusion distance (how far a body part reaches past what the sensor
//!   detects), `Z_d` and `Z_r`: the person's and the arm's position uncertainty.
//!
//! The arm's travel is bounded per solid and in every direction (not only towards the
//! person), with the bound the kinematic cell's conservative advancement uses
//! ([`crate::cell`]): `t` seconds into a command, no point of a solid moves faster than
//! `a + b t`, with `a` the sum over the joints of `|qdot_i|` times the solid's reach from
//! axis `i` now (measured on the capsule that holds the solid, and never more than its
//! reach in any pose), and `b` how fast the joints after axis `i` can change that reach.
//! A command scaled by `s` scales `a` by `s` and `b` by `s^2`. Over the held period and
//! the brake (speed profile `g`: 1 until `T_r`, then falling linearly to 0 at
//! `T_r + T_s`) a solid moves at most
//! `D(s) = s a K + s^2 b M`, `K = ∫ g = T_r + T_s / 2`,
//! `M = ∫ g t = T_r^2 / 2 + T_r T_s / 2 + T_s^2 / 6`.
//! For every solid the command moves and every element of a person (a capsule; a point
//! is one of radius 0, each with its own speed) at gap `d`, the scale must keep
//! `d >= v_h (T_r + T_s) + D(s) + C + Z_d + Z_r`: the largest `s` in [0, 1] that does is
//! the positive root of a quadratic. An arm still moving when the command comes (joint
//! velocities `current`, the physics' motors shedding an earlier command's speed) may
//! carry on, braking linearly, for up to `T_s` on top of the new command: each solid's
//! `a_c T_s / 2 + b_c T_s^2 / 6` at those velocities is added to the fixed part of `S_p`,
//! and the two motions' cross terms of the reach growth
//! (`cross(current, qdot) T_s^2 / 6 + cross(qdot, current) M`, see
//! `Arm::cross_drift` in `cell.rs`) to its slope in `s`. When even `s = 0` fails (a
//! person already inside the protective distance of a solid the command would move) the
//! verdict is a protective stop. Solids the command does not move (the base; every solid
//! when `qdot` is zero) bound nothing: a person may walk up to an arm at rest, and the
//! arm stays at rest.

use crate::cell::Arm;
pub use crate::cell::Capsule;
use crate::collide::{point_segment_sq, segment_segment_sq};
use crate::error::{check_finite, check_rows, GeometryError, Result};
use nalgebra::{Isometry3, Point3};

/// The timing and margins of the protective separation distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// `T_r`, seconds: how long a command holds before the monitor can change it.
    pub reaction_time: f64,
    /// `T_s`, seconds: how long the arm takes to brake to rest from full speed.
    pub stopping_time: f64,
    /// `C`, metres.
    pub intrusion: f64,
    /// `Z_d`, metres.
    pub person_uncertainty: f64,
    /// `Z_r`, metres.
    pub robot_uncertainty: f64,
}

impl Params {
    /// Checked parameters: `reaction_time` finite and > 0, the rest finite and >= 0.
    pub fn new(
        reaction_time: f64,
        stopping_time: f64,
        intrusion: f64,
        person_uncertainty: f64,
        robot_uncertainty: f64,
    ) -> Result<Self> {
        if !(reaction_time.is_finite() && reaction_time > 0.0) {
            return Err(GeometryError::range(
                "reaction_time",
                format!("must be finite and > 0, got {reaction_time}"),
            ));
        }
        for (arg, v) in [
            ("stopping_time", stopping_time),
            ("intrusion", intrusion),
            ("person_uncertainty", person_uncertainty),
            ("robot_uncertainty", robot_uncertainty),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GeometryError::range(
                    arg,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        Ok(Self {
            reaction_time,
            stopping_time,
            intrusion,
            person_uncertainty,
            robot_uncertainty,
        })
    }

    /// `T_r + T_s`: how long the person may walk before the arm is at rest.
    pub fn horizon(&self) -> f64 {
        self.reaction_time + self.stopping_time
    }

    /// `∫ g` and `∫ g t` of the speed profile (see the module docstring).
    fn profile(&self) -> (f64, f64) {
        let (r, s) = (self.reaction_time, self.stopping_time);
        (r + s / 2.0, r * r / 2.0 + r * s / 2.0 + s * s / 6.0)
    }

    /// `C + Z_d + Z_r`.
    pub fn margin(&self) -> f64 {
        self.intrusion + self.person_uncertainty + self.robot_uncertainty
    }
}

/// An element of a person as the obstacle source gives it: the capsule about the segment
/// `a b` (a point when `a == b`) with `radius`, approaching at up to `speed` m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Element {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub radius: f64,
    pub speed: f64,
}

impl Element {
    /// Elements from rows of `[ax, ay, az, bx, by, bz, radius]` and one speed per row;
    /// errors name `people` and `speeds`.
    pub fn rows(people: &[f64], speeds: &[f64]) -> Result<Vec<Element>> {
        if !people.len().is_multiple_of(7) || people.len() / 7 != speeds.len() {
            return Err(GeometryError::shape(
                "speeds",
                format!("({},)", people.len() / 7),
                &[speeds.len()],
            ));
        }
        check_finite("people", people)?;
        check_finite("speeds", speeds)?;
        people
            .chunks_exact(7)
            .zip(speeds)
            .enumerate()
            .map(|(i, (r, &speed))| {
                if r[6] < 0.0 {
                    return Err(GeometryError::range(
                        "people",
                        format!("radii must be >= 0, got {} in row {i}", r[6]),
                    ));
                }
                if speed < 0.0 {
                    return Err(GeometryError::range(
                        "speeds",
                        format!("must be >= 0, got {speed} at {i}"),
                    ));
                }
                Ok(Element {
                    a: Point3::new(r[0], r[1], r[2]),
                    b: Point3::new(r[3], r[4], r[5]),
                    radius: r[6],
                    speed,
                })
            })
            .collect()
    }

    /// The capsules of a body, rows of `[ax, ay, az, bx, by, bz, radius]` in its own
    /// frame, placed at each of `poses`, each pose's capsules with its `speeds` entry;
    /// errors name `body` and `speeds`.
    pub fn placed(body: &[f64], poses: &[Isometry3<f64>], speeds: &[f64]) -> Result<Vec<Element>> {
        if check_rows("body", body, 7)? == 0 {
            return Err(GeometryError::range(
                "body",
                "must hold at least one capsule",
            ));
        }
        check_finite("body", body)?;
        if let Some(i) = body.chunks_exact(7).position(|r| r[6] < 0.0) {
            return Err(GeometryError::range(
                "body",
                format!("radii must be >= 0, got {} in row {i}", body[7 * i + 6]),
            ));
        }
        if speeds.len() != poses.len() {
            return Err(GeometryError::shape(
                "speeds",
                format!("({},)", poses.len()),
                &[speeds.len()],
            ));
        }
        check_finite("speeds", speeds)?;
        if let Some(i) = speeds.iter().position(|&v| v < 0.0) {
            return Err(GeometryError::range(
                "speeds",
                format!("must be >= 0, got {} at {i}", speeds[i]),
            ));
        }
        Ok(poses
            .iter()
            .zip(speeds)
            .flat_map(|(pose, &speed)| {
                body.chunks_exact(7).map(move |r| Element {
                    a: pose * Point3::new(r[0], r[1], r[2]),
                    b: pose * Point3::new(r[3], r[4], r[5]),
                    radius: r[6],
                    speed,
                })
            })
            .collect())
    }
}

/// The monitor's answer for one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The largest scale in [0, 1] of the command that keeps every separation above `S_p`.
    pub scale: f64,
    /// Whether no scale does: a protective stop (`scale` is 0).
    pub stop: bool,
    /// The smallest gap from a solid the command moves to a person element, metres
    /// (infinite when none).
    pub separation: f64,
    /// `S_p` of the pair that sets the scale (or, at scale 1, of the pair with the least
    /// room to spare), metres; 0 when no pair counts.
    pub protective: f64,
    /// That pair: the arm's solid and the person element.
    pub pair: Option<(usize, usize)>,
}

/// An arm's speed and separation monitor (see the module docstring).
#[derive(Debug, Clone)]
pub struct Monitor {
    arm: Arm,
    params: Params,
}

impl Monitor {
    pub fn new(arm: Arm, params: Params) -> Self {
        Self { arm, params }
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn dof(&self) -> usize {
        self.arm.chain.dof()
    }

    fn check_joints(&self, args: &[(&'static str, &[f64])]) -> Result<()> {
        let d = self.dof();
        for &(arg, v) in args {
            if v.len() != d {
                return Err(GeometryError::shape(arg, format!("({d},)"), &[v.len()]));
            }
            check_finite(arg, v)?;
        }
        Ok(())
    }

    /// Each solid's holding capsule in the world at joint angles `q`: segment ends and
    /// radius.
    pub fn capsules(&self, q: &[f64]) -> Result<Vec<Capsule>> {
        self.check_joints(&[("q", q)])?;
        Ok(self.arm.world_capsules(&self.arm.frames(q)))
    }

    /// Per solid, `(a, b)` of its speed bound `a + b t` at joint angles `q` (world link
    /// frames `frames`, capsules `caps`) and velocities `qdot`.
    fn rates(&self, frames: &[Isometry3<f64>], caps: &[Capsule], qdot: &[f64]) -> Vec<(f64, f64)> {
        let joints = self.arm.chain.joints();
        let mut a = vec![0.0; caps.len()];
        for (i, v) in qdot.iter().enumerate() {
            if *v == 0.0 {
                continue;
            }
            let j = self.arm.chain.actuated(i);
            let origin = frames[j].translation.vector;
            let axis = frames[j].rotation
                * joints[j]
                    .axis
                    .map_or(nalgebra::Vector3::z(), |u| u.into_inner());
            for (p, &(ca, cb, r)) in caps.iter().enumerate() {
                let reach = self.arm.reach(i, p);
                if reach == 0.0 {
                    continue;
                }
                let across = |x: &Point3<f64>| {
                    let d = x.coords - origin;
                    (d - axis * d.dot(&axis)).norm()
                };
                a[p] += v.abs() * (across(&ca).max(across(&cb)) + r).min(reach);
            }
        }
        a.into_iter().zip(self.arm.drift(qdot)).collect()
    }

    /// The verdict on commanding joint velocities `qdot` at joint angles `q` with the
    /// people's `elements` about, the arm moving at joint velocities `current` now (see
    /// the module docstring).
    pub fn verdict(
        &self,
        q: &[f64],
        qdot: &[f64],
        current: &[f64],
        elements: &[Element],
    ) -> Result<Verdict> {
        self.check_joints(&[("q", q), ("qdot", qdot), ("current", current)])?;
        let frames = self.arm.frames(q);
        let caps = self.arm.world_capsules(&frames);
        let rates = self.rates(&frames, &caps, qdot);
        let (k, m) = self.params.profile();
        let ts = self.params.stopping_time;
        // Per solid: what the braking of the current motion adds to S_p, and to its slope.
        let mut carry = vec![(0.0, 0.0); caps.len()];
        if ts > 0.0 && current.iter().any(|&v| v != 0.0) {
            let (to, from) = (
                self.arm.cross_drift(current, qdot),
                self.arm.cross_drift(qdot, current),
            );
            for (p, (&(a, b), c)) in self
                .rates(&frames, &caps, current)
                .iter()
                .zip(&mut carry)
                .enumerate()
            {
                *c = (
                    a * ts / 2.0 + b * ts * ts / 6.0,
                    to[p] * ts * ts / 6.0 + from[p] * m,
                );
            }
        }
        let horizon = self.params.horizon();
        let margin = self.params.margin();
        // The pair that sets the verdict: the deepest inside its protective distance if
        // any is, else the one that allows the least scale (unclamped).
        let mut deepest: Option<(f64, f64, (usize, usize))> = None;
        // (scale, (S_p's fixed part, its slope in s, its curvature in s), pair)
        type Least = (f64, (f64, f64, f64), (usize, usize));
        let mut least: Option<Least> = None;
        let mut separation = f64::INFINITY;
        for (p, ((&(ca, cb, r), &(a, b)), &(carried, cross))) in
            caps.iter().zip(&rates).zip(&carry).enumerate()
        {
            if a == 0.0 && b == 0.0 {
                continue;
            }
            let (lin, quad) = (a * k + cross, b * m);
            for (e, el) in elements.iter().enumerate() {
                let core = if el.a == el.b {
                    point_segment_sq(&el.a, &ca, &cb)
                } else {
                    segment_segment_sq(&ca, &cb, &el.a, &el.b)
                };
                let gap = core.sqrt() - r - el.radius;
                separation = separation.min(gap);
                let fixed = el.speed * horizon + margin + carried;
                let room = gap - fixed;
                if room < 0.0 {
                    if deepest.is_none_or(|(d, _, _)| room < d) {
                        deepest = Some((room, fixed, (p, e)));
                    }
                    continue;
                }
                // The largest s with quad s^2 + lin s <= room, in the form that loses
                // nothing when quad is small.
                let s = if room > 0.0 {
                    2.0 * room / (lin + (lin * lin + 4.0 * quad * room).sqrt())
                } else {
                    0.0
                };
                if least.is_none_or(|(best, _, _)| s < best) {
                    least = Some((s, (fixed, lin, quad), (p, e)));
                }
            }
        }
        Ok(match (deepest, least) {
            (Some((_, fixed, pair)), _) => Verdict {
                scale: 0.0,
                stop: true,
                separation,
                protective: fixed,
                pair: Some(pair),
            },
            (None, Some((s, (fixed, lin, quad), pair))) => {
                let scale = s.min(1.0);
                Verdict {
                    scale,
                    stop: false,
                    separation,
                    protective: fixed + lin * scale + quad * scale * scale,
                    pair: Some(pair),
                }
            }
            (None, None) => Verdict {
                scale: 1.0,
                stop: false,
                separation,
                protective: 0.0,
                pair: None,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::Part;
    use crate::collide::Solid;
    use crate::kinematics::{unit_axis, Chain, Joint};
    use crate::testing::Lcg;
    use nalgebra::Vector3;

    /// A pedestal at the origin (a ball on the base), a yaw joint at height 1, then
    /// `pitches` pitch joints, each 0.6 m on from the last along its link's z, each link
    /// a capsule of radius 0.05 from its joint to the next.
    fn arm(pitches: usize) -> Arm {
        let z = unit_axis([0.0, 0.0, 1.0]).unwrap();
        let y = unit_axis([0.0, 1.0, 0.0]).unwrap();
        let mut joints = vec![Joint {
            parent: None,
            origin: Isometry3::translation(0.0, 0.0, 1.0),
            axis: Some(z),
        }];
        for i in 0..pitches {
            joints.push(Joint {
                parent: Some(i),
                origin: Isometry3::translation(0.0, 0.0, if i == 0 { 0.0 } else { 0.6 }),
                axis: Some(y),
            });
        }
        let n = joints.len();
        let chain = Chain::new(
            Isometry3::identity(),
            joints,
            (0..n).collect(),
            vec![-3.5; n],
            vec![3.5; n],
        )
        .unwrap();
        let mut parts: Vec<Part> = (1..n)
            .map(|l| Part {
                link: Some(l),
                local: Isometry3::translation(0.0, 0.0, 0.3),
                solid: Solid::capsule(0.05, 0.3).unwrap(),
            })
            .collect();
        parts.push(Part {
            link: None,
            local: Isometry3::translation(0.0, 0.0, 0.5),
            solid: Solid::ball(0.2).unwrap(),
        });
        Arm::new(chain, parts).unwrap()
    }

    fn point(x: f64, y: f64, z: f64, speed: f64) -> Element {
        let p = Point3::new(x, y, z);
        Element {
            a: p,
            b: p,
            radius: 0.0,
            speed,
        }
    }

    fn params(reaction: f64, stopping: f64, margin: f64) -> Params {
        Params::new(reaction, stopping, margin, 0.0, 0.0).unwrap()
    }

    #[test]
    fn a_single_turning_link_is_scaled_by_the_hand_worked_formula() {
        // One pitch joint: the link stands up from (0, 0, 1) to (0, 0, 1.6) with caps of
        // 0.05 m. Turning only the yaw joint moves it at most 1 rad/s x 0.05 m (its radius
        // from the vertical axis); turning the pitch joint at 1 rad/s moves its tip at
        // 0.6 + 0.05 m/s. A point 0.95 m to the side of the tip is 0.9 m from the capsule.
        let m = Monitor::new(arm(1), params(0.3, 0.1, 0.1));
        let person = [point(0.95, 0.0, 1.6, 1.6)];
        let v = m
            .verdict(&[0.0, 0.0], &[0.0, 1.0], &[0.0; 2], &person)
            .unwrap();
        // S_h = 1.6 x 0.4, room = 1.15 - 0.64 - 0.1, K = 0.35; no joint after the pitch.
        let room: f64 = 0.9 - 0.64 - 0.1;
        let want = room / (0.65 * 0.35);
        assert!((v.scale - want).abs() < 1e-9, "{} vs {want}", v.scale);
        assert!(!v.stop);
        assert!((v.separation - 0.9).abs() < 1e-9);
        assert!(
            (v.protective - 0.9).abs() < 1e-9,
            "S_p at the granted scale is the gap"
        );
        assert_eq!(v.pair, Some((0, 0)));
        // The yaw joint alone: the capsule turns in place, so the same person leaves the
        // full speed.
        let v = m
            .verdict(&[0.0, 0.0], &[1.0, 0.0], &[0.0; 2], &person)
            .unwrap();
        assert_eq!(v.scale, 1.0);
        assert!((v.protective - (0.74 + 0.05 * 0.35)).abs() < 1e-9);
    }

    #[test]
    fn a_person_inside_the_protective_distance_stops_only_a_moving_arm() {
        let m = Monitor::new(arm(2), params(0.3, 0.0, 0.05));
        // 0.3 m from the second link, well within 1.6 x 0.3 + 0.05.
        let person = [point(0.35, 0.0, 1.9, 1.6)];
        let v = m
            .verdict(&[0.0, 0.0, 0.0], &[0.0, 0.5, 0.0], &[0.0; 3], &person)
            .unwrap();
        assert!(v.stop && v.scale == 0.0);
        assert!((v.protective - 0.53).abs() < 1e-12);
        // Nothing commanded: nothing to stop (the arm is already at rest).
        let v = m.verdict(&[0.0; 3], &[0.0; 3], &[0.0; 3], &person).unwrap();
        assert!(!v.stop && v.scale == 1.0 && v.pair.is_none());
        // A person beside the pedestal, which no joint moves, with the links out of reach.
        let v = m
            .verdict(
                &[0.0; 3],
                &[1.0, 1.0, 1.0],
                &[0.0; 3],
                &[point(0.3, 0.0, 0.3, 1.6)],
            )
            .unwrap();
        assert!(!v.stop && v.scale > 0.0);
        // A person who stands still (speed 0): room for a slowed motion (0.25 m over
        // 2 rad/s x 1.25 m x 0.3 s).
        let v = m
            .verdict(
                &[0.0; 3],
                &[0.0, 2.0, 0.0],
                &[0.0; 3],
                &[point(0.35, 0.0, 1.9, 0.0)],
            )
            .unwrap();
        assert!(!v.stop && (v.scale - 0.25 / 0.75).abs() < 1e-9);
    }

    /// The capsules of `m` at angles `q`, and the gap from each to `el` moved by `shift`.
    fn gaps(m: &Monitor, q: &[f64], el: &Element, shift: &Vector3<f64>) -> Vec<f64> {
        let (a, b) = (el.a + shift, el.b + shift);
        m.capsules(q)
            .unwrap()
            .iter()
            .map(|(ca, cb, r)| segment_segment_sq(ca, cb, &a, &b).sqrt() - r - el.radius)
            .collect()
    }

    #[test]
    fn no_scaled_command_lets_a_person_closer_than_the_margins() {
        // The property ISO/TS 15066 asks of S_p: run the scaled command for T_r, brake
        // linearly to rest over T_s, with the arm's current motion braking linearly over
        // T_s on top, and let every person element walk at its speed straight at the
        // nearest point of each moving solid all the while; no moving solid ever comes
        // closer to it than C + Z_d + Z_r.
        let mut rng = Lcg(7);
        let m0 = Monitor::new(arm(3), params(0.3, 0.1, 0.1));
        let mut checked = 0;
        for case in 0..300 {
            let p = Params::new(
                rng.range(0.05, 0.4),
                rng.range(0.0, 0.2),
                rng.range(0.0, 0.15),
                rng.range(0.0, 0.05),
                rng.range(0.0, 0.05),
            )
            .unwrap();
            let m = Monitor::new(m0.arm.clone(), p);
            let q: Vec<f64> = (0..4).map(|_| rng.range(-2.0, 2.0)).collect();
            let qdot: Vec<f64> = (0..4).map(|_| rng.range(-3.0, 3.0)).collect();
            let current: Vec<f64> = (0..4)
                .map(|_| {
                    if case % 2 == 0 {
                        0.0
                    } else {
                        rng.range(-3.0, 3.0)
                    }
                })
                .collect();
            let n = 1 + case % 4;
            let elements: Vec<Element> = (0..n)
                .map(|_| {
                    let a = Point3::new(
                        rng.range(-2.5, 2.5),
                        rng.range(-2.5, 2.5),
                        rng.range(0.0, 2.5),
                    );
                    let capsule = rng.unit() < 0.5;
                    let b = if capsule {
                        a + Vector3::new(
                            rng.range(-0.3, 0.3),
                            rng.range(-0.3, 0.3),
                            rng.range(-0.5, 0.5),
                        )
                    } else {
                        a
                    };
                    Element {
                        a,
                        b,
                        radius: if capsule { rng.range(0.02, 0.15) } else { 0.0 },
                        speed: rng.range(0.0, 2.0),
                    }
                })
                .collect();
            let v = m.verdict(&q, &qdot, &current, &elements).unwrap();
            if v.stop {
                assert_eq!(v.scale, 0.0);
                continue;
            }
            checked += 1;
            let steps = 400;
            let (tr, ts) = (p.reaction_time, p.stopping_time);
            let h = p.horizon();
            let dt = h / steps as f64;
            let mut shifts = vec![Vector3::zeros(); n];
            let moved = |q: &[f64], t: f64| -> Vec<f64> {
                // The angle travelled by t under the command's profile g, and under the
                // current motion's brake.
                let g = if t <= tr {
                    t
                } else {
                    let u = t - tr;
                    tr + u - u * u / (2.0 * ts)
                };
                let braked = if ts == 0.0 {
                    0.0
                } else {
                    let u = t.min(ts);
                    u - u * u / (2.0 * ts)
                };
                q.iter()
                    .zip(&qdot)
                    .zip(&current)
                    .map(|((a, w), c)| a + v.scale * w * g + c * braked)
                    .collect()
            };
            for step in 0..=steps {
                let t = step as f64 * dt;
                let qt = moved(&q, t);
                let caps = m.capsules(&qt).unwrap();
                for (el, shift) in elements.iter().zip(shifts.iter_mut()) {
                    let g = gaps(&m, &qt, el, shift);
                    // The moving solids: the links (the pedestal is last).
                    for gap in &g[..g.len() - 1] {
                        assert!(
                            *gap >= p.margin() - 1e-9,
                            "case {case}: gap {gap} < margin {} at t {t} (scale {})",
                            p.margin(),
                            v.scale
                        );
                    }
                    // Walk towards the nearest point of the nearest link.
                    let (ea, eb) = (el.a + *shift, el.b + *shift);
                    let mid = Point3::from((ea.coords + eb.coords) / 2.0);
                    let target = caps[..caps.len() - 1]
                        .iter()
                        .map(|(ca, cb, _)| {
                            let d = cb - ca;
                            let len = d.norm_squared();
                            let s = if len > 0.0 {
                                ((mid - ca).dot(&d) / len).clamp(0.0, 1.0)
                            } else {
                                0.0
                            };
                            ca + d * s
                        })
                        .min_by(|x, y| (x - mid).norm().total_cmp(&(y - mid).norm()))
                        .unwrap();
                    let dir = target - mid;
                    if dir.norm() > 1e-12 {
                        *shift += dir.normalize() * el.speed * dt;
                    }
                }
            }
        }
        assert!(checked > 100, "only {checked} cases ran the motion");
    }

    #[test]
    fn the_holding_capsule_holds_every_vertex_of_boxes_and_hulls() {
        let mut rng = Lcg(3);
        for case in 0..200 {
            let solid = if case % 2 == 0 {
                Solid::cuboid(
                    [
                        rng.range(0.02, 0.5),
                        rng.range(0.02, 0.5),
                        rng.range(0.02, 0.5),
                    ],
                    0.01,
                )
                .unwrap()
            } else {
                let pts: Vec<[f64; 3]> = (0..12)
                    .map(|_| {
                        [
                            rng.range(-0.3, 0.3),
                            rng.range(-0.1, 0.1),
                            rng.range(-0.6, 0.6),
                        ]
                    })
                    .collect();
                Solid::convex(&pts, 0.001).unwrap()
            };
            let (a, b, r) = solid.enclosing_capsule();
            // Every point of the solid is within its margin of the core's vertices' hull;
            // check the core's extreme points along many directions.
            for _ in 0..200 {
                let d = Vector3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                );
                if d.norm() < 1e-6 {
                    continue;
                }
                let d = d.normalize();
                let x = Point3::origin() + support_point(&solid, &d);
                let gap = point_segment_sq(&x, &a, &b).sqrt() - r;
                assert!(
                    gap <= 1e-9,
                    "case {case}: a point {gap} outside the capsule"
                );
            }
        }
        // A cylinder's prism keeps its length: no cap reaches past the ends.
        let rim: Vec<[f64; 3]> = (0..16)
            .flat_map(|i| {
                let t = i as f64 * std::f64::consts::PI / 8.0;
                [
                    [0.08 * t.cos(), 0.08 * t.sin(), -0.4],
                    [0.08 * t.cos(), 0.08 * t.sin(), 0.4],
                ]
            })
            .collect();
        let (a, b, r) = Solid::convex(&rim, 0.0).unwrap().enclosing_capsule();
        assert!((r - 0.08).abs() < 1e-12);
        assert!((b.z - a.z - 0.8).abs() < 1e-12);
    }

    /// The point of `solid` (core grown by its margin) farthest along unit `d`.
    fn support_point(solid: &Solid, d: &Vector3<f64>) -> Vector3<f64> {
        match solid {
            Solid::Cuboid { half, margin } => {
                Vector3::new(
                    half[0] * d.x.signum(),
                    half[1] * d.y.signum(),
                    half[2] * d.z.signum(),
                ) + d * *margin
            }
            Solid::Convex { hull, margin, .. } => hull.support(d).coords + d * *margin,
            _ => unreachable!(),
        }
    }

    #[test]
    fn a_body_is_placed_capsule_by_capsule_at_each_pose() {
        let body = [
            0.0, 0.0, 0.1, 0.0, 0.0, 0.9, 0.2, 0.1, 0.0, 1.0, 0.1, 0.0, 1.0, 0.05,
        ];
        let turn = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5);
        let poses = [
            Isometry3::translation(1.0, 2.0, 0.0),
            Isometry3::from_parts(nalgebra::Translation3::new(-1.0, 0.0, 0.0), turn),
        ];
        let placed = Element::placed(&body, &poses, &[0.5, 1.6]).unwrap();
        assert_eq!(placed.len(), 4);
        for (k, e) in placed.iter().enumerate() {
            let (pose, r) = (&poses[k / 2], &body[7 * (k % 2)..7 * (k % 2) + 7]);
            assert!((e.a - pose * Point3::new(r[0], r[1], r[2])).norm() < 1e-15);
            assert!((e.b - pose * Point3::new(r[3], r[4], r[5])).norm() < 1e-15);
            assert_eq!((e.radius, e.speed), (r[6], [0.5, 1.6][k / 2]));
        }
        let err = |body: &[f64], speeds: &[f64]| {
            Element::placed(body, &poses, speeds)
                .unwrap_err()
                .to_string()
        };
        assert!(err(&[], &[0.0, 0.0]).contains("body"));
        assert!(err(&body[..6], &[0.0, 0.0]).contains("body"));
        assert!(err(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1], &[0.0, 0.0]).contains("radii"));
        assert!(err(&body, &[0.0]).contains("speeds"));
        assert!(err(&body, &[0.0, -1.0]).contains("speeds"));
    }

    #[test]
    fn bad_arguments_are_named() {
        let m = Monitor::new(arm(1), params(0.3, 0.1, 0.1));
        let err = m
            .verdict(&[0.0], &[0.0, 0.0], &[0.0; 2], &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("q") && err.contains("(2,)"), "{err}");
        let err = m
            .verdict(&[0.0, 0.0], &[0.0, f64::NAN], &[0.0; 2], &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("qdot"), "{err}");
        assert!(Params::new(0.0, 0.1, 0.1, 0.0, 0.0)
            .unwrap_err()
            .to_string()
            .contains("reaction_time"));
        assert!(Params::new(0.3, -1.0, 0.1, 0.0, 0.0)
            .unwrap_err()
            .to_string()
            .contains("stopping_time"));
        let err = Element::rows(&[0.0; 7], &[]).unwrap_err().to_string();
        assert!(err.contains("speeds"), "{err}");
        let err = Element::rows(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1], &[1.0])
            .unwrap_err()
            .to_string();
        assert!(err.contains("people") && err.contains("radii"), "{err}");
        let err = Element::rows(&[0.0; 7], &[-1.0]).unwrap_err().to_string();
        assert!(err.contains("speeds"), "{err}");
    }
}
