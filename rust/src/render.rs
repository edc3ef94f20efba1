//! Depth and segmentation images by ray casting analytic primitives: the overhead camera of
//! the cell without a rasteriser.
//!
//! The camera is the pinhole of [`crate::deproject`] (x right, y down, z forward). The ray
//! of pixel `(row, col)` runs from the camera's centre along
//! `((col + ox - cx) / fx, (row + oy - cy) / fy, 1)`, with the pixel offset `(ox, oy)`:
//! `(0.5, 0.5)` samples pixel centres, as de-projection assumes. Left unnormalised, that
//! direction makes the ray parameter the depth along the optical axis itself, so no hit
//! needs converting from ray length.
//!
//! Every primitive but the plane is a closed convex solid, met by a ray in one interval of
//! depths (the plane is a two-sided surface, an interval of one depth). A pixel shows the
//! first surface at or beyond `near`: where the near plane cuts a solid, its inside (back
//! face) shows, as in a rasteriser without culling. The nearest such surface wins, and
//! among equal depths the lower primitive index, so the image does not depend on the
//! traversal order. Pixels whose nearest surface lies beyond `far`, or that hit nothing,
//! get depth `far` and segment [`NO_HIT`], as PyBullet's renderer writes them.
//!
//! PyBullet's TinyRenderer samples pixel `(row, col)` at image point `(col, row + 1)`, the
//! pixel's bottom-left corner: offset `(0, 1)` reproduces its images.
//!
//! The broadphase: each primitive's bounding box, projected to the image, gives a pixel
//! rectangle and a lower bound of its depth. The image is cut into [`TILE`] x [`TILE`]
//! tiles; each lists, nearest bound first, the primitives whose rectangles touch it and
//! whose solids reach into the wedge of the tile's rays (a support-function test against
//! its four side planes). A tile runs through its list one primitive at a time over the
//! pixels of its rectangle, and stops at the first primitive that lies wholly behind
//! every pixel's hit. Bands of tiles render in parallel on rayon's global pool.

use crate::deproject::Intrinsics;
use crate::error::{check_coordinates, check_finite, GeometryError, Result, MAX_COORDINATE};
use crate::simd::{detect_simd, Simd};
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

/// Segment of pixels that see nothing, PyBullet's value.
pub const NO_HIT: i32 = -1;

/// Side of the broadphase's square tiles, pixels.
pub const TILE: usize = 8;

/// Images with fewer pixels are rendered on the calling thread (waking rayon costs more).
const PAR_MIN_PIXELS: usize = 32_768;

/// Largest image rendered, pixels (a 8192 x 8192 image): beyond it the allocation, not the
/// rendering, is the likely bug.
pub const MAX_PIXELS: usize = 1 << 26;

/// A primitive's solid in its own frame. PyBullet's convention: capsules and cylinders run
/// along the local z axis, and their `half_height` is half the cylindrical part alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// The plane `z = 0`, seen from both sides.
    Plane,
    /// The box `|x| <= hx, |y| <= hy, |z| <= hz`.
    Box { half_extents: [f64; 3] },
    /// The ball of `radius` about the origin.
    Sphere { radius: f64 },
    /// The points within `radius` of the segment from `z = -half_height` to `+half_height`.
    Capsule { radius: f64, half_height: f64 },
    /// `x^2 + y^2 <= radius^2, |z| <= half_height`: flat caps.
    Cylinder { radius: f64, half_height: f64 },
}

impl Shape {
    fn dimensions(&self) -> Vec<f64> {
        match *self {
            Shape::Plane => vec![],
            Shape::Box { half_extents } => half_extents.to_vec(),
            Shape::Sphere { radius } => vec![radius],
            Shape::Capsule {
                radius,
                half_height,
            }
            | Shape::Cylinder {
                radius,
                half_height,
            } => vec![radius, half_height],
        }
    }

    pub(crate) fn check(&self, index: usize) -> Result<()> {
        let dims = self.dimensions();
        check_finite("params", &dims).map_err(|_| {
            GeometryError::range(
                "params",
                format!("must be finite, got {dims:?} for primitive {index}"),
            )
        })?;
        if dims.iter().any(|&v| !(v > 0.0 && v <= MAX_COORDINATE)) {
            return Err(GeometryError::range(
                "params",
                format!(
                    "must hold radii and half extents > 0 (and at most {MAX_COORDINATE:e} m), \
                     got {dims:?} for primitive {index} ({self:?})"
                ),
            ));
        }
        Ok(())
    }

    /// Half extents of the local bounding box; None for the unbounded plane.
    pub(crate) fn half_box(&self) -> Option<[f64; 3]> {
        match *self {
            Shape::Plane => None,
            Shape::Box { half_extents } => Some(half_extents),
            Shape::Sphere { radius } => Some([radius; 3]),
            Shape::Capsule {
                radius,
                half_height,
            } => Some([radius, radius, half_height + radius]),
            Shape::Cylinder {
                radius,
                half_height,
            } => Some([radius, radius, half_height]),
        }
    }

    /// The depths `(t_in, t_out)` at which the ray `o + t d` (local frame) enters and leaves
    /// the solid, or None if it misses.
    #[inline(always)]
    pub(crate) fn interval(&self, o: &[f64; 3], d: &[f64; 3]) -> Option<(f64, f64)> {
        match *self {
            Shape::Plane => {
                if d[2] == 0.0 {
                    return None;
                }
                let t = -o[2] / d[2];
                Some((t, t))
            }
            Shape::Box { half_extents } => cuboid(o, d, &half_extents),
            Shape::Sphere { radius } => ball(o, d, 0.0, radius),
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let (a0, a1) = tube(o, d, radius)?;
                let (b0, b1) = slab(o[2], d[2], half_height)?;
                let (t0, t1) = (most(a0, b0), least(a1, b1));
                (t0 <= t1).then_some((t0, t1))
            }
            Shape::Capsule {
                radius,
                half_height,
            } => {
                // The capsule lies inside the infinite cylinder of its radius: a ray that
                // misses the cylinder misses it (most rays of its screen box do), and one
                // that enters and leaves the cylinder between the caps' planes meets only
                // the cylindrical part.
                let (a0, a1) = tube(o, d, radius)?;
                let between = |t: f64| (o[2] + t * d[2]).abs() <= half_height;
                if between(a0) && between(a1) {
                    return Some((a0, a1));
                }
                // Convex, so the union of its three convex parts meets a ray in one interval:
                // from the first entry to the last exit.
                let mut out: Option<(f64, f64)> = None;
                let mut join = |part: Option<(f64, f64)>| {
                    if let Some((a, b)) = part {
                        out = Some(out.map_or((a, b), |(t0, t1)| (least(t0, a), most(t1, b))));
                    }
                };
                join(slab(o[2], d[2], half_height).and_then(|(b0, b1)| {
                    let (t0, t1) = (most(a0, b0), least(a1, b1));
                    (t0 <= t1).then_some((t0, t1))
                }));
                join(ball(o, d, half_height, radius));
                join(ball(o, d, -half_height, radius));
                out
            }
        }
    }
}

