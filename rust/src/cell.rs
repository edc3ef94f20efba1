//! The cell stepped without a physics engine: both arms follow their commanded joint
//! velocities exactly, the people follow their walks, and every contact is found.
//!
//! Over a control period each joint angle is the exact integral of its commanded velocity,
//! held at the joint's limits. Contacts are found by conservative advancement: at a time
//! of evaluation the gap from each arm to each kind of obstacle (the table, the other
//! fixtures, the other arm, the people) is measured, and no gap can close faster than the
//! bound on the speeds involved (for an arm, the sum over its joints of the joint speed
//! times the farthest reach of any solid that joint moves, whatever the pose; for a
//! person, the walking speed), so the next evaluation waits until a gap could have closed
//! to [`STOP_GAP`] / 2. No contact is skipped, however fast or thin anything is, and an arm
//! whose own motion would close a gap below [`STOP_GAP`] stops there for the rest of the
//! period, as a real controller's protective stop would. Contacts are counted on the
//! physics mode's grid of steps (`ticks` per period): at each tick, per kind, whether some
//! gap is within [`STOP_GAP`].

use crate::collide::{gap, point_box_distance, world_box, Solid};
use crate::error::{GeometryError, Result};
use crate::kinematics::Chain;
use crate::walk::Walk;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Gap, metres, at which an arm's own motion stops it, and within which two solids count
/// as in contact.
pub const STOP_GAP: f64 = 1e-3;

/// The kinds of obstacle an arm can touch, in the order of [`Contacts`] and of the gaps.
pub const KINDS: [&str; 4] = ["arm_table", "arm_fixture", "arm_arm", "arm_person"];
const TABLE: usize = 0;
const FIXTURE: usize = 1;
const ARM: usize = 2;
const PERSON: usize = 3;

