//! The cell stepped without a physics engine: both arms follow their commanded joint
//! velocities exactly, the people follow their walks, and every contact is found.
//!
//! Over a control period each joint angle is the exact integral of its commanded velocity,
//! held at the joint's limits. Contacts are found by conservative advancement: at a time
//! of evaluation the gap from each arm to each kind of obstacle (the table, the other
//! fixtures, the other arm, the people) is measured, and no gap can close faster than the
//! bound on the speeds involved (for an arm, the sum over its joints of the joint speed
//! times how far the solid reaches from that joint's axis; for a person, the walking
//! speed), so the next evaluation waits until a gap could have closed to [`STOP_GAP`] / 2.
//! A solid's reach from an axis is measured at each evaluation, and grows by no more
//! than the joints after that one move the solid in the meantime (their speeds times the
//! solid's farthest reach from them in any pose), so the bound on how far a gap closes
//! in `h` seconds is `a h + b h^2 / 2`. No contact is skipped, however fast or thin anything is, and an arm
//! whose own motion would close a gap below [`STOP_GAP`] stops there for the rest of the
//! period, as a real controller's protective stop would. The speed bounds are kept per
//! solid (the shoulder's solid moves with the pan joint alone, at a fraction of the
//! tool's speed), so a solid that sits near a fixture but barely moves costs few
//! evaluations; a pair is measured exactly only where its bounding volumes cannot
//! already rule out a contact before the period ends; and each solid's gap to each kind
//! is measured again only when it could have closed to half the stop gap (or is past
//! half way there when something else is measured), the gap it held and its bound
//! standing for it in between (0.55M instructions a period of one arm's random
//! full-speed motion, against 0.85M measuring every gap at every evaluation). Contacts
//! are counted on the physics mode's grid of steps (`ticks` per period): at each tick,
//! per kind, whether some gap is within [`STOP_GAP`].

use crate::collide::{box_lower_bound, gap, point_box_distance, world_box, Solid};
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

/// A capsule: segment ends and radius.
pub type Capsule = (nalgebra::Point3<f64>, nalgebra::Point3<f64>, f64);