/// The ray against the box of half extents `h`, without branches.
#[inline(always)]
fn cuboid(o: &[f64; 3], d: &[f64; 3], h: &[f64; 3]) -> Option<(f64, f64)> {
    let (x0, x1) = span(o[0], d[0], h[0]);
    let (y0, y1) = span(o[1], d[1], h[1]);
    let (z0, z1) = span(o[2], d[2], h[2]);
    let (t0, t1) = (most(most(x0, y0), z0), least(least(x1, y1), z1));
    (t0 <= t1).then_some((t0, t1))
}

/// Where the ray `o + t d` along one axis lies within `[-h, h]`.
#[inline(always)]
fn slab(o: f64, d: f64, h: f64) -> Option<(f64, f64)> {
    let (a, b) = span(o, d, h);
    (a <= b).then_some((a, b))
}

/// [`slab`] as `(t_in, t_out)` with `t_in > t_out` where the ray never lies within: selects
/// instead of branches, so that a row of pixels' box tests vectorises.
#[inline(always)]
fn span(o: f64, d: f64, h: f64) -> (f64, f64) {
    let (a, b) = ((-h - o) / d, (h - o) / d);
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    // Parallel to the slab (where the divisions gave infinities or a NaN): within it
    // everywhere or nowhere.
    let within = o.abs() <= h;
    let a = if d != 0.0 {
        a
    } else if within {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    };
    let b = if d != 0.0 {
        b
    } else if within {
        f64::INFINITY
    } else {
        f64::NEG_INFINITY
    };
    (a, b)
}

// The ray tests' `min` and `max` never see a NaN (every division has a nonzero divisor),
// so a plain comparison does: `f64::min` spends several instructions per call on NaNs.
#[inline(always)]
fn least(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn most(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The roots of `a t^2 + 2 b t + c = 0`, smaller first, or None without real roots.
#[inline]
fn roots(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    // The root away from zero is computed without cancellation, the other one from it.
    let q = -(b + b.signum() * disc.sqrt());
    if q == 0.0 {
        return Some((0.0, 0.0));
    }
    let (r0, r1) = (q / a, c / q);
    Some(if r0 < r1 { (r0, r1) } else { (r1, r0) })
}

/// The ray against the ball of `radius` about `(0, 0, z)`.
#[inline]
fn ball(o: &[f64; 3], d: &[f64; 3], z: f64, radius: f64) -> Option<(f64, f64)> {
    let oz = o[2] - z;
    let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let b = o[0] * d[0] + o[1] * d[1] + oz * d[2];
    let c = o[0] * o[0] + o[1] * o[1] + oz * oz - radius * radius;
    roots(a, b, c)
}

/// The ray against the infinite cylinder `x^2 + y^2 <= radius^2`.
#[inline]
fn tube(o: &[f64; 3], d: &[f64; 3], radius: f64) -> Option<(f64, f64)> {
    let a = d[0] * d[0] + d[1] * d[1];
    let c = o[0] * o[0] + o[1] * o[1] - radius * radius;
    if a == 0.0 {
        return (c <= 0.0).then_some((f64::NEG_INFINITY, f64::INFINITY));
    }
    roots(a, o[0] * d[0] + o[1] * d[1], c)
}

/// A solid with its world pose and segmentation value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    /// The primitive's frame in the world.
    pub pose: Isometry3<f64>,
    /// Written to the pixels that see it.
    pub seg: i32,
}

/// A pinhole camera: image size, intrinsics, pose and clip planes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    pub intrinsics: Intrinsics,
    /// The camera frame (x right, y down, z forward) in the world.
    pub pose: Isometry3<f64>,
    /// Clip planes, depths along the optical axis, `0 < near < far`.
    pub near: f64,
    pub far: f64,
    /// Where in its pixel each ray passes: `(0.5, 0.5)` the centre, `(0, 0)` the top-left
    /// corner, `(0, 1)` the bottom-left one (TinyRenderer's).
    pub pixel_offset: [f64; 2],
}

impl Camera {
    /// Checks every field (sizes, finite and positive intrinsics, `0 < near < far`, a
    /// finite pixel offset and pose), naming the argument that is wrong.
    pub fn check(&self) -> Result<()> {
        for (arg, n) in [("width", self.width), ("height", self.height)] {
            if n == 0 {
                return Err(GeometryError::range(arg, "must be >= 1, got 0"));
            }
        }
        if self.width.saturating_mul(self.height) > MAX_PIXELS {
            return Err(GeometryError::range(
                "width",
                format!(
                    "times height must be at most {MAX_PIXELS} pixels, got {} x {}",
                    self.width, self.height
                ),
            ));
        }
        let k = &self.intrinsics;
        check_finite("intrinsics", &[k.fx, k.fy, k.cx, k.cy])?;
        if !(k.fx > 0.0 && k.fy > 0.0) {
            return Err(GeometryError::range(
                "intrinsics",
                format!("fx and fy must be > 0, got {} and {}", k.fx, k.fy),
            ));
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return Err(GeometryError::range(
                "near",
                format!("must be finite and > 0, got {}", self.near),
            ));
        }
        if !(self.far > self.near && self.far.is_finite()) {
            return Err(GeometryError::range(
                "far",
                format!(
                    "must be finite and > near ({}), got {}",
                    self.near, self.far
                ),
            ));
        }
        check_finite("pixel_offset", &self.pixel_offset)?;
        check_coordinates("camera_to_world", self.pose.translation.vector.as_slice())
    }
}

/// A rendered frame: row-major `height x width` images.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// Depth along the optical axis, metres; `far` where nothing is seen.
    pub depth: Vec<f32>,
    /// The `seg` of the primitive seen; [`NO_HIT`] where nothing is.
    pub seg: Vec<i32>,
}