/// A solid fixed to the world.
#[derive(Debug, Clone)]
pub struct Fixture {
    /// Whether it is the table (contacts with it are `arm_table`); the others are the
    /// floor, the stands and the boxes (`arm_fixture`).
    pub table: bool,
    pub pose: Isometry3<f64>,
    pub solid: Solid,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Fixture {
    pub fn new(table: bool, pose: Isometry3<f64>, solid: Solid) -> Self {
        let (lo, hi) = world_box(&solid, &pose);
        Self {
            table,
            pose,
            solid,
            lo,
            hi,
        }
    }
}

/// A solid of an arm: on a link, or on the base when `link` is None.
#[derive(Debug, Clone)]
pub struct Part {
    pub link: Option<usize>,
    /// The solid's frame in its link's (or the base's) frame.
    pub local: Isometry3<f64>,
    pub solid: Solid,
}

/// An arm: its chain and its solids.
#[derive(Debug, Clone)]
pub struct Arm {
    pub chain: Chain,
    pub parts: Vec<Part>,
    /// Per joint angle, the farthest any solid it moves reaches from its axis, in any pose.
    reach: Vec<f64>,
}

impl Arm {
    pub fn new(chain: Chain, parts: Vec<Part>) -> Result<Self> {
        for (i, p) in parts.iter().enumerate() {
            if let Some(l) = p.link {
                if l >= chain.links() {
                    return Err(GeometryError::range(
                        "part_links",
                        format!(
                            "must name links below {}, got {l} for part {i}",
                            chain.links()
                        ),
                    ));
                }
            }
        }
        let joints = chain.joints();
        let reach = (0..chain.dof())
            .map(|i| {
                let j = chain.actuated(i);
                parts
                    .iter()
                    .filter_map(|p| {
                        let l = p.link?;
                        if !chain.moves_with(l, j) {
                            return None;
                        }
                        // From the joint's origin along the chain to the solid's centre.
                        let mut length = p.local.translation.vector.norm();
                        let mut at = l;
                        while at != j {
                            length += joints[at].origin.translation.vector.norm();
                            at = joints[at].parent?;
                        }
                        Some(length + p.solid.bounding_radius())
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        Ok(Self {
            chain,
            parts,
            reach,
        })
    }

    /// Each solid's world pose at link frames `frames`.
    fn place(&self, frames: &[Isometry3<f64>], out: &mut Vec<Isometry3<f64>>) {
        out.clear();
        out.extend(self.parts.iter().map(|p| match p.link {
            Some(l) => frames[l] * p.local,
            None => self.chain.base * p.local,
        }));
    }

    /// A bound on the speed of any point of the arm at joint velocities `qdot`.
    fn speed(&self, qdot: &[f64]) -> f64 {
        qdot.iter().zip(&self.reach).map(|(v, r)| v.abs() * r).sum()
    }
}

/// The cell: two arms, the fixtures, and the solids of a person's body in the person's
/// frame (origin on the floor, x forward).
#[derive(Debug, Clone)]
pub struct Cell {
    pub arms: [Arm; 2],
    pub fixtures: Vec<Fixture>,
    pub body: Vec<(Isometry3<f64>, Solid)>,
}

/// What changes: the joint angles, the clock, and each person's walk (None: no one).
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    pub q: [Vec<f64>; 2],
    /// World time, seconds.
    pub t: f64,
    pub walks: Vec<Option<Walk>>,
}

/// What happened to one arm over a period.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArmReport {
    /// Ticks in contact, per kind of obstacle ([`KINDS`]).
    pub contacts: [u32; 4],
    /// When the arm's protective stop engaged (seconds into the period) and the kind of
    /// obstacle that stopped it.
    pub stopped: Option<(f64, usize)>,
}

/// Gaps (metres) from each arm to each kind of obstacle ([`KINDS`]); infinite when there
/// is none.
pub type Gaps = [[f64; 4]; 2];

/// Every pose of a moment: arm solids in the world, people's solids in the world.
#[derive(Default)]
struct Scene {
    frames: [Vec<Isometry3<f64>>; 2],
    parts: [Vec<Isometry3<f64>>; 2],
    people: Vec<Isometry3<f64>>,
}

impl Cell {
    /// Fails unless `state` fits the cell: angles within limits, one walk slot per person.
    pub fn check(&self, state: &State) -> Result<()> {
        for (a, arm) in self.arms.iter().enumerate() {
            arm.chain
                .check_angles(if a == 0 { "q[0]" } else { "q[1]" }, &state.q[a])?;
        }
        if !state.t.is_finite() {
            return Err(GeometryError::range(
                "t",
                format!("must be finite, got {}", state.t),
            ));
        }
        Ok(())
    }

    /// The world frame of every link of arm `a` at angles `q`.
    pub fn link_frames(&self, a: usize, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut out = Vec::new();
        self.arms[a].chain.link_frames(q, &mut out);
        out
    }

    /// Each present person's pose (translation on the floor, turned by the heading) at
    /// world time `t`.
    fn people_at(&self, walks: &[Option<Walk>], t: f64, out: &mut Vec<Isometry3<f64>>) {
        out.clear();
        for w in walks.iter().flatten() {
            let p = w.at(t);
            if p.present {
                let pose = Isometry3::from_parts(
                    Translation3::new(p.xy[0], p.xy[1], 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.heading),
                );
                out.extend(self.body.iter().map(|(local, _)| pose * local));
            }
        }
    }

    fn place_arms(&self, q: [&[f64]; 2], s: &mut Scene) {
        let places = s.frames.iter_mut().zip(s.parts.iter_mut());
        for ((arm, q), (frames, parts)) in self.arms.iter().zip(q).zip(places) {
            arm.chain.link_frames(q, frames);
            arm.place(frames, parts);
        }
    }

    fn scene(&self, q: [&[f64]; 2], walks: &[Option<Walk>], t: f64, s: &mut Scene) {
        self.place_arms(q, s);
        self.people_at(walks, t, &mut s.people);
    }

    /// The gaps of arm `a` in scene `s`: exact for every pair whose bounding volumes do
    /// not already put it beyond the smallest gap found.
    fn arm_gaps(&self, a: usize, s: &Scene) -> [f64; 4] {
        let arm = &self.arms[a];
        let mut best = [f64::INFINITY; 4];
        let other = 1 - a;
        let n_body = self.body.len().max(1);
        for (part, pose) in arm.parts.iter().zip(&s.parts[a]) {
            let c = pose.translation.vector;
            let r = part.solid.bounding_radius();
            // The base sits on its stand: only the moving solids meet the fixtures.
            if part.link.is_some() {
                for f in &self.fixtures {
                    let k = if f.table { TABLE } else { FIXTURE };
                    if point_box_distance(&c, &f.lo, &f.hi) - r < best[k] {
                        best[k] = best[k].min(gap(&part.solid, pose, &f.solid, &f.pose));
                    }
                }
            }
            for (q, qpose) in self.arms[other].parts.iter().zip(&s.parts[other]) {
                let lb = (c - qpose.translation.vector).norm() - r - q.solid.bounding_radius();
                if lb < best[ARM] {
                    best[ARM] = best[ARM].min(gap(&part.solid, pose, &q.solid, qpose));
                }
            }
            for (i, ppose) in s.people.iter().enumerate() {
                let solid = &self.body[i % n_body].1;
                let lb = (c - ppose.translation.vector).norm() - r - solid.bounding_radius();
                if lb < best[PERSON] {
                    best[PERSON] = best[PERSON].min(gap(&part.solid, pose, solid, ppose));
                }
            }
        }
        best
    }

    /// The gaps of both arms to each kind of obstacle in `state` (for the
    /// observation-independent safety figures and the parity tests).
    pub fn gaps(&self, state: &State) -> Result<Gaps> {
        self.check(state)?;
        let mut s = Scene::default();
        self.scene([&state.q[0], &state.q[1]], &state.walks, state.t, &mut s);
        Ok([self.arm_gaps(0, &s), self.arm_gaps(1, &s)])
    }

    /// Moves `state` on by `duration` seconds with arm `a` commanded at joint velocities
    /// `qdot[a]` (rad/s), counting contacts on a grid of `ticks` steps (see the module
    /// docstring).
    pub fn advance(
        &self,
        state: &mut State,
        qdot: [&[f64]; 2],
        duration: f64,
        ticks: usize,
    ) -> Result<[ArmReport; 2]> {
        self.check(state)?;
        for (a, v) in qdot.iter().enumerate() {
            let dof = self.arms[a].chain.dof();
            if v.len() != dof {
                return Err(GeometryError::shape(
                    "qdot",
                    format!("(2, {dof})"),
                    &[2, v.len()],
                ));
            }
            crate::error::check_finite("qdot", v)?;
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(GeometryError::range(
                "duration",
                format!("must be finite and > 0, got {duration}"),
            ));
        }
        if ticks == 0 {
            return Err(GeometryError::range("ticks", "must be >= 1, got 0"));
        }
        Ok(Stepper::new(self, state, qdot).run(duration, ticks))
    }
}

/// One period's motion of one arm: the angles as a function of time, until it stops.
struct Motion {
    q0: Vec<f64>,
    qdot: Vec<f64>,
    /// Time at which each angle reaches the limit it heads for (infinite if never).
    hits: Vec<f64>,
    stopped: Option<f64>,
}

impl Motion {
    fn new(chain: &Chain, q0: &[f64], qdot: &[f64]) -> Self {
        let hits = q0
            .iter()
            .zip(qdot)
            .enumerate()
            .map(|(i, (&q, &v))| {
                if v > 0.0 {
                    ((chain.upper()[i] - q) / v).max(0.0)
                } else if v < 0.0 {
                    ((chain.lower()[i] - q) / v).max(0.0)
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        Self {
            q0: q0.to_vec(),
            qdot: qdot.to_vec(),
            hits,
            stopped: None,
        }
    }

    fn angles(&self, chain: &Chain, t: f64, out: &mut Vec<f64>) {
        let t = self.stopped.map_or(t, |s| s.min(t));
        out.clear();
        out.extend(
            self.q0
                .iter()
                .zip(&self.qdot)
                .enumerate()
                .map(|(i, (q, v))| (q + v * t).clamp(chain.lower()[i], chain.upper()[i])),
        );
    }

    /// The joint velocities in effect at time `t`: zero once stopped or at a limit.
    fn velocities(&self, t: f64, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = if self.stopped.is_some() || t >= self.hits[i] {
                0.0
            } else {
                self.qdot[i]
            };
        }
    }
}

struct Stepper<'a> {
    cell: &'a Cell,
    state: &'a mut State,
    motion: [Motion; 2],
    reports: [ArmReport; 2],
    scene: Scene,
    q: [Vec<f64>; 2],
    /// Gaps and the rates at which they may close, at the last evaluation.
    gaps: Gaps,
    rates: Gaps,
    at: f64,
}

impl<'a> Stepper<'a> {
    fn new(cell: &'a Cell, state: &'a mut State, qdot: [&[f64]; 2]) -> Self {
        let motion = [0, 1].map(|a| Motion::new(&cell.arms[a].chain, &state.q[a], qdot[a]));
        Self {
            cell,
            state,
            motion,
            reports: Default::default(),
            scene: Scene::default(),
            q: [Vec::new(), Vec::new()],
            gaps: [[f64::INFINITY; 4]; 2],
            rates: [[0.0; 4]; 2],
            at: 0.0,
        }
    }

    fn person_speed(&self, t: f64, until: f64) -> f64 {
        let t0 = self.state.t + t;
        let t1 = self.state.t + until;
        self.state
            .walks
            .iter()
            .flatten()
            .filter(|w| {
                let (appear, leave) = w.presence();
                appear <= t1 && leave >= t0
            })
            .map(|w| w.speed)
            .fold(0.0, f64::max)
    }

    /// The next time after `t` (seconds into the period) at which someone appears.
    fn next_appearance(&self, t: f64) -> f64 {
        let now = self.state.t + t;
        self.state
            .walks
            .iter()
            .flatten()
            .map(|w| w.presence().0)
            .filter(|&appear| appear > now)
            .fold(f64::INFINITY, f64::min)
            - self.state.t
    }

    fn arm_speeds(&self, t: f64) -> [f64; 2] {
        [0, 1].map(|a| {
            let mut v = vec![0.0; self.motion[a].qdot.len()];
            self.motion[a].velocities(t, &mut v);
            self.cell.arms[a].speed(&v)
        })
    }

    /// Measures every gap at time `t` and the rates at which they may close from then on
    /// (speeds bounded up to `until`).
    fn evaluate(&mut self, t: f64, until: f64) {
        let cell = self.cell;
        for a in 0..2 {
            let mut q = std::mem::take(&mut self.q[a]);
            self.motion[a].angles(&cell.arms[a].chain, t, &mut q);
            self.q[a] = q;
        }
        cell.scene(
            [&self.q[0], &self.q[1]],
            &self.state.walks,
            self.state.t + t,
            &mut self.scene,
        );
        for a in 0..2 {
            self.gaps[a] = cell.arm_gaps(a, &self.scene);
        }
        self.at = t;
        self.update_rates(t, until);
    }

    fn update_rates(&mut self, t: f64, until: f64) {
        let v = self.arm_speeds(t);
        let vp = self.person_speed(t, until);
        for a in 0..2 {
            self.rates[a] = [v[a], v[a], v[a] + v[1 - a], v[a] + vp];
        }
    }

    /// Whether arm `a`'s own motion from time `t` closes its gap of kind `k`.
    fn closing(&mut self, a: usize, k: usize, t: f64, speed: f64) -> bool {
        let cell = self.cell;
        let dt = STOP_GAP / (2.0 * speed);
        let mut q = Vec::new();
        self.motion[a].angles(&cell.arms[a].chain, t + dt, &mut q);
        let mut probe = Scene {
            people: self.scene.people.clone(),
            ..Scene::default()
        };
        let qs: [&[f64]; 2] = if a == 0 {
            [&q, &self.q[1]]
        } else {
            [&self.q[0], &q]
        };
        cell.place_arms(qs, &mut probe);
        cell.arm_gaps(a, &probe)[k] < self.gaps[a][k]
    }

    /// Stops every moving arm whose own motion closes a gap within [`STOP_GAP`].
    fn protect(&mut self, t: f64, until: f64) {
        let speeds = self.arm_speeds(t);
        let mut changed = false;
        for (a, &speed) in speeds.iter().enumerate() {
            if self.motion[a].stopped.is_some() || speed == 0.0 {
                continue;
            }
            for k in 0..4 {
                if self.gaps[a][k] <= STOP_GAP && self.closing(a, k, t, speed) {
                    self.motion[a].stopped = Some(t);
                    self.reports[a].stopped = Some((t, k));
                    changed = true;
                    break;
                }
            }
        }
        if changed {
            self.update_rates(t, until);
        }
    }

    /// How long from the last evaluation until some gap could close to half the stop gap
    /// (a separating gap already below that is given a quarter of it).
    fn horizon(&self) -> f64 {
        let mut h = f64::INFINITY;
        for a in 0..2 {
            for k in 0..4 {
                let (g, v) = (self.gaps[a][k], self.rates[a][k]);
                if v > 0.0 && g.is_finite() {
                    h = h.min(((g - STOP_GAP / 2.0) / v).max(STOP_GAP / (4.0 * v)));
                }
            }
        }
        h
    }

    fn run(mut self, duration: f64, ticks: usize) -> [ArmReport; 2] {
        let dt = duration / ticks as f64;
        self.evaluate(0.0, duration);
        self.protect(0.0, duration);
        for tick in 1..=ticks {
            let tk = if tick == ticks {
                duration
            } else {
                tick as f64 * dt
            };
            loop {
                let next = (self.at + self.horizon()).min(self.next_appearance(self.at));
                if next >= tk {
                    break;
                }
                self.evaluate(next, duration);
                self.protect(next, duration);
            }
            let maybe = (0..2).any(|a| {
                (0..4).any(|k| {
                    self.rates[a][k] > 0.0
                        && self.gaps[a][k] - self.rates[a][k] * (tk - self.at) <= STOP_GAP
                })
            });
            if maybe || self.next_appearance(self.at) <= tk {
                self.evaluate(tk, duration);
                self.protect(tk, duration);
            }
            for a in 0..2 {
                for k in 0..4 {
                    // Measured at this tick, or unchanged since the last evaluation.
                    let touching =
                        self.gaps[a][k] <= STOP_GAP && (self.at == tk || self.rates[a][k] == 0.0);
                    if touching {
                        self.reports[a].contacts[k] += 1;
                    }
                }
            }
        }
        for a in 0..2 {
            let mut q = Vec::new();
            self.motion[a].angles(&self.cell.arms[a].chain, duration, &mut q);
            self.state.q[a] = q;
        }
        self.state.t += duration;
        self.reports
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{unit_axis, Joint};
    use crate::testing::Lcg;

    /// A two-joint arm at `x` on a pedestal: a yaw joint at height 1, then a pitch joint
    /// with a 1 m capsule link along its local z.
    fn arm(x: f64) -> Arm {
        let base = Isometry3::translation(x, 0.0, 1.0);
        let chain = Chain::new(
            base,
            vec![
                Joint {
                    parent: None,
                    origin: Isometry3::identity(),
                    axis: Some(unit_axis([0.0, 0.0, 1.0]).unwrap()),
                },
                Joint {
                    parent: Some(0),
                    origin: Isometry3::identity(),
                    axis: Some(unit_axis([0.0, 1.0, 0.0]).unwrap()),
                },
            ],
            vec![0, 1],
            vec![-3.5, -3.5],
            vec![3.5, 3.5],
        )
        .unwrap();
        let link = Part {
            link: Some(1),
            local: Isometry3::translation(0.0, 0.0, 0.55),
            solid: Solid::capsule(0.05, 0.45).unwrap(),
        };
        let pedestal = Part {
            link: None,
            local: Isometry3::identity(),
            solid: Solid::ball(0.05).unwrap(),
        };
        Arm::new(chain, vec![link, pedestal]).unwrap()
    }

    /// Arms at x = -1 and x = +3 (out of each other's reach), a 1 cm thin wall at x = 0
    /// whose top is at z = `wall_top`, the floor, and a one-capsule person.
    fn cell(wall_top: f64) -> Cell {
        let wall = Fixture::new(
            false,
            Isometry3::translation(0.0, 0.0, wall_top / 2.0),
            Solid::cuboid([0.005, 1.0, wall_top / 2.0], 0.0).unwrap(),
        );
        let table = Fixture::new(
            true,
            Isometry3::translation(-1.0, 1.2, 0.5),
            Solid::cuboid([0.5, 0.5, 0.5], 0.0).unwrap(),
        );
        Cell {
            arms: [arm(-1.0), arm(3.0)],
            fixtures: vec![wall, table],
            body: vec![(
                Isometry3::translation(0.0, 0.0, 0.9),
                Solid::capsule(0.2, 0.7).unwrap(),
            )],
        }
    }

    fn state(q0: [f64; 2], q1: [f64; 2]) -> State {
        State {
            q: [q0.to_vec(), q1.to_vec()],
            t: 0.0,
            walks: vec![None],
        }
    }

    #[test]
    fn free_motion_is_the_exact_integral_held_at_the_limits() {
        let c = cell(0.2);
        let mut rng = Lcg(2);
        for _ in 0..20 {
            let (a, b) = (rng.range(-0.5, 0.5), rng.range(-0.3, 0.3));
            let mut s = state([a, b], [0.0, 0.0]);
            // Pitching up and yawing: never near the wall.
            let v = [rng.range(-2.0, 2.0), -rng.range(0.0, 1.0)];
            let r = c.advance(&mut s, [&v, &[0.0, 0.0]], 0.3, 72).unwrap();
            assert_eq!(r[0], ArmReport::default());
            let want = [
                (a + v[0] * 0.3).clamp(-3.5, 3.5),
                (b + v[1] * 0.3).clamp(-3.5, 3.5),
            ];
            assert_eq!(s.q[0], want.to_vec());
            assert!((s.t - 0.3).abs() < 1e-15);
        }
        let mut s = state([3.4, 0.0], [0.0, 0.0]);
        c.advance(&mut s, [&[1.0, 0.0], &[0.0, 0.0]], 0.3, 72)
            .unwrap();
        assert_eq!(s.q[0], vec![3.5, 0.0]);
    }

    /// The earliest time in [0, duration] at which arm 0, moving at `v` from `q0`, comes
    /// within `gap` of a fixture, by fine sampling (None if it never does).
    fn first_touch(c: &Cell, q0: [f64; 2], v: [f64; 2], duration: f64, within: f64) -> Option<f64> {
        let n = 200_000;
        (0..=n).map(|i| duration * i as f64 / n as f64).find(|&t| {
            let q = [q0[0] + v[0] * t, q0[1] + v[1] * t];
            let g = c.gaps(&state(q, [0.0, 0.0])).unwrap()[0];
            g[FIXTURE].min(g[TABLE]) <= within
        })
    }

    #[test]
    fn a_fast_arm_stops_at_a_thin_wall_it_would_have_passed() {
        // Pitching forward (towards +x) at 10 rad/s: the link's tip moves at 10 m/s, 4 cm
        // per physics tick, four times the wall's thickness.
        let c = cell(1.2);
        let (q0, v) = ([0.0, -0.3], [0.0, 10.0]);
        let mut s = state(q0, [0.0, 0.0]);
        let r = c.advance(&mut s, [&v, &[0.0, 0.0]], 0.3, 72).unwrap();
        let (t, kind) = r[0].stopped.expect("the wall stops it");
        assert_eq!(kind, FIXTURE);
        let g = c.gaps(&s).unwrap()[0][FIXTURE];
        assert!(g > 0.0 && g <= STOP_GAP, "stopped {g} m from the wall");
        // It stopped once within the stop gap, before it came within half of it.
        let within = first_touch(&c, q0, v, 0.3, STOP_GAP).unwrap();
        let half = first_touch(&c, q0, v, 0.3, STOP_GAP / 2.0).unwrap();
        assert!(
            t >= within - 1e-6 && t <= half + 2e-6,
            "{t} vs {within} .. {half}"
        );
        assert!(r[0].contacts[FIXTURE] >= 1);
        // Commanded onwards, it stays; commanded back, it leaves.
        let r = c.advance(&mut s, [&v, &[0.0, 0.0]], 0.3, 72).unwrap();
        assert_eq!(r[0].stopped.map(|x| x.0), Some(0.0));
        assert_eq!(r[0].contacts[FIXTURE], 72);
        let r = c
            .advance(&mut s, [&[0.0, -2.0], &[0.0, 0.0]], 0.3, 72)
            .unwrap();
        assert!(r[0].stopped.is_none());
        assert!(c.gaps(&s).unwrap()[0][FIXTURE] > 0.3);
    }

    #[test]
    fn random_motions_never_pass_into_a_fixture() {
        let c = cell(1.0);
        let mut rng = Lcg(8);
        let mut stops = 0;
        for _ in 0..200 {
            let mut s = state([rng.range(-2.0, 2.0), rng.range(-1.0, 1.5)], [0.0, 0.0]);
            if c.gaps(&s).unwrap()[0].iter().any(|&g| g <= 0.0) {
                continue;
            }
            let v = [rng.range(-4.0, 4.0), rng.range(-8.0, 8.0)];
            let r = c.advance(&mut s, [&v, &[0.0, 0.0]], 0.3, 72).unwrap();
            let g = c.gaps(&s).unwrap()[0];
            assert!(g[FIXTURE] > 0.0 && g[TABLE] > 0.0, "{g:?} after {v:?}");
            stops += usize::from(r[0].stopped.is_some());
        }
        assert!(stops > 20, "only {stops} motions met something");
    }

    #[test]
    fn a_person_walking_into_a_resting_arm_is_counted_each_tick() {
        let c = cell(0.1);
        // The arm holds its link straight out along +x at z = 1 (pitch +pi/2); the person
        // walks along y through x = -0.3 at 1 m/s, from y = -3 on.
        let mut s = state([0.0, std::f64::consts::FRAC_PI_2], [0.0, 0.0]);
        s.walks = vec![Some(
            Walk::new([-0.3, -3.0], [-0.3, 3.0], 1.0, 0.0, 0.0, 0.0).unwrap(),
        )];
        let mut touched = 0;
        let mut first = None;
        for period in 0..20 {
            let r = c
                .advance(&mut s, [&[0.0, 0.0], &[0.0, 0.0]], 0.3, 72)
                .unwrap();
            assert!(r[0].stopped.is_none());
            touched += r[0].contacts[PERSON];
            if r[0].contacts[PERSON] > 0 && first.is_none() {
                first = Some(period);
            }
        }
        // The torso (radius 0.2) meets the link (radius 0.05) while |y| < 0.25: 0.5 s at
        // 1 m/s, 120 ticks at 240 Hz.
        assert!((118..=122).contains(&touched), "{touched}");
        assert_eq!(first, Some(9));
    }

    #[test]
    fn arms_stop_for_each_other_and_contacts_are_counted_once_per_tick() {
        // Two arms 1.8 m apart reach for each other along x.
        let mut c = cell(0.01);
        c.arms[1] = arm(0.8);
        let mut s = state([0.0, 0.0], [std::f64::consts::PI, 0.0]);
        let r = c
            .advance(&mut s, [&[0.0, 2.0], &[0.0, 2.0]], 0.6, 144)
            .unwrap();
        for rep in &r {
            assert_eq!(rep.stopped.map(|x| x.1), Some(ARM));
        }
        let g = c.gaps(&s).unwrap();
        assert!(g[0][ARM] > 0.0 && g[0][ARM] <= STOP_GAP, "{g:?}");
        assert!(r[0].contacts[ARM] > 0 && r[0].contacts[ARM] <= 144);
    }

    #[test]
    fn bad_steps_are_named() {
        let c = cell(0.1);
        let mut s = state([0.0, 0.0], [0.0, 0.0]);
        let e = c
            .advance(&mut s, [&[0.0], &[0.0, 0.0]], 0.3, 72)
            .unwrap_err();
        assert!(e.to_string().starts_with("qdot"), "{e}");
        let e = c
            .advance(&mut s, [&[f64::NAN, 0.0], &[0.0, 0.0]], 0.3, 72)
            .unwrap_err();
        assert!(e.to_string().starts_with("qdot"), "{e}");
        let e = c
            .advance(&mut s, [&[0.0; 2], &[0.0; 2]], 0.0, 72)
            .unwrap_err();
        assert!(e.to_string().starts_with("duration"), "{e}");
        let e = c
            .advance(&mut s, [&[0.0; 2], &[0.0; 2]], 0.3, 0)
            .unwrap_err();
        assert!(e.to_string().starts_with("ticks"), "{e}");
        s.q[1] = vec![0.0, 4.0];
        let e = c
            .advance(&mut s, [&[0.0; 2], &[0.0; 2]], 0.3, 1)
            .unwrap_err();
        assert!(e.to_string().starts_with("q[1]"), "{e}");
    }
}