/// An arm: its chain and its solids.
#[derive(Debug, Clone)]
pub struct Arm {
    pub chain: Chain,
    pub parts: Vec<Part>,
    /// Per solid, the capsule that holds it in its link's (or the base's) frame.
    capsules: Vec<Capsule>,
    /// Per joint angle and solid, how far the solid reaches from the joint's axis in any
    /// pose (0 for a solid the joint does not move).
    reach: Vec<Vec<f64>>,
    /// Per pair of joint angles (i, k), whether angle k's joint hangs from angle i's.
    after: Vec<Vec<bool>>,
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
                    .map(|p| {
                        let Some(l) = p.link.filter(|&l| chain.moves_with(l, j)) else {
                            return 0.0;
                        };
                        // From the joint's origin along the chain to the solid's centre.
                        let mut length = p.local.translation.vector.norm();
                        let mut at = l;
                        while at != j {
                            length += joints[at].origin.translation.vector.norm();
                            match joints[at].parent {
                                Some(up) => at = up,
                                None => break,
                            }
                        }
                        length + p.solid.bounding_radius()
                    })
                    .collect()
            })
            .collect();
        let dof = chain.dof();
        let after = (0..dof)
            .map(|i| {
                (0..dof)
                    .map(|k| k != i && chain.moves_with(chain.actuated(k), chain.actuated(i)))
                    .collect()
            })
            .collect();
        let capsules = parts
            .iter()
            .map(|p| {
                let (a, b, r) = p.solid.enclosing_capsule();
                (p.local * a, p.local * b, r)
            })
            .collect();
        Ok(Self {
            chain,
            parts,
            capsules,
            reach,
            after,
        })
    }

    /// Every link's frame in the world at joint angles `q` (checked by the caller).
    pub fn frames(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut frames = Vec::new();
        self.chain.link_frames(q, &mut frames);
        frames
    }

    /// Each solid's holding capsule in the world, the links at `frames`.
    pub fn world_capsules(&self, frames: &[Isometry3<f64>]) -> Vec<Capsule> {
        self.parts
            .iter()
            .zip(&self.capsules)
            .map(|(p, &(a, b, r))| {
                let frame = p.link.map_or(self.chain.base, |l| frames[l]);
                (frame * a, frame * b, r)
            })
            .collect()
    }

    /// How far solid `part` reaches from angle `i`'s axis in any pose (0 where the joint
    /// does not move it).
    pub fn reach(&self, i: usize, part: usize) -> f64 {
        self.reach[i][part]
    }

    /// Each solid's world pose at link frames `frames`.
    pub(crate) fn place(&self, frames: &[Isometry3<f64>], out: &mut Vec<Isometry3<f64>>) {
        out.clear();
        out.extend(self.parts.iter().map(|p| match p.link {
            Some(l) => frames[l] * p.local,
            None => self.chain.base * p.local,
        }));
    }

    /// Per solid, the bound on how far any of its points moves in `h` seconds from the
    /// pose of link frames `frames` (and solid poses `poses`) at joint velocities `qdot`:
    /// `a h + b h^2 / 2` (see the module docstring).
    fn rates(
        &self,
        frames: &[Isometry3<f64>],
        poses: &[Isometry3<f64>],
        qdot: &[f64],
        drift: &[f64],
        out: &mut Vec<Rate>,
    ) {
        out.clear();
        out.resize(self.parts.len(), Rate::ZERO);
        if qdot.iter().all(|&v| v == 0.0) {
            return;
        }
        let joints = self.chain.joints();
        for (i, v) in qdot.iter().enumerate() {
            if *v == 0.0 {
                continue;
            }
            let j = self.chain.actuated(i);
            let origin = frames[j].translation.vector;
            let axis = frames[j].rotation * joints[j].axis.map_or(Vector3::z(), |a| a.into_inner());
            for (p, (part, pose)) in self.parts.iter().zip(poses).enumerate() {
                if self.reach[i][p] == 0.0 {
                    continue;
                }
                let d = pose.translation.vector - origin;
                let across = (d - axis * d.dot(&axis)).norm() + part.solid.bounding_radius();
                out[p].a += v.abs() * across.min(self.reach[i][p]);
            }
        }
        for (o, b) in out.iter_mut().zip(drift) {
            o.b = *b;
        }
    }

    /// Per solid, how fast the joints at velocities `qdot` can change its reach from the
    /// axes before them: the `b` of [`Arm::rates`] (pose-free, so worked out once a
    /// period).
    pub(crate) fn drift(&self, qdot: &[f64]) -> Vec<f64> {
        self.cross_drift(qdot, qdot)
    }

    /// Per solid, the sum over joints `i` of `|u_i|` times how fast the joints after `i`,
    /// at velocities `w`, change the solid's reach from axis `i`: [`Arm::drift`] of two
    /// motions at once, `drift(u + w) <= drift(u) + cross(u, w) + cross(w, u) + drift(w)`.
    pub(crate) fn cross_drift(&self, u: &[f64], w: &[f64]) -> Vec<f64> {
        (0..self.parts.len())
            .map(|p| {
                u.iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let after: f64 = w
                            .iter()
                            .enumerate()
                            .filter(|&(k, _)| self.after[i][k])
                            .map(|(k, w)| w.abs() * self.reach[k][p])
                            .sum();
                        v.abs() * after
                    })
                    .sum()
            })
            .collect()
    }
}

/// The cell: two arms, the fixtures, and the solids of a person's body in the person's
/// frame (origin on the floor, x forward).
#[derive(Debug, Clone)]
pub struct Cell {
    pub arms: [Arm; 2],
    pub fixtures: Vec<Fixture>,
    pub body: Vec<(Isometry3<f64>, Solid)>,
    /// Runs of consecutive fixtures whose boxes touch (a table and its legs, a box's walls)
    /// with the box holding each run: a far run is one pair.
    groups: Vec<(std::ops::Range<usize>, [f64; 3], [f64; 3])>,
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

/// A bound on how far a gap closes in `h` seconds: `a h + b h^2 / 2`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rate {
    a: f64,
    b: f64,
}

impl Rate {
    const ZERO: Rate = Rate { a: 0.0, b: 0.0 };

    fn plus(self, other: Rate) -> Rate {
        Rate {
            a: self.a + other.a,
            b: self.b + other.b,
        }
    }

    fn moving(&self) -> bool {
        self.a > 0.0 || self.b > 0.0
    }

    fn closes(&self, h: f64) -> f64 {
        self.a * h + 0.5 * self.b * h * h
    }

    /// The time it takes to close `d` metres (infinite if never).
    fn time_to(&self, d: f64) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        if self.moving() {
            // The root of a h + b h^2 / 2 = d, in the form that loses nothing when b is
            // small.
            2.0 * d / (self.a + (self.a * self.a + 2.0 * self.b * d).sqrt())
        } else {
            f64::INFINITY
        }
    }
}

