//! Criterion benchmarks of the ray-cast depth camera on the cell as `mldenv.raycam` sees
//! it: the floor, the table, two stands, two arms of capsules, two open boxes and a
//! person, from the default overhead camera (4 m up, 60 degree vertical field of view) at
//! 160 x 120, 320 x 240 and 640 x 480.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mldenv::deproject::Intrinsics;
use mldenv::render::{render, Camera, Primitive, Shape};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;
use std::hint::black_box;

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

/// A capsule of `radius` from `a` to `b`.
fn capsule(a: [f64; 3], b: [f64; 3], radius: f64, seg: i32) -> Primitive {
    let (a, b) = (Point3::from(a), Point3::from(b));
    let axis = b - a;
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
    Primitive {
        shape: Shape::Capsule {
            radius,
            half_height: axis.norm() / 2.0,
        },
        pose: Isometry3::from_parts(Translation3::from(nalgebra::center(&a, &b)), rotation),
        seg,
    }
}

fn solid(shape: Shape, pose: Isometry3<f64>, seg: i32) -> Primitive {
    Primitive { shape, pose, seg }
}

fn open_box(x: f64, y: f64, seg: i32) -> Vec<Primitive> {
    let walls = [
        ([0.2, 0.15, 0.005], [0.0, 0.0, 0.005]),
        ([0.005, 0.15, 0.125], [0.195, 0.0, 0.125]),
        ([0.005, 0.15, 0.125], [-0.195, 0.0, 0.125]),
        ([0.2, 0.005, 0.125], [0.0, 0.145, 0.125]),
        ([0.2, 0.005, 0.125], [0.0, -0.145, 0.125]),
    ];
    walls
        .iter()
        .map(|&(h, c)| {
            solid(
                Shape::Box { half_extents: h },
                at(x + c[0], y + c[1], c[2]),
                seg,
            )
        })
        .collect()
}

/// An arm on its stand at `x`, reaching towards the table (`s` = +1 on the -x side).
fn arm(x: f64, s: f64, seg: i32) -> Vec<Primitive> {
    let p = |dx: f64, y: f64, z: f64| [x + s * dx, y, z];
    vec![
        solid(
            Shape::Cylinder {
                radius: 0.2,
                half_height: 0.375,
            },
            at(x, 0.0, 0.375),
            seg - 1,
        ),
        solid(
            Shape::Cylinder {
                radius: 0.09,
                half_height: 0.04,
            },
            at(x, 0.0, 0.79),
            seg,
        ),
        capsule(p(0.0, 0.0, 0.877), p(0.0, 0.22, 0.877), 0.075, seg),
        capsule(p(0.0, 0.22, 0.877), p(0.4, 0.22, 1.3), 0.075, seg),
        capsule(p(0.4, 0.05, 1.3), p(0.8, 0.05, 1.0), 0.06, seg),
        capsule(p(0.8, 0.05, 1.0), p(0.8, 0.165, 1.0), 0.05, seg),
        capsule(p(0.8, 0.165, 1.0), p(0.8, 0.165, 0.885), 0.05, seg),
        capsule(p(0.8, 0.165, 0.885), p(0.8, 0.257, 0.885), 0.045, seg),
    ]
}

fn cell() -> Vec<Primitive> {
    let mut scene = vec![
        solid(Shape::Plane, Isometry3::identity(), 0),
        solid(
            Shape::Box {
                half_extents: [0.6, 0.4, 0.02],
            },
            at(0.0, 0.0, 0.73),
            1,
        ),
    ];
    for (x, y) in [(-0.55, -0.35), (-0.55, 0.35), (0.55, -0.35), (0.55, 0.35)] {
        scene.push(solid(
            Shape::Box {
                half_extents: [0.025, 0.025, 0.355],
            },
            at(x, y, 0.355),
            1,
        ));
    }
    scene.extend(arm(-1.0, 1.0, 3));
    scene.extend(arm(1.0, -1.0, 5));
    scene.extend(open_box(-0.55, -0.75, 6));
    scene.extend(open_box(1.05, 0.95, 7));
    // The person of mldenv.human.BODY, at (-0.6, -1.4).
    let (px, py) = (-0.6, -1.4);
    for (a, b, r) in [
        ([0.0, 0.1, 0.07], [0.0, 0.1, 0.85], 0.07),
        ([0.0, -0.1, 0.07], [0.0, -0.1, 0.85], 0.07),
        ([0.0, 0.0, 0.95], [0.0, 0.0, 1.40], 0.17),
        ([0.0, 0.0, 1.60], [0.0, 0.0, 1.65], 0.10),
        ([0.0, 0.24, 0.85], [0.0, 0.24, 1.40], 0.05),
        ([0.0, -0.24, 0.85], [0.0, -0.24, 1.40], 0.05),
    ] {
        let shift = |p: [f64; 3]| [p[0] + px, p[1] + py, p[2]];
        scene.push(capsule(shift(a), shift(b), r, 8));
    }
    scene
}

/// The default overhead camera of `mldenv.camera.CameraConfig` at `width x height`.
fn overhead(width: usize, height: usize) -> Camera {
    let f = height as f64 / (2.0 * (PI / 6.0).tan());
    Camera {
        width,
        height,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        },
        // Looking straight down with image up along world +y: camera z is world -z.
        pose: Isometry3::from_parts(
            Translation3::new(-0.2, -0.6, 4.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
        ),
        near: 0.1,
        far: 5.0,
        pixel_offset: [0.5, 0.5],
    }
}

fn bench_render(c: &mut Criterion) {
    let mut g = c.benchmark_group("render_cell");
    let scene = cell();
    for (w, h) in [(160, 120), (320, 240), (640, 480)] {
        let cam = overhead(w, h);
        g.throughput(Throughput::Elements((w * h) as u64));
        g.bench_with_input(
            BenchmarkId::from_parameter(format!("{w}x{h}")),
            &cam,
            |b, cam| b.iter(|| render(black_box(cam), &scene).unwrap()),
        );
    }
    g.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