/// A primitive in the form the pixel loops read.
struct Prepared {
    shape: Shape,
    /// The camera's centre in the primitive's frame.
    origin: [f64; 3],
    /// The ray direction of image coordinates `(u, v)` in the primitive's frame is
    /// `axes[0] u + (axes[1] v + axes[2])`.
    axes: [[f64; 3]; 3],
    /// The primitive's centre and axes in the camera frame, for the tiles' culling.
    centre: [f64; 3],
    frame: [[f64; 3]; 3],
    index: u32,
    seg: i32,
    /// A lower bound of the depth of every point of the primitive.
    z_min: f64,
    /// Pixels whose rays can meet it: columns `cols.0..cols.1`, rows `rows.0..rows.1`.
    cols: (usize, usize),
    rows: (usize, usize),
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Prepared {
    /// The direction of image coordinates `(u, v)` in the primitive's frame, given
    /// `row = axes[1] v + axes[2]`; every pixel loop computes it in this order.
    #[inline(always)]
    fn direction(&self, u: f64, row: &[f64; 3]) -> [f64; 3] {
        let a = &self.axes[0];
        [a[0] * u + row[0], a[1] * u + row[1], a[2] * u + row[2]]
    }

    #[inline(always)]
    fn row(&self, v: f64) -> [f64; 3] {
        let (a, b) = (&self.axes[1], &self.axes[2]);
        [a[0] * v + b[0], a[1] * v + b[1], a[2] * v + b[2]]
    }

    /// The depth the pixel of image coordinates `(u, v)` sees of the primitive: its first
    /// surface at or beyond `near`; infinite if none is, or the first one lies beyond `far`.
    #[inline(always)]
    fn visible(&self, u: f64, row: &[f64; 3], clip: (f64, f64)) -> f64 {
        shown(
            self.shape.interval(&self.origin, &self.direction(u, row)),
            clip,
        )
    }

    /// Whether no point of the primitive lies on the inner side of the plane through the
    /// camera's centre with (camera-frame) normal `n`: the largest `n . x` over the solid
    /// (its support function) is negative. False for the plane.
    fn outside(&self, n: &[f64; 3]) -> bool {
        let e = &self.frame;
        let along = |i: usize| dot(n, &e[i]).abs();
        let norm = dot(n, n).sqrt();
        let reach = match self.shape {
            Shape::Plane => return false,
            Shape::Box { half_extents: h } => h[0] * along(0) + h[1] * along(1) + h[2] * along(2),
            Shape::Sphere { radius } => radius * norm,
            Shape::Capsule {
                radius,
                half_height,
            } => half_height * along(2) + radius * norm,
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let a = along(2);
                half_height * a + radius * (norm * norm - a * a).max(0.0).sqrt()
            }
        };
        dot(n, &self.centre) + reach < 0.0
    }
}

/// `p` as the pixel loops read it, every pixel a candidate.
fn prepare(p: &Primitive, index: usize, camera: &Camera) -> Prepared {
    let to_local = p.pose.inverse() * camera.pose;
    let m = to_local.rotation.to_rotation_matrix().into_inner();
    let origin = to_local.translation.vector;
    let to_camera = camera.pose.inverse() * p.pose;
    let r = to_camera.rotation.to_rotation_matrix().into_inner();
    let centre = to_camera.translation.vector;
    let k = &camera.intrinsics;
    let col = |m: &nalgebra::Matrix3<f64>, j: usize| [m[(0, j)], m[(1, j)], m[(2, j)]];
    let (c0, c1, c2) = (col(&m, 0), col(&m, 1), col(&m, 2));
    Prepared {
        shape: p.shape,
        origin: [origin.x, origin.y, origin.z],
        // The direction of image coordinates (u, v) is M ((u - cx) / fx, (v - cy) / fy, 1);
        // folded so the pixel loops see u / fx and v / fy and do one multiply-add per term.
        axes: [
            c0,
            c1,
            std::array::from_fn(|i| c2[i] - c0[i] * k.cx / k.fx - c1[i] * k.cy / k.fy),
        ],
        centre: [centre.x, centre.y, centre.z],
        frame: [col(&r, 0), col(&r, 1), col(&r, 2)],
        index: index as u32,
        seg: p.seg,
        z_min: f64::NEG_INFINITY,
        cols: (0, camera.width),
        rows: (0, camera.height),
    }
}

