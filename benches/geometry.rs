//! Criterion benchmarks of the geometry kernels at 2k / 20k / 100k points on a synthetic
//! depth-camera-like cell (floor, table, two arms, a person), as the env will feed them.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mldenv::dbscan::dbscan;
use mldenv::features::{obstacle_features, FeatureInput, FeatureParams};
use mldenv::frames::{isometry_from_pose, transform_points};
use mldenv::nearest::nearest_points;
use mldenv::reward::{piecewise_reward_batch, RewardParams};
use mldenv::sampling::sample_links;
use std::hint::black_box;

const SIZES: [usize; 3] = [2_000, 20_000, 100_000];

/// A small deterministic generator, so every run benchmarks the same cloud.
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Points on the surfaces a camera above the cell sees: a 4 x 4 m floor (40%), a table top
/// (25%), two arms as capsule surfaces (20%) and a standing person (15%).
fn scene(n: usize, seed: u64) -> Vec<f64> {
    let mut r = Lcg(seed);
    let mut out = Vec::with_capacity(3 * n);
    for i in 0..n {
        let u = i as f64 / n as f64;
        let p = if u < 0.40 {
            [r.range(-2.0, 2.0), r.range(-2.0, 2.0), 0.0]
        } else if u < 0.65 {
            [r.range(-0.6, 0.6), r.range(-0.4, 0.4), 0.75]
        } else if u < 0.85 {
            let side = if r.unit() < 0.5 { -1.0 } else { 1.0 };
            let t = r.unit();
            let a = r.range(0.0, std::f64::consts::TAU);
            [
                side * (1.0 - 0.5 * t) + 0.075 * a.cos(),
                0.075 * a.sin(),
                0.8 + 0.6 * t,
            ]
        } else {
            let a = r.range(0.0, std::f64::consts::TAU);
            let z = r.range(0.0, 1.75);
            let radius = if z > 1.5 { 0.1 } else { 0.18 };
            [0.3 + radius * a.cos(), 1.2 + radius * a.sin(), z]
        };
        out.extend_from_slice(&p);
    }
    out
}

fn bench_dbscan(c: &mut Criterion) {
    let mut g = c.benchmark_group("dbscan");
    g.sample_size(10);
    for &n in &SIZES {
        let pts = scene(n, 7);
        g.throughput(Throughput::Elements(n as u64));
        for eps in [0.05, 0.2] {
            g.bench_with_input(BenchmarkId::new(format!("eps{eps}"), n), &pts, |b, p| {
                b.iter(|| dbscan(black_box(p), eps, 5).unwrap())
            });
        }
    }
    g.finish();
}

fn bench_nearest(c: &mut Criterion) {
    let mut g = c.benchmark_group("nearest_points_4_queries");
    let queries = [0.0, 0.0, 1.0, 0.5, 0.2, 1.2, 0.9, 0.1, 1.0, 1.1, 0.0, 0.8];
    for &n in &SIZES {
        let pts = scene(n, 11);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &pts, |b, p| {
            b.iter(|| nearest_points(black_box(p), &queries).unwrap())
        });
    }
    g.finish();
}

fn bench_transform(c: &mut Criterion) {
    let mut g = c.benchmark_group("transform_points");
    let iso = isometry_from_pose([1.0, -0.5, 0.3], [0.1, 0.2, 0.3, 0.9]).unwrap();
    for &n in &SIZES {
        let pts = scene(n, 13);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &pts, |b, p| {
            b.iter(|| transform_points(&iso, black_box(p)).unwrap())
        });
    }
    g.finish();
}

fn bench_features(c: &mut Criterion) {
    let mut g = c.benchmark_group("obstacle_features");
    let links = sample_links(
        &[1.0, 0.0, 0.8, 0.6, 0.0, 1.2],
        &[0.6, 0.0, 1.2, 0.2, 0.1, 1.0],
        100,
    )
    .unwrap();
    for &n in &SIZES {
        let pts = scene(n, 17);
        let labels = dbscan(&pts, 0.2, 5).unwrap();
        let inp = FeatureInput {
            joints: [
                [-1.0, 0.0, 0.9],
                [-0.5, 0.1, 1.3],
                [-0.1, 0.1, 1.0],
                [0.0, 0.0, 0.9],
            ],
            world_to_base: isometry_from_pose([-1.0, 0.0, 0.8], [0.0, 0.0, 0.0, 1.0])
                .unwrap()
                .inverse(),
            cloud: &pts,
            labels: &labels,
            mate_links: &links,
            samples_per_link: 100,
        };
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &inp, |b, inp| {
            b.iter(|| obstacle_features(black_box(inp), &FeatureParams::default()).unwrap())
        });
    }
    g.finish();
}

fn bench_reward(c: &mut Criterion) {
    let mut r = Lcg(5);
    let goals: Vec<f64> = (0..1024).map(|_| r.range(0.0, 2.0)).collect();
    let dists: Vec<[f64; 4]> = (0..1024)
        .map(|_| [r.unit(), r.unit(), r.unit(), r.unit()])
        .collect();
    c.bench_function("piecewise_reward_batch_1024", |b| {
        b.iter(|| {
            piecewise_reward_batch(black_box(&goals), &dists, &RewardParams::default()).unwrap()
        })
    });
}

criterion_group!(
    benches,
    bench_dbscan,
    bench_nearest,
    bench_transform,
    bench_features,
    bench_reward
);
criterion_main!(benches);