/// What an arm's solid may touch.
#[derive(Debug, Clone, Copy)]
enum Target {
    Fixture(usize),
    /// A solid of the other arm.
    Mate(usize),
    /// Every solid of the other arm (while it is far).
    MateAll,
    /// A solid of a person, as the scene lists them.
    Person(usize),
    /// Every solid of person `j` (while they are far).
    PersonAll(usize),
    /// Every fixture of group `g` (while they are far).
    Fixtures(usize),
}

/// One solid of arm `a` (its `p`-th) against something of kind `k`, with a lower bound on
/// their gap (made exact where it matters).
#[derive(Debug, Clone, Copy)]
struct Pair {
    a: usize,
    p: usize,
    k: usize,
    target: Target,
    lb: f64,
}

/// Every pose of a moment: arm solids in the world, people's solids in the world.
#[derive(Default)]
struct Scene {
    frames: [Vec<Isometry3<f64>>; 2],
    parts: [Vec<Isometry3<f64>>; 2],
    people: Vec<Isometry3<f64>>,
    /// A ball holding each arm's solids, and one per person.
    arm_balls: [(Vector3<f64>, f64); 2],
    person_balls: Vec<(Vector3<f64>, f64)>,
}

/// A ball (centre, radius) holding balls `(c, r)`: centred on their centres' mean.
fn ball_around(balls: impl Iterator<Item = (Vector3<f64>, f64)> + Clone) -> (Vector3<f64>, f64) {
    let (sum, n) = balls
        .clone()
        .fold((Vector3::zeros(), 0usize), |(s, n), (c, _)| (s + c, n + 1));
    let centre = if n > 0 { sum / n as f64 } else { sum };
    let radius = balls
        .map(|(c, r)| (c - centre).norm() + r)
        .fold(0.0, f64::max);
    (centre, radius)
}