/// Narrows `q` (of `p`) to the pixels whose rays can meet `p`, from the depth on where
/// they can; None if `p` lies wholly outside the clip planes or the image.
fn narrow(mut q: Prepared, p: &Primitive, camera: &Camera) -> Option<Prepared> {
    let Some(half) = p.shape.half_box() else {
        return Some(q);
    };
    let k = &camera.intrinsics;
    let to_camera = camera.pose.inverse() * p.pose;
    let (mut z0, mut z1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut u0, mut u1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let s = |axis: usize| if corner >> axis & 1 == 1 { 1.0 } else { -1.0 };
        let c = to_camera * Point3::new(s(0) * half[0], s(1) * half[1], s(2) * half[2]);
        z0 = z0.min(c.z);
        z1 = z1.max(c.z);
        let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    if z1 < camera.near || z0 > camera.far {
        return None;
    }
    q.z_min = z0;
    // The projected corners bound the box's image only while the whole box lies in front
    // of the camera; otherwise every pixel stays a candidate.
    if z0 > 0.0 {
        // Pixel `col`'s ray passes at image coordinate `col + ox`; widening by a pixel each
        // way is safe from rounding, and `as` saturates, so far-off corners clamp.
        let [ox, oy] = camera.pixel_offset;
        let span = |lo: f64, hi: f64, n: usize| {
            let a = ((lo.floor() - 1.0).max(0.0) as usize).min(n);
            let b = ((hi.ceil() + 2.0).max(0.0) as usize).min(n);
            (a, b)
        };
        q.cols = span(u0 - ox, u1 - ox, camera.width);
        q.rows = span(v0 - oy, v1 - oy, camera.height);
        if q.cols.0 >= q.cols.1 || q.rows.0 >= q.rows.1 {
            return None;
        }
    }
    if let Shape::Box { half_extents } = q.shape {
        as_face(&mut q, half_extents, camera);
    }
    Some(q)
}

/// Turns a box that every ray up to the far plane can meet only through one of its two
/// z faces (a floor slab far wider than the camera's range) into that face's plane: the
/// same depths (the same arithmetic as the box's z slab) for one division per pixel
/// instead of six.
fn as_face(q: &mut Prepared, half: [f64; 3], camera: &Camera) {
    let k = &camera.intrinsics;
    let [ox, oy] = camera.pixel_offset;
    // The longest ray per unit of depth, over the pixels' image coordinates.
    let spread = |o: f64, n: usize, c: f64, f: f64| {
        ((o - c).abs().max((n as f64 - 1.0 + o - c).abs()) / f).powi(2)
    };
    let length =
        (spread(ox, camera.width, k.cx, k.fx) + spread(oy, camera.height, k.cy, k.fy) + 1.0).sqrt();
    // Up to the far plane a ray stays within `reach` of the camera, so inside the box's
    // sides; it meets the face no nearer than `gap` along it, so at a depth of at least
    // `gap / length`: beyond the near plane, where the box's own test takes the entry.
    let reach = camera.far * length;
    let o = q.origin;
    let gap = o[2].abs() - half[2];
    if o[0].abs() + reach < half[0]
        && o[1].abs() + reach < half[1]
        && gap > 0.0
        && gap >= camera.near * length
    {
        q.origin[2] = o[2] - half[2].copysign(o[2]);
        q.shape = Shape::Plane;
    }
}

/// The primitives each tile's pixels test, nearest first, as one flat list with offsets.
struct Tiles {
    across: usize,
    offsets: Vec<usize>,
    members: Vec<u32>,
}

impl Tiles {
    fn of(&self, tile: usize) -> &[u32] {
        &self.members[self.offsets[tile]..self.offsets[tile + 1]]
    }
}

/// Whether `q` can be seen from the tile of columns `cols` and rows `rows`: its solid
/// reaches inside the four planes through the camera's centre that bound the tile's rays.
fn in_tile(q: &Prepared, camera: &Camera, cols: (usize, usize), rows: (usize, usize)) -> bool {
    let k = &camera.intrinsics;
    let [ox, oy] = camera.pixel_offset;
    // Rays at image coordinates within 0.01 pixel of the tile's: safe from rounding.
    let x = |c: f64| (c + ox - k.cx) / k.fx;
    let y = |r: f64| (r + oy - k.cy) / k.fy;
    let (x0, x1) = (x(cols.0 as f64 - 0.01), x(cols.1 as f64 - 0.99));
    let (y0, y1) = (y(rows.0 as f64 - 0.01), y(rows.1 as f64 - 0.99));
    // Inner normals: x >= x0 z, x <= x1 z, y >= y0 z, y <= y1 z.
    ![
        [1.0, 0.0, -x0],
        [-1.0, 0.0, x1],
        [0.0, 1.0, -y0],
        [0.0, -1.0, y1],
    ]
    .iter()
    .any(|n| q.outside(n))
}

fn bin(prepared: &[Prepared], camera: &Camera) -> Tiles {
    let (w, h) = (camera.width, camera.height);
    let (across, down) = (w.div_ceil(TILE), h.div_ceil(TILE));
    // (tile, primitive) pairs in primitive order, then a stable counting sort by tile.
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for (i, q) in prepared.iter().enumerate() {
        for tr in q.rows.0 / TILE..(q.rows.1 - 1) / TILE + 1 {
            for tc in q.cols.0 / TILE..(q.cols.1 - 1) / TILE + 1 {
                let cols = (tc * TILE, (tc * TILE + TILE).min(w));
                let rows = (tr * TILE, (tr * TILE + TILE).min(h));
                if matches!(q.shape, Shape::Plane) || in_tile(q, camera, cols, rows) {
                    pairs.push(((tr * across + tc) as u32, i as u32));
                }
            }
        }
    }
    let mut offsets = vec![0usize; across * down + 1];
    for &(t, _) in &pairs {
        offsets[t as usize + 1] += 1;
    }
    for t in 0..across * down {
        offsets[t + 1] += offsets[t];
    }
    let mut fill = offsets.clone();
    let mut members = vec![0u32; pairs.len()];
    for &(t, i) in &pairs {
        members[fill[t as usize]] = i;
        fill[t as usize] += 1;
    }
    Tiles {
        across,
        offsets,
        members,
    }
}

/// The nearest depth so far, the index of its primitive (for ties) and its segment, per
/// pixel of one tile; where the depth is still infinite nothing was seen, the index means
/// nothing and the segment is [`NO_HIT`]. The segment kept beside the index spares the
/// write-back a lookup per pixel.
struct TileBuffer {
    depth: [f64; TILE * TILE],
    index: [u32; TILE * TILE],
    seg: [i32; TILE * TILE],
}

/// Whether depth `t` of primitive `index` replaces depth `d` of primitive `i` at a pixel:
/// nearer, or as near with a lower index; `t` is infinite where the primitive is not seen.
#[inline(always)]
pub(crate) fn nearer(t: f64, index: u32, d: f64, i: u32, far: f64) -> bool {
    t <= far && (t < d || (t == d && index < i))
}

/// The depth a ray meeting a solid over `interval` sees of it: its first surface at or beyond
/// `near`; infinite if none is, or the first one lies beyond `far`.
#[inline(always)]
pub(crate) fn shown(interval: Option<(f64, f64)>, (near, far): (f64, f64)) -> f64 {
    match interval {
        Some((t0, t1)) => {
            let t = if t0 >= near { t0 } else { t1 };
            if t >= near && t <= far {
                t
            } else {
                f64::INFINITY
            }
        }
        None => f64::INFINITY,
    }
}

/// Takes, per pixel of a tile row, depth `seen(u)` of primitive `index` where [`nearer`] than
/// what the pixel had: selects, not branches, so that the loop vectorises where `seen` does.
#[inline(always)]
fn keep_nearer(
    us: &[f64],
    (best, who, segs): (&mut [f64], &mut [u32], &mut [i32]),
    (index, seg): (u32, i32),
    far: f64,
    seen: impl Fn(f64) -> f64,
) {
    for (((&u, d), i), s) in us.iter().zip(best).zip(who).zip(segs) {
        let t = seen(u);
        let take = nearer(t, index, *d, *i, far);
        *d = if take { t } else { *d };
        *i = if take { index } else { *i };
        *s = if take { seg } else { *s };
    }
}

/// Everything a band of tiles reads.
struct Scene<'a> {
    camera: &'a Camera,
    prepared: Vec<Prepared>,
    tiles: Tiles,
}