impl Cell {
    pub fn new(arms: [Arm; 2], fixtures: Vec<Fixture>, body: Vec<(Isometry3<f64>, Solid)>) -> Self {
        let mut groups: Vec<(std::ops::Range<usize>, [f64; 3], [f64; 3])> = Vec::new();
        for (i, f) in fixtures.iter().enumerate() {
            let joins = groups.last().is_some_and(|(_, lo, hi)| {
                (0..3).all(|d| f.lo[d] <= hi[d] + 1e-9 && f.hi[d] >= lo[d] - 1e-9)
                    && fixtures[i - 1].table == f.table
            });
            match groups.last_mut() {
                Some((run, lo, hi)) if joins => {
                    run.end = i + 1;
                    for d in 0..3 {
                        lo[d] = lo[d].min(f.lo[d]);
                        hi[d] = hi[d].max(f.hi[d]);
                    }
                }
                _ => groups.push((i..i + 1, f.lo, f.hi)),
            }
        }
        Self {
            arms,
            fixtures,
            body,
            groups,
        }
    }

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
        for (a, q) in q.into_iter().enumerate() {
            self.place_arm(a, q, s);
        }
    }

    /// Arm `a`'s links and solids at angles `q`, into scene `s`.
    fn place_arm(&self, a: usize, q: &[f64], s: &mut Scene) {
        let arm = &self.arms[a];
        arm.chain.link_frames(q, &mut s.frames[a]);
        arm.place(&s.frames[a], &mut s.parts[a]);
        let balls = arm
            .parts
            .iter()
            .zip(s.parts[a].iter())
            .map(|(p, pose)| (pose.translation.vector, p.solid.bounding_radius()));
        s.arm_balls[a] = ball_around(balls);
    }

    fn scene(&self, q: [&[f64]; 2], walks: &[Option<Walk>], t: f64, s: &mut Scene) {
        self.place_arms(q, s);
        self.place_people(walks, t, s);
    }

    fn place_people(&self, walks: &[Option<Walk>], t: f64, s: &mut Scene) {
        self.people_at(walks, t, &mut s.people);
        let n = self.body.len().max(1);
        s.person_balls =
            s.people
                .chunks(n)
                .map(|poses| {
                    ball_around(poses.iter().zip(&self.body).map(|(pose, (_, solid))| {
                        (pose.translation.vector, solid.bounding_radius())
                    }))
                })
                .collect();
    }

    /// Every pair of one of arm `a`'s solids and something it may touch in scene `s`,
    /// with a lower bound on its gap (the gap itself between capsules and balls, cheap in
    /// closed form), appended to `out`; but none of solid `p` and kind `k` where
    /// `skip[p][k]`.
    fn pairs(&self, a: usize, s: &Scene, skip: Option<&[[bool; 4]]>, out: &mut Vec<Pair>) {
        let other = 1 - a;
        let n_body = self.body.len().max(1);
        for (p, (part, pose)) in self.arms[a].parts.iter().zip(&s.parts[a]).enumerate() {
            let c = pose.translation.vector;
            let r = part.solid.bounding_radius();
            let wanted = skip.map_or([true; 4], |s| s[p].map(|x| !x));
            let mut near = |k: usize, target: Target, lb: f64| {
                out.push(Pair {
                    a,
                    p,
                    k,
                    target,
                    lb,
                });
            };
            let ball_gap = |(centre, radius): (Vector3<f64>, f64)| (c - centre).norm() - r - radius;
            // A far arm or person is one pair; near, one pair per solid of theirs.
            if wanted[ARM] {
                let whole = ball_gap(s.arm_balls[other]);
                if whole > NEAR_GROUP {
                    near(ARM, Target::MateAll, whole);
                } else {
                    for (i, (q, qpose)) in self.arms[other]
                        .parts
                        .iter()
                        .zip(&s.parts[other])
                        .enumerate()
                    {
                        let lb =
                            (c - qpose.translation.vector).norm() - r - q.solid.bounding_radius();
                        near(ARM, Target::Mate(i), lb);
                    }
                }
            }
            let people = if wanted[PERSON] {
                s.person_balls.as_slice()
            } else {
                &[]
            };
            for (j, ball) in people.iter().enumerate() {
                let whole = ball_gap(*ball);
                if whole > NEAR_GROUP {
                    near(PERSON, Target::PersonAll(j), whole);
                    continue;
                }
                for i in j * n_body..((j + 1) * n_body).min(s.people.len()) {
                    let ppose = &s.people[i];
                    let solid = &self.body[i % n_body].1;
                    let lb = (c - ppose.translation.vector).norm() - r - solid.bounding_radius();
                    near(PERSON, Target::Person(i), lb);
                }
            }
            // The base sits on its stand: only the moving solids meet the fixtures.
            if part.link.is_some() {
                for (g, (run, lo, hi)) in self.groups.iter().enumerate() {
                    let k = if self.fixtures[run.start].table {
                        TABLE
                    } else {
                        FIXTURE
                    };
                    if !wanted[k] {
                        continue;
                    }
                    let whole = point_box_distance(&c, lo, hi) - r;
                    if whole > NEAR_GROUP && run.len() > 1 {
                        near(k, Target::Fixtures(g), whole);
                        continue;
                    }
                    for i in run.clone() {
                        let f = &self.fixtures[i];
                        let k = if f.table { TABLE } else { FIXTURE };
                        near(
                            k,
                            Target::Fixture(i),
                            fixture_bound(&part.solid, pose, c, r, f),
                        );
                    }
                }
            }
        }
    }

    /// The exact gap of `pair` in scene `s`.
    fn exact(&self, pair: &Pair, s: &Scene) -> f64 {
        let part = &self.arms[pair.a].parts[pair.p].solid;
        let pose = &s.parts[pair.a][pair.p];
        match pair.target {
            Target::Fixture(i) => {
                let f = &self.fixtures[i];
                gap(part, pose, &f.solid, &f.pose)
            }
            Target::Mate(i) => {
                let b = 1 - pair.a;
                gap(part, pose, &self.arms[b].parts[i].solid, &s.parts[b][i])
            }
            Target::Fixtures(g) => self.groups[g]
                .0
                .clone()
                .map(|i| {
                    let f = &self.fixtures[i];
                    gap(part, pose, &f.solid, &f.pose)
                })
                .fold(f64::INFINITY, f64::min),
            Target::MateAll => {
                let b = 1 - pair.a;
                self.arms[b]
                    .parts
                    .iter()
                    .zip(&s.parts[b])
                    .map(|(q, qpose)| gap(part, pose, &q.solid, qpose))
                    .fold(f64::INFINITY, f64::min)
            }
            Target::Person(i) => {
                let solid = &self.body[i % self.body.len().max(1)].1;
                gap(part, pose, solid, &s.people[i])
            }
            Target::PersonAll(j) => {
                let n = self.body.len().max(1);
                s.people[j * n..((j + 1) * n).min(s.people.len())]
                    .iter()
                    .zip(&self.body)
                    .map(|(ppose, (_, solid))| gap(part, pose, solid, ppose))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// The exact gaps of arm `a` in scene `s`, per kind.
    fn arm_gaps(&self, a: usize, s: &Scene) -> [f64; 4] {
        let mut pairs = Vec::new();
        self.pairs(a, s, None, &mut pairs);
        // Nearest bound first: a pair whose bound is past the gap found needs no exact test.
        pairs.sort_unstable_by(|x, y| x.lb.total_cmp(&y.lb));
        let mut best = [f64::INFINITY; 4];
        for pair in &pairs {
            if pair.lb < best[pair.k] {
                best[pair.k] = best[pair.k].min(self.exact(pair, s));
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

    /// Each arm's gap to each person slot of `state` (infinite where the slot has nobody in
    /// the scene), metres: the true separation the safety figures are taken from, with no
    /// pair of any other kind measured.
    pub fn person_gaps(&self, state: &State) -> Result<[Vec<f64>; 2]> {
        self.check(state)?;
        let mut s = Scene::default();
        self.scene([&state.q[0], &state.q[1]], &state.walks, state.t, &mut s);
        // The scene lists the people present, in slot order.
        let slots: Vec<usize> = (0..state.walks.len())
            .filter(|&i| {
                state.walks[i]
                    .as_ref()
                    .is_some_and(|w| w.at(state.t).present)
            })
            .collect();
        let n_body = self.body.len().max(1);
        let mut out = [
            vec![f64::INFINITY; state.walks.len()],
            vec![f64::INFINITY; state.walks.len()],
        ];
        let mut pairs = Vec::new();
        for (a, best) in out.iter_mut().enumerate() {
            let skip = vec![[true, true, true, false]; self.arms[a].parts.len()];
            pairs.clear();
            self.pairs(a, &s, Some(&skip), &mut pairs);
            pairs.sort_unstable_by(|x, y| x.lb.total_cmp(&y.lb));
            for pair in &pairs {
                let j = match pair.target {
                    Target::Person(i) => i / n_body,
                    Target::PersonAll(j) => j,
                    _ => continue,
                };
                let slot = slots[j];
                if pair.lb < best[slot] {
                    best[slot] = best[slot].min(self.exact(pair, &s));
                }
            }
        }
        Ok(out)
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

/// Beyond this gap between a solid's bounding ball and the ball holding the other arm (or
/// a person), metres, they are one pair; nearer, a pair per solid of theirs.
const NEAR_GROUP: f64 = 0.3;

/// Beyond this bounding-ball gap to a fixture's box, metres, the ball's bound is kept;
/// nearer, the solid's own (for a capsule, its segment's distance to the box), which is
/// tighter and costs more.
const NEAR_FIXTURE: f64 = 0.1;

/// A lower bound on the gap from `solid` at `pose` (bounding ball of centre `c` and
/// radius `r`) to fixture `f`.
fn fixture_bound(
    solid: &Solid,
    pose: &Isometry3<f64>,
    c: Vector3<f64>,
    r: f64,
    f: &Fixture,
) -> f64 {
    let ball = point_box_distance(&c, &f.lo, &f.hi) - r;
    if ball > NEAR_FIXTURE {
        ball
    } else {
        box_lower_bound(solid, pose, &f.lo, &f.hi).max(ball)
    }
}

/// One (arm, solid, kind) entry of a period: its gap as last measured and what follows
/// from it.
#[derive(Debug, Clone, Copy)]
struct Entry {
    /// The gap (a lower bound where no exact measure was needed), when it was measured,
    /// and the bound on how fast it closes from then on.
    gap: f64,
    at: f64,
    rate: Rate,
    /// When it must be measured again (it could have closed to half the stop gap), and
    /// when it could first be within [`STOP_GAP`]; infinite if never this period.
    due: f64,
    touch: f64,
    /// Within [`STOP_GAP`] with nothing of the pair moving: in contact until the period
    /// ends.
    resting: bool,
}

impl Entry {
    const UNSEEN: Entry = Entry {
        gap: f64::INFINITY,
        at: 0.0,
        rate: Rate::ZERO,
        due: 0.0,
        touch: 0.0,
        resting: false,
    };

    /// The entry of a gap `gap` measured at `at`, closing at most at `rate`. A gap already
    /// within [`STOP_GAP`] (touching, or a person walked into an arm) is looked at on the
    /// ticks, where contacts are counted and a closing arm stops: between ticks it could
    /// only make an arm already touching go deeper, by at most its speed times a tick.
    fn measured(gap: f64, at: f64, rate: Rate) -> Entry {
        let (due, touch, resting) = if !rate.moving() || !gap.is_finite() {
            (f64::INFINITY, f64::INFINITY, gap <= STOP_GAP)
        } else if gap <= STOP_GAP {
            (f64::INFINITY, at, false)
        } else {
            let step = rate
                .time_to(gap - STOP_GAP / 2.0)
                .max(rate.time_to(STOP_GAP / 4.0));
            (at + step, at + rate.time_to(gap - STOP_GAP), false)
        };
        Entry {
            gap,
            at,
            rate,
            due,
            touch,
            resting,
        }
    }

    /// Whether to measure it at time `t`: it is due or may touch, or it is more than
    /// half way to being due (measured with the others now, it is not due on its own a
    /// moment later: each evaluation has a cost of its own).
    fn wanted(&self, t: f64) -> bool {
        self.due <= t || self.touch <= t || t - self.at >= 0.5 * (self.due - self.at)
    }
}

struct Stepper<'a> {
    cell: &'a Cell,
    state: &'a mut State,
    motion: [Motion; 2],
    reports: [ArmReport; 2],
    scene: Scene,
    q: [Vec<f64>; 2],
    /// Per arm and solid, one entry per kind. An entry is measured again only when it is
    /// due (or may touch): between, the gap it held bounds the gap.
    entries: [Vec<[Entry; 4]>; 2],
    /// Per arm and solid, how fast each gap may close from the time of the scene on.
    rates: [Vec<[Rate; 4]>; 2],
    /// Per arm and solid, how fast it may move, and the pose-free part of that.
    speeds: [Vec<Rate>; 2],
    drift: [Vec<f64>; 2],
    /// The period's fastest walking speed among those present, and when people appear.
    walking: f64,
    appearances: Vec<f64>,
    pairs: Vec<Pair>,
    /// Per arm and solid, the kinds not measured at this evaluation.
    skip: [Vec<[bool; 4]>; 2],
    /// The angles each arm's solids were last placed at (an arm at rest is placed once).
    placed: [Vec<f64>; 2],
    /// Pairs that may close within the period, by how soon (by their bounds).
    queue: Vec<(f64, usize)>,
    /// The time of the last evaluation, and of the next one.
    at: f64,
    next: f64,
    /// The soonest time some entry could be within [`STOP_GAP`].
    touch: f64,
    /// Per arm and kind: some entry resting in contact; some within [`STOP_GAP`] as
    /// measured at the last evaluation, or resting.
    resting: [[bool; 4]; 2],
    contact: [[bool; 4]; 2],
}

impl<'a> Stepper<'a> {
    fn new(cell: &'a Cell, state: &'a mut State, qdot: [&[f64]; 2]) -> Self {
        let motion = [0, 1].map(|a| Motion::new(&cell.arms[a].chain, &state.q[a], qdot[a]));
        let drift = [0, 1].map(|a| cell.arms[a].drift(qdot[a]));
        let entries = [0, 1].map(|a| vec![[Entry::UNSEEN; 4]; cell.arms[a].parts.len()]);
        Self {
            cell,
            state,
            motion,
            reports: Default::default(),
            scene: Scene::default(),
            q: [Vec::new(), Vec::new()],
            entries,
            rates: [Vec::new(), Vec::new()],
            speeds: [Vec::new(), Vec::new()],
            drift,
            walking: 0.0,
            appearances: Vec::new(),
            pairs: Vec::new(),
            skip: [Vec::new(), Vec::new()],
            placed: [Vec::new(), Vec::new()],
            queue: Vec::new(),
            at: 0.0,
            next: 0.0,
            touch: 0.0,
            resting: [[false; 4]; 2],
            contact: [[false; 4]; 2],
        }
    }

    /// The people's walking speed bound and appearance times over a period of
    /// `duration`.
    fn walks(&mut self, duration: f64) {
        let (t0, t1) = (self.state.t, self.state.t + duration);
        self.walking = 0.0;
        self.appearances.clear();
        for w in self.state.walks.iter().flatten() {
            let (appear, leave) = w.presence();
            if appear <= t1 && leave >= t0 {
                self.walking = self.walking.max(w.speed);
            }
            if appear > t0 && appear <= t1 {
                self.appearances.push(appear - t0);
            }
        }
    }

    /// The next time after `t` (seconds into the period) at which someone appears.
    fn next_appearance(&self, t: f64) -> f64 {
        self.appearances
            .iter()
            .copied()
            .filter(|&a| a > t)
            .fold(f64::INFINITY, f64::min)
    }

    /// How fast each solid and each gap may change from time `t` on, from the scene at
    /// `t`.
    fn update_rates(&mut self, t: f64) {
        let mut v = Vec::with_capacity(self.motion[0].qdot.len());
        for a in 0..2 {
            v.resize(self.motion[a].qdot.len(), 0.0);
            self.motion[a].velocities(t, &mut v);
            let mut speeds = std::mem::take(&mut self.speeds[a]);
            self.cell.arms[a].rates(
                &self.scene.frames[a],
                &self.scene.parts[a],
                &v,
                &self.drift[a],
                &mut speeds,
            );
            self.speeds[a] = speeds;
        }
        let person = Rate {
            a: self.walking,
            b: 0.0,
        };
        for a in 0..2 {
            let mate = self.speeds[1 - a].iter().fold(Rate::ZERO, |m, r| Rate {
                a: m.a.max(r.a),
                b: m.b.max(r.b),
            });
            let rates = &mut self.rates[a];
            rates.clear();
            rates.extend(
                self.speeds[a]
                    .iter()
                    .map(|&r| [r, r, r.plus(mate), r.plus(person)]),
            );
        }
    }

    /// Measures the entries due at time `t` (every entry if `all`: the period's start,
    /// someone appearing, an arm stopping), exactly wherever a contact before `until` is
    /// not already ruled out.
    fn evaluate(&mut self, t: f64, until: f64, all: bool) {
        let cell = self.cell;
        for a in 0..2 {
            let mut q = std::mem::take(&mut self.q[a]);
            self.motion[a].angles(&cell.arms[a].chain, t, &mut q);
            if self.placed[a] != q {
                cell.place_arm(a, &q, &mut self.scene);
                self.placed[a].clone_from(&q);
            }
            self.q[a] = q;
        }
        cell.place_people(&self.state.walks, self.state.t + t, &mut self.scene);
        self.update_rates(t);
        self.pairs.clear();
        for a in 0..2 {
            let skip = &mut self.skip[a];
            skip.clear();
            skip.extend(
                self.entries[a]
                    .iter()
                    .map(|e| std::array::from_fn(|k| !(all || e[k].wanted(t)))),
            );
            cell.pairs(a, &self.scene, Some(skip), &mut self.pairs);
        }
        // How soon each pair could close to half the stop gap, by its lower bound; pairs
        // are measured exactly from the soonest on, until the soonest exact one comes no
        // later than every pair still bounded (and always where they may touch now).
        // Pairs that cannot close before the period ends keep their bound.
        let rates = &self.rates;
        let soon = |g: f64, q: &Pair| rates[q.a][q.p][q.k].time_to(g - STOP_GAP / 2.0);
        let left = until - t;
        let mut first = f64::INFINITY;
        self.queue.clear();
        for (i, q) in self.pairs.iter_mut().enumerate() {
            if q.lb <= STOP_GAP {
                q.lb = cell.exact(q, &self.scene);
                first = first.min(soon(q.lb, q));
            } else if rates[q.a][q.p][q.k].closes(left) > q.lb - STOP_GAP / 2.0 {
                let bound = soon(q.lb, q);
                if bound < left {
                    self.queue.push((bound, i));
                }
            }
        }
        self.queue.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
        for &(bound, i) in &self.queue {
            if bound >= first {
                break;
            }
            let q = &mut self.pairs[i];
            q.lb = cell.exact(q, &self.scene);
            first = first.min(soon(q.lb, q));
        }
        for a in 0..2 {
            for (e, (skip, rate)) in self.entries[a]
                .iter_mut()
                .zip(self.skip[a].iter().zip(&self.rates[a]))
            {
                for k in 0..4 {
                    if !skip[k] {
                        e[k] = Entry::measured(f64::INFINITY, t, rate[k]);
                    }
                }
            }
        }
        for q in &self.pairs {
            let e = &mut self.entries[q.a][q.p][q.k];
            if q.lb < e.gap {
                *e = Entry::measured(q.lb, t, e.rate);
            }
        }
        self.at = t;
        self.schedule();
    }

    /// When to evaluate next (the soonest entry due, or someone appearing), when some
    /// entry could first touch, and which kinds are in contact now.
    fn schedule(&mut self) {
        let (mut due, mut touch) = (f64::INFINITY, f64::INFINITY);
        for a in 0..2 {
            self.resting[a] = [false; 4];
            self.contact[a] = [false; 4];
            for solid in &self.entries[a] {
                for (k, e) in solid.iter().enumerate() {
                    due = due.min(e.due);
                    touch = touch.min(e.touch);
                    self.resting[a][k] |= e.resting;
                    self.contact[a][k] |= e.resting || (e.at == self.at && e.gap <= STOP_GAP);
                }
            }
        }
        self.next = due.min(self.next_appearance(self.at));
        self.touch = touch;
    }

    /// Whether arm `a`'s own motion from time `t` closes its gap of kind `k`.
    fn closing(&self, a: usize, k: usize, t: f64, gap: f64) -> bool {
        let cell = self.cell;
        let speed = self.speeds[a].iter().fold(0.0f64, |m, r| m.max(r.a));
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
        cell.arm_gaps(a, &probe)[k] < gap
    }

    /// The smallest gap of each kind over arm `a`'s entries measured at time `t` or
    /// resting (the others cannot be within [`STOP_GAP`] at `t`).
    fn minima_at(&self, a: usize, t: f64) -> [f64; 4] {
        let mut out = [f64::INFINITY; 4];
        for e in &self.entries[a] {
            for (o, e) in out.iter_mut().zip(e) {
                if e.at == t || e.resting {
                    *o = o.min(e.gap);
                }
            }
        }
        out
    }

    /// Stops every moving arm whose own motion closes a gap within [`STOP_GAP`] (the
    /// entries were just measured at `t`), then measures everything again at the slower
    /// rates.
    fn protect(&mut self, t: f64, until: f64) {
        let mut changed = false;
        for a in 0..2 {
            let moving = self.speeds[a].iter().any(|r| r.a > 0.0);
            if self.motion[a].stopped.is_some() || !moving {
                continue;
            }
            for (k, &g) in self.minima_at(a, t).iter().enumerate() {
                if g <= STOP_GAP && self.closing(a, k, t, g) {
                    self.motion[a].stopped = Some(t);
                    self.reports[a].stopped = Some((t, k));
                    changed = true;
                    break;
                }
            }
        }
        if changed {
            self.evaluate(t, until, true);
        }
    }

    /// Whether some gap could be within [`STOP_GAP`] at time `tk`.
    fn may_touch(&self, tk: f64) -> bool {
        self.touch <= tk
    }

    /// Whether arm `a` touches something of kind `k` at tick `tk`: measured within
    /// [`STOP_GAP`] at this tick, or resting there.
    fn touching(&self, a: usize, k: usize, tk: f64) -> bool {
        self.resting[a][k] || (self.at == tk && self.contact[a][k])
    }

    fn run(mut self, duration: f64, ticks: usize) -> [ArmReport; 2] {
        let dt = duration / ticks as f64;
        self.walks(duration);
        self.evaluate(0.0, duration, true);
        self.protect(0.0, duration);
        for tick in 1..=ticks {
            let tk = if tick == ticks {
                duration
            } else {
                tick as f64 * dt
            };
            while self.next < tk {
                let t = self.next;
                let arrival = self.next_appearance(self.at) <= t;
                self.evaluate(t, duration, arrival);
                self.protect(t, duration);
            }
            let arrival = self.next_appearance(self.at) <= tk;
            if self.may_touch(tk) || arrival {
                self.evaluate(tk, duration, arrival);
                self.protect(tk, duration);
            }
            for a in 0..2 {
                for k in 0..4 {
                    if self.touching(a, k, tk) {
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
        Cell::new(
            [arm(-1.0), arm(3.0)],
            vec![wall, table],
            vec![(
                Isometry3::translation(0.0, 0.0, 0.9),
                Solid::capsule(0.2, 0.7).unwrap(),
            )],
        )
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
    fn person_gaps_are_each_slots_share_of_the_people_gap() {
        let c = cell(0.1);
        let mut rng = Lcg(21);
        let mut near = 0;
        for _ in 0..200 {
            let mut s = state([rng.range(-2.0, 2.0), rng.range(-1.0, 1.5)], [0.0, 0.0]);
            let x = rng.range(-1.0, 0.5);
            s.walks = vec![
                Some(Walk::new([x, -0.5], [x, 0.5], 1.0, 0.0, 0.0, 0.0).unwrap()),
                None,
                Some(Walk::new([x + 0.4, -2.0], [x + 0.4, 2.0], 1.0, 0.0, 0.0, 0.0).unwrap()),
            ];
            s.t = rng.range(0.0, 1.0);
            let all = c.gaps(&s).unwrap();
            let each = c.person_gaps(&s).unwrap();
            for a in 0..2 {
                assert!(each[a][1].is_infinite(), "an empty slot has a gap");
                let least = each[a].iter().copied().fold(f64::INFINITY, f64::min);
                assert!(
                    (least - all[a][PERSON]).abs() < 1e-12,
                    "{least} vs {:?}",
                    all[a]
                );
            }
            near += usize::from(each[0][0] < 0.3);
        }
        assert!(
            near > 10,
            "only {near} states put the first person near the arm"
        );
        // Past its walk a person is gone: infinite.
        let mut s = state([0.0, 0.0], [0.0, 0.0]);
        s.walks = vec![Some(
            Walk::new([0.0, -1.0], [0.0, 1.0], 1.0, 0.0, 0.0, 0.0).unwrap(),
        )];
        s.t = 10.0;
        assert!(c.person_gaps(&s).unwrap()[0][0].is_infinite());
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