impl Scene<'_> {
    /// [`Scene::band`] compiled for the widest vector unit this CPU has a variant for.
    fn render_band(&self, simd: Simd, band: usize, depth: &mut [f32], seg: &mut [i32]) {
        match simd {
            // SAFETY: callers pass a level `detect_simd` found on this CPU (AVX-512 implies
            // AVX2; an AVX-512 build of the loops measured no faster).
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2 | Simd::Avx512 => unsafe { self.band_avx2(band, depth, seg) },
            _ => self.band(band, depth, seg),
        }
    }

    /// [`Scene::band`] with AVX2's 4-lane registers for its fixed-length loops. No FMA:
    /// the same roundings, so the same images, as the baseline build.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn band_avx2(&self, band: usize, depth: &mut [f32], seg: &mut [i32]) {
        self.band(band, depth, seg)
    }

    /// Renders the tiles of tile row `band` into `depth` and `seg`, its image rows.
    #[inline(always)]
    fn band(&self, band: usize, depth: &mut [f32], seg: &mut [i32]) {
        let cam = self.camera;
        let (w, k) = (cam.width, &cam.intrinsics);
        let [ox, oy] = cam.pixel_offset;
        let clip = (cam.near, cam.far);
        let rows = (band * TILE, band * TILE + depth.len() / w);
        let vs: [f64; TILE] = std::array::from_fn(|r| ((rows.0 + r) as f64 + oy) / k.fy);
        for tc in 0..self.tiles.across {
            let cols = (tc * TILE, (tc * TILE + TILE).min(w));
            let tile_us: [f64; TILE] = std::array::from_fn(|c| ((cols.0 + c) as f64 + ox) / k.fx);
            let mut buf = TileBuffer {
                depth: [f64::INFINITY; TILE * TILE],
                index: [0; TILE * TILE],
                seg: [NO_HIT; TILE * TILE],
            };
            // Depth beyond which nothing can change the tile: its farthest pixel so far.
            let mut worst = f64::INFINITY;
            for (rank, &i) in self
                .tiles
                .of(band * self.tiles.across + tc)
                .iter()
                .enumerate()
            {
                let q = &self.prepared[i as usize];
                if q.z_min > worst {
                    break;
                }
                let c = (cols.0.max(q.cols.0) - cols.0, cols.1.min(q.cols.1) - cols.0);
                let r = (rows.0.max(q.rows.0) - rows.0, rows.1.min(q.rows.1) - rows.0);
                for (lr, &v) in vs.iter().enumerate().take(r.1).skip(r.0) {
                    let ray_row = q.row(v);
                    let (us, k) = (&tile_us[c.0..c.1], lr * TILE + c.0);
                    let (best, who, segs) =
                        (&mut buf.depth[k..], &mut buf.index[k..], &mut buf.seg[k..]);
                    if let (Shape::Plane, 0) = (&q.shape, rank) {
                        // The tile's first primitive (a plane, at depth minus infinity, sorts
                        // first) replaces nothing: every depth it sees is taken. A whole tile
                        // row at once, its columns beyond the image kept empty, so that the
                        // loop has a fixed length and vectorises.
                        let (a, oz) = (q.axes[0][2], q.origin[2]);
                        let (lanes, row) = (cols.1 - cols.0, lr * TILE);
                        let tile_row = &mut buf.depth[row..row + TILE];
                        for (j, (&u, d)) in tile_us.iter().zip(tile_row).enumerate() {
                            let t = -oz / (a * u + ray_row[2]);
                            let seen = j < lanes && t >= clip.0 && t <= clip.1;
                            *d = if seen { t } else { f64::INFINITY };
                        }
                        // The segment where it is not seen is mended below.
                        buf.index[row..row + TILE].fill(q.index);
                        buf.seg[row..row + TILE].fill(q.seg);
                    } else {
                        // A loop per kind of shape, so that the plane's and the box's
                        // branch-free tests vectorise.
                        let (o, index, seg) = (&q.origin, q.index, q.seg);
                        match q.shape {
                            // Only the direction's z matters: one multiply-add and a division.
                            Shape::Plane => {
                                let a = q.axes[0][2];
                                keep_nearer(us, (best, who, segs), (index, seg), clip.1, |u| {
                                    let t = -o[2] / (a * u + ray_row[2]);
                                    if t >= clip.0 {
                                        t
                                    } else {
                                        f64::INFINITY
                                    }
                                })
                            }
                            Shape::Box { half_extents: h } => {
                                keep_nearer(us, (best, who, segs), (index, seg), clip.1, |u| {
                                    shown(cuboid(o, &q.direction(u, &ray_row), &h), clip)
                                })
                            }
                            // Curved solids: branches reject most rays early.
                            _ => {
                                let pixels = us.iter().zip(best).zip(who).zip(segs);
                                for (((&u, d), i), s) in pixels {
                                    let t = q.visible(u, &ray_row, clip);
                                    if nearer(t, index, *d, *i, clip.1) {
                                        (*d, *i, *s) = (t, index, seg);
                                    }
                                }
                            }
                        }
                    }
                }
                // Pixels outside the image stay infinite and keep `worst` so: only tiles
                // within the image stop early.
                worst = buf
                    .depth
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, &d| if d > m { d } else { m });
                if rank == 0 && worst == f64::INFINITY {
                    // A first plane wrote its segment everywhere but missed some pixels
                    // (rare: the floor fills the cell's images). Mended apart: selecting the
                    // segment in its loop vectorises neither.
                    for (s, &d) in buf.seg.iter_mut().zip(&buf.depth) {
                        if d == f64::INFINITY {
                            *s = NO_HIT;
                        }
                    }
                }
            }
            let n = cols.1 - cols.0;
            for lr in 0..rows.1 - rows.0 {
                let (from, to) = (lr * TILE, lr * w + cols.0);
                let tile = (&buf.depth[from..from + TILE], &buf.seg[from..from + TILE]);
                // Whole tile rows apart: a fixed length unrolls and vectorises.
                if n == TILE {
                    self.write_back(tile, &mut depth[to..to + TILE], &mut seg[to..to + TILE]);
                } else {
                    self.write_back(tile, &mut depth[to..to + n], &mut seg[to..to + n]);
                }
            }
        }
    }

    /// Writes a tile row's depths (as f32, `far` where nothing is seen) and segments into
    /// the images' `depth` and `seg`, as many pixels as they hold.
    #[inline(always)]
    fn write_back(&self, (seen, segs): (&[f64], &[i32]), depth: &mut [f32], seg: &mut [i32]) {
        let far = self.camera.far as f32;
        // Depths and segments in separate loops: the depths' vectorises.
        for (d, &t) in depth.iter_mut().zip(seen) {
            *d = if t == f64::INFINITY { far } else { t as f32 };
        }
        seg.copy_from_slice(&segs[..seg.len()]);
    }
}

fn scene<'a>(camera: &'a Camera, primitives: &[Primitive]) -> Result<Scene<'a>> {
    camera.check()?;
    if primitives.len() >= u32::MAX as usize {
        return Err(GeometryError::range(
            "kinds",
            format!("must hold fewer than {} primitives", u32::MAX),
        ));
    }
    for (i, p) in primitives.iter().enumerate() {
        p.shape.check(i)?;
        check_coordinates("poses", p.pose.translation.vector.as_slice())?;
    }
    let mut prepared: Vec<Prepared> = primitives
        .iter()
        .enumerate()
        .filter_map(|(i, p)| narrow(prepare(p, i, camera), p, camera))
        .collect();
    prepared.sort_by(|a, b| a.z_min.total_cmp(&b.z_min).then(a.index.cmp(&b.index)));
    let tiles = bin(&prepared, camera);
    Ok(Scene {
        camera,
        prepared,
        tiles,
    })
}

/// Renders the depth and segmentation images of `primitives` seen by `camera`.
pub fn render(camera: &Camera, primitives: &[Primitive]) -> Result<Frame> {
    render_with(detect_simd(), camera, primitives)
}

fn render_with(simd: Simd, camera: &Camera, primitives: &[Primitive]) -> Result<Frame> {
    let scene = scene(camera, primitives)?;
    let (w, h) = (camera.width, camera.height);
    let mut depth = vec![0.0f32; w * h];
    let mut seg = vec![0i32; w * h];
    let band = TILE * w;
    if w * h < PAR_MIN_PIXELS {
        for (b, (d, s)) in depth.chunks_mut(band).zip(seg.chunks_mut(band)).enumerate() {
            scene.render_band(simd, b, d, s);
        }
    } else {
        depth
            .par_chunks_mut(band)
            .zip(seg.par_chunks_mut(band))
            .enumerate()
            .for_each(|(b, (d, s))| scene.render_band(simd, b, d, s));
    }
    Ok(Frame { depth, seg })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Lcg;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use std::f64::consts::{FRAC_PI_2, PI};

    /// 3 x 3 pixels; the centre pixel's ray runs straight down the optical axis.
    fn camera(pose: Isometry3<f64>) -> Camera {
        Camera {
            width: 3,
            height: 3,
            intrinsics: Intrinsics {
                fx: 10.0,
                fy: 10.0,
                cx: 1.5,
                cy: 1.5,
            },
            pose,
            near: 0.1,
            far: 10.0,
            pixel_offset: [0.5, 0.5],
        }
    }

    fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::translation(x, y, z)
    }

    fn prim(shape: Shape, pose: Isometry3<f64>, seg: i32) -> Primitive {
        Primitive { shape, pose, seg }
    }

    fn centre(frame: &Frame) -> (f32, i32) {
        (frame.depth[4], frame.seg[4])
    }

    fn close(depth: f32, want: f64) -> bool {
        (f64::from(depth) - want).abs() < 1e-6
    }

    #[test]
    fn a_sphere_straight_ahead_is_hit_at_its_near_surface() {
        let scene = [prim(Shape::Sphere { radius: 0.5 }, at(0.0, 0.0, 3.0), 7)];
        let f = render(&camera(Isometry3::identity()), &scene).unwrap();
        assert_eq!(centre(&f), (2.5, 7));
        // Pixel (0, 0)'s ray (-0.1, -0.1, 1) t meets the sphere where
        // 1.02 t^2 - 6 t + 8.75 = 0, at t = (3 - sqrt(9 - 8.925)) / 1.02.
        let t = (3.0 - 0.075f64.sqrt()) / 1.02;
        assert!((f64::from(f.depth[0]) - t).abs() < 1e-6, "{}", f.depth[0]);
    }

    #[test]
    fn a_capsule_ends_in_a_hemisphere_and_a_cylinder_in_a_flat_cap() {
        // Both along the optical axis, centred 3 m ahead: radius 0.2, cylinder part 1 m.
        let cam = camera(Isometry3::identity());
        let capsule = Shape::Capsule {
            radius: 0.2,
            half_height: 0.5,
        };
        let cylinder = Shape::Cylinder {
            radius: 0.2,
            half_height: 0.5,
        };
        let f = render(&cam, &[prim(capsule, at(0.0, 0.0, 3.0), 1)]).unwrap();
        assert!(close(f.depth[4], 2.3) && f.seg[4] == 1, "{f:?}");
        let f = render(&cam, &[prim(cylinder, at(0.0, 0.0, 3.0), 2)]).unwrap();
        assert!(close(f.depth[4], 2.5) && f.seg[4] == 2, "{f:?}");
        // Across the optical axis (local z along camera x), both show their round side.
        let across = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
        );
        for shape in [capsule, cylinder] {
            let f = render(&cam, &[prim(shape, across, 3)]).unwrap();
            assert!(close(f.depth[4], 2.8) && f.seg[4] == 3, "{f:?}");
        }
        // 0.1 m beyond the end of the cylindrical part only the capsule's cap remains, its
        // sphere of radius 0.2 met 0.1 m off its centre.
        let cam = Camera {
            pose: at(0.6, 0.0, 0.0),
            ..cam
        };
        let f = render(&cam, &[prim(capsule, across, 3)]).unwrap();
        assert!(close(f.depth[4], 3.0 - 0.03f64.sqrt()), "{f:?}");
        let f = render(&cam, &[prim(cylinder, across, 3)]).unwrap();
        assert_eq!(centre(&f), (10.0, NO_HIT));
    }

    #[test]
    fn a_turned_box_shows_the_face_across_the_ray() {
        // Half extents (0.3, 0.2, 0.1) turned a quarter about y: its x extent faces the camera.
        let pose = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 2.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
        );
        let boxed = Shape::Box {
            half_extents: [0.3, 0.2, 0.1],
        };
        let f = render(&camera(Isometry3::identity()), &[prim(boxed, pose, 4)]).unwrap();
        assert!(close(f.depth[4], 1.7) && f.seg[4] == 4, "{f:?}");
        // The face spans |x| <= 0.1, |y| <= 0.2. Pixel (0, 1) looks along (0, -0.1, 1) and
        // meets it at y = -0.17; pixel (0, 0), along (-0.1, -0.1, 1), passes it at
        // x = -0.17 and misses the box.
        assert!(close(f.depth[1], 1.7) && f.seg[1] == 4, "{f:?}");
        assert!(f.depth[0] == 10.0 && f.seg[0] == NO_HIT, "{f:?}");
    }

    #[test]
    fn a_plane_below_a_downward_camera_is_at_constant_depth() {
        // Straight down from 3 m (camera z is world -z): a fronto-parallel floor.
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let cam = camera(Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 3.0),
            down,
        ));
        let f = render(&cam, &[prim(Shape::Plane, Isometry3::identity(), 0)]).unwrap();
        for (&d, &s) in f.depth.iter().zip(&f.seg) {
            assert!(close(d, 3.0) && s == 0, "{f:?}");
        }
        // Tilted 45 degrees about world x: depth z where the ray (u, v, 1) z meets it.
        let tilt = Isometry3::rotation(Vector3::x() * (PI / 4.0));
        let f = render(&cam, &[prim(Shape::Plane, tilt, 0)]).unwrap();
        // In the world the ray is (u, -v, -1) z from (0.5, 0, 3); the plane is y = z.
        for row in 0..3 {
            let v = (row as f64 + 0.5 - 1.5) / 10.0;
            let z = 3.0 / (1.0 - v);
            assert!((f64::from(f.depth[row * 3 + 1]) - z).abs() < 1e-5);
        }
    }

    #[test]
    fn the_nearest_surface_wins_in_any_order() {
        let near = prim(Shape::Sphere { radius: 0.5 }, at(0.0, 0.0, 2.0), 1);
        let far = prim(
            Shape::Box {
                half_extents: [1.0; 3],
            },
            at(0.0, 0.0, 5.0),
            2,
        );
        let cam = camera(Isometry3::identity());
        let a = render(&cam, &[near, far]).unwrap();
        let b = render(&cam, &[far, near]).unwrap();
        assert_eq!(a, b);
        assert!(close(a.depth[4], 1.5) && a.seg[4] == 1, "{a:?}");
        // Coplanar faces tie: the lower index wins, whatever the order.
        let twin = Primitive { seg: 9, ..far };
        assert_eq!(centre(&render(&cam, &[far, twin]).unwrap()), (4.0, 2));
        assert_eq!(centre(&render(&cam, &[twin, far]).unwrap()), (4.0, 9));
    }

    #[test]
    fn nothing_hit_gives_far_and_no_segment() {
        let cam = camera(Isometry3::identity());
        let f = render(&cam, &[]).unwrap();
        assert!(f.depth.iter().all(|&d| d == 10.0) && f.seg.iter().all(|&s| s == NO_HIT));
        // Behind the camera, and beyond the far plane.
        let scene = [
            prim(Shape::Sphere { radius: 0.5 }, at(0.0, 0.0, -3.0), 1),
            prim(Shape::Sphere { radius: 0.5 }, at(0.0, 0.0, 10.6), 2),
        ];
        assert_eq!(render(&cam, &scene).unwrap(), f);
    }

    #[test]
    fn the_near_plane_cuts_solids_open() {
        let cam = camera(Isometry3::identity());
        // The camera inside a ball of radius 2 sees its far side; a surface nearer than
        // `near` is clipped and what lies behind it shows.
        let inside = [prim(
            Shape::Sphere { radius: 2.0 },
            Isometry3::identity(),
            1,
        )];
        let f = render(&cam, &inside).unwrap();
        assert!(close(f.depth[4], 2.0) && f.seg[4] == 1, "{f:?}");
        let scene = [
            prim(Shape::Plane, at(0.0, 0.0, 0.05), 1),
            prim(Shape::Plane, at(0.0, 0.0, 4.0), 2),
        ];
        assert_eq!(centre(&render(&cam, &scene).unwrap()), (4.0, 2));
    }

    fn random_scene(r: &mut Lcg, n: usize) -> Vec<Primitive> {
        (0..n)
            .map(|i| {
                let a = r.range(0.05, 0.6);
                let b = r.range(0.05, 0.6);
                let shape = match i % 5 {
                    0 if i == 0 => Shape::Plane,
                    0 | 1 => Shape::Box {
                        half_extents: [a, b, r.range(0.05, 0.6)],
                    },
                    2 => Shape::Sphere { radius: a },
                    3 => Shape::Capsule {
                        radius: a,
                        half_height: b,
                    },
                    _ => Shape::Cylinder {
                        radius: a,
                        half_height: b,
                    },
                };
                let axis = Vector3::new(r.range(-1.0, 1.0), r.range(-1.0, 1.0), r.range(-1.0, 1.0));
                let pose = Isometry3::from_parts(
                    Translation3::new(r.range(-2.0, 2.0), r.range(-1.5, 1.5), r.range(0.0, 7.0)),
                    UnitQuaternion::from_scaled_axis(axis * 2.0),
                );
                prim(shape, pose, i as i32)
            })
            .collect()
    }

    /// The oracle's index of pixels that see nothing.
    const NONE: u32 = u32::MAX;

    /// Every pixel against every primitive, no broadphase.
    fn brute_force(cam: &Camera, scene: &[Primitive]) -> Frame {
        let prepared: Vec<Prepared> = scene
            .iter()
            .enumerate()
            .map(|(i, p)| prepare(p, i, cam))
            .collect();
        let mut f = Frame::default();
        let k = &cam.intrinsics;
        for row in 0..cam.height {
            let v = (row as f64 + cam.pixel_offset[1]) / k.fy;
            for col in 0..cam.width {
                let u = (col as f64 + cam.pixel_offset[0]) / k.fx;
                let (mut t, mut i) = (f64::INFINITY, NONE);
                for q in &prepared {
                    let d = q.visible(u, &q.row(v), (cam.near, cam.far));
                    if nearer(d, q.index, t, i, cam.far) {
                        (t, i) = (d, q.index);
                    }
                }
                f.depth
                    .push(if i == NONE { cam.far as f32 } else { t as f32 });
                f.seg.push(if i == NONE {
                    NO_HIT
                } else {
                    scene[i as usize].seg
                });
            }
        }
        f
    }

    #[test]
    fn capsule_intervals_match_the_distance_to_the_axis_segment() {
        // Oracle: a point is inside the capsule when its distance to the segment
        // z in [-h, h] on the axis is at most the radius; the interval's ends must be where
        // that distance crosses the radius (and nothing in between lies outside).
        let (radius, half_height) = (0.3, 0.5);
        let shape = Shape::Capsule {
            radius,
            half_height,
        };
        let inside = |p: [f64; 3]| {
            let z = p[2].clamp(-half_height, half_height);
            (p[0] * p[0] + p[1] * p[1] + (p[2] - z) * (p[2] - z)).sqrt() - radius
        };
        let mut r = Lcg(7);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..4000 {
            let o = [r.range(-2.0, 2.0), r.range(-2.0, 2.0), r.range(-2.0, 2.0)];
            // Aimed near the capsule, so that both sides, both caps and misses all occur.
            let aim = [r.range(-0.4, 0.4), r.range(-0.4, 0.4), r.range(-0.9, 0.9)];
            let d = [aim[0] - o[0], aim[1] - o[1], aim[2] - o[2]];
            let at = |t: f64| [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            match shape.interval(&o, &d) {
                Some((t0, t1)) => {
                    hits += 1;
                    assert!(t0 <= t1);
                    assert!(inside(at(t0)).abs() < 1e-9, "entry off the surface");
                    assert!(inside(at(t1)).abs() < 1e-9, "exit off the surface");
                    for k in 1..16 {
                        let t = t0 + (t1 - t0) * k as f64 / 16.0;
                        assert!(inside(at(t)) <= 1e-9, "a gap inside the interval");
                    }
                    for t in [t0 - 1e-6, t1 + 1e-6] {
                        assert!(inside(at(t)) > 0.0, "the solid goes on beyond an end");
                    }
                }
                None => {
                    misses += 1;
                    let closest = (0..=4000)
                        .map(|k| inside(at(-1.0 + 3.0 * k as f64 / 4000.0)))
                        .fold(f64::INFINITY, f64::min);
                    assert!(closest > -1e-3, "a missed ray passes inside");
                }
            }
        }
        assert!(hits > 1000 && misses > 500, "{hits} hits, {misses} misses");
    }

    #[test]
    fn the_broadphase_changes_nothing() {
        let mut r = Lcg(42);
        let mut seeing = 0;
        for case in 0..60 {
            let scene = random_scene(&mut r, 1 + case % 12);
            let (w, h) = if case % 10 == 0 { (200, 170) } else { (37, 23) };
            let cam = Camera {
                width: w,
                height: h,
                intrinsics: Intrinsics {
                    fx: 0.8 * w as f64,
                    fy: 0.8 * w as f64,
                    cx: w as f64 / 2.0 + r.range(-3.0, 3.0),
                    cy: h as f64 / 2.0 + r.range(-3.0, 3.0),
                },
                pose: Isometry3::from_parts(
                    Translation3::new(r.range(-0.5, 0.5), r.range(-0.5, 0.5), r.range(-1.0, 0.5)),
                    UnitQuaternion::from_scaled_axis(Vector3::new(
                        r.range(-0.3, 0.3),
                        r.range(-0.3, 0.3),
                        r.range(-3.0, 3.0),
                    )),
                ),
                near: r.range(0.05, 1.0),
                far: r.range(3.0, 8.0),
                pixel_offset: [r.range(0.0, 1.0), r.range(0.0, 1.0)],
            };
            let fast = render(&cam, &scene).unwrap();
            assert_eq!(fast, brute_force(&cam, &scene), "case {case}");
            seeing += usize::from(fast.seg.iter().any(|&s| s != NO_HIT));
        }
        assert!(seeing > 50, "only {seeing} of 60 scenes are seen");
    }

    #[test]
    fn a_floor_slab_drawn_as_its_face_changes_nothing() {
        // Slabs far wider than the camera's reach, in front of it at depths about the far
        // plane, seen from either side, among random primitives: the render that draws
        // each slab as its face's plane equals the one that tests every pixel against it.
        let mut r = Lcg(11);
        let mut faces = 0;
        for case in 0..24 {
            let mut prims = random_scene(&mut r, 1 + case % 8);
            // Local z along the optical axis or against it, turned a little so the face
            // is oblique.
            let flip = if case % 2 == 0 { 0.0 } else { PI };
            let pose = Isometry3::from_parts(
                Translation3::new(0.0, 0.0, r.range(2.0, 9.0)),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), flip)
                    * UnitQuaternion::from_scaled_axis(Vector3::new(
                        r.range(-0.3, 0.3),
                        r.range(-0.3, 0.3),
                        r.range(-3.0, 3.0),
                    )),
            );
            let half_extents = [60.0, 60.0, r.range(0.01, 0.2)];
            let at = case % (prims.len() + 1);
            prims.insert(at, prim(Shape::Box { half_extents }, pose, 99));
            let cam = Camera {
                width: 41,
                height: 29,
                intrinsics: Intrinsics {
                    fx: 30.0,
                    fy: 30.0,
                    cx: 20.0 + r.range(-3.0, 3.0),
                    cy: 14.0 + r.range(-3.0, 3.0),
                },
                near: r.range(0.05, 1.0),
                far: r.range(3.0, 8.0),
                pixel_offset: [r.range(0.0, 1.0), r.range(0.0, 1.0)],
                ..camera(Isometry3::identity())
            };
            let built = scene(&cam, &prims).unwrap();
            faces += built
                .prepared
                .iter()
                .filter(|q| q.index as usize == at && matches!(q.shape, Shape::Plane))
                .count();
            assert_eq!(
                render(&cam, &prims).unwrap(),
                brute_force(&cam, &prims),
                "case {case}"
            );
        }
        assert!(faces > 12, "only {faces} of 24 slabs drawn as a face");
    }

    #[test]
    fn every_vector_variant_renders_the_baseline_image() {
        let mut r = Lcg(5);
        for case in 0..12 {
            let scene = random_scene(&mut r, 4 + case);
            let cam = Camera {
                width: 83,
                height: 61,
                intrinsics: Intrinsics {
                    fx: 60.0,
                    fy: 60.0,
                    cx: 41.0 + r.range(-3.0, 3.0),
                    cy: 30.0 + r.range(-3.0, 3.0),
                },
                pixel_offset: [r.range(0.0, 1.0), r.range(0.0, 1.0)],
                ..camera(Isometry3::identity())
            };
            let want = render_with(Simd::Scalar, &cam, &scene).unwrap();
            for simd in crate::simd::available_simd() {
                assert_eq!(
                    render_with(simd, &cam, &scene).unwrap(),
                    want,
                    "{simd:?}, case {case}"
                );
            }
        }
    }

    #[test]
    fn large_images_split_across_threads_give_the_serial_answer() {
        let mut r = Lcg(7);
        let scene = random_scene(&mut r, 30);
        let cam = Camera {
            width: 640,
            height: 480,
            intrinsics: Intrinsics {
                fx: 415.0,
                fy: 415.0,
                cx: 320.0,
                cy: 240.0,
            },
            ..camera(Isometry3::identity())
        };
        let par = render(&cam, &scene).unwrap();
        let tiled = super::scene(&cam, &scene).unwrap();
        let mut serial = Frame {
            depth: vec![0.0; 640 * 480],
            seg: vec![0; 640 * 480],
        };
        let band = TILE * 640;
        let bands = serial
            .depth
            .chunks_mut(band)
            .zip(serial.seg.chunks_mut(band));
        for (b, (d, s)) in bands.enumerate() {
            tiled.render_band(Simd::Scalar, b, d, s);
        }
        assert_eq!(par, serial);
        assert!(par.seg.iter().filter(|&&s| s != NO_HIT).count() > 10_000);
    }

    #[test]
    fn bad_arguments_are_named() {
        let good = camera(Isometry3::identity());
        let ball = [prim(Shape::Sphere { radius: 1.0 }, at(0.0, 0.0, 3.0), 0)];
        let err = |cam: Camera, scene: &[Primitive]| render(&cam, scene).unwrap_err().to_string();
        assert!(err(Camera { width: 0, ..good }, &ball).starts_with("width"));
        assert!(err(Camera { height: 0, ..good }, &ball).starts_with("height"));
        let k = Intrinsics {
            fy: -1.0,
            ..good.intrinsics
        };
        assert!(err(
            Camera {
                intrinsics: k,
                ..good
            },
            &ball
        )
        .starts_with("intrinsics"));
        let k = Intrinsics {
            cx: f64::NAN,
            ..good.intrinsics
        };
        assert!(err(
            Camera {
                intrinsics: k,
                ..good
            },
            &ball
        )
        .starts_with("intrinsics"));
        assert!(err(Camera { near: 0.0, ..good }, &ball).starts_with("near"));
        assert!(err(Camera { far: 0.05, ..good }, &ball).starts_with("far"));
        assert!(err(
            Camera {
                far: f64::INFINITY,
                ..good
            },
            &ball
        )
        .starts_with("far"));
        let offset = [f64::NAN, 0.0];
        assert!(err(
            Camera {
                pixel_offset: offset,
                ..good
            },
            &ball
        )
        .starts_with("pixel_offset"));
        for shape in [
            Shape::Sphere { radius: 0.0 },
            Shape::Box {
                half_extents: [1.0, -1.0, 1.0],
            },
            Shape::Capsule {
                radius: 0.1,
                half_height: f64::NAN,
            },
            Shape::Cylinder {
                radius: f64::INFINITY,
                half_height: 1.0,
            },
        ] {
            let e = err(good, &[ball[0], prim(shape, at(0.0, 0.0, 3.0), 1)]);
            assert!(e.starts_with("params") && e.contains("primitive 1"), "{e}");
        }
        let e = err(good, &[prim(Shape::Plane, at(0.0, 0.0, 1e200), 0)]);
        assert!(e.starts_with("poses"), "{e}");
    }
}
