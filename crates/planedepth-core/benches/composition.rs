//! Composition of 63 planes (49 vertical + 14 ground): the official rule at 640×192 and
//! 1280×384 (plane maps and row-constant planes), and the paper's density rule, pruned vs
//! naive, at widths 640 and 1280 on 8 rows spread over the full image height (its per-pixel
//! cost does not depend on the image size; the naive rule needs ~N² exps per pixel and would
//! take minutes per full frame here).
//! Throughput is reported in pixels/s (criterion "elem/s").
//!
//! `cargo bench -p planedepth-core --bench composition -- --warm-up-time 1 --measurement-time 3`
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use planedepth_core::mixture::{
    compose_density, compose_density_naive, compose_official, compose_official_rows,
};
use planedepth_core::planes::{plane_maps, plane_rows, PlaneMaps, PlaneSet};
use planedepth_core::rectify::CropGrid;

struct Inputs {
    maps: PlaneMaps,
    logits: Vec<f32>,
    sigma: Vec<f32>,
}

/// Random inputs; `peaked` adds a dominant plane per pixel and uses small σ (what a trained
/// network produces), otherwise logits ~ U(−4, 4) and σ ~ U(0.01, 1) (the pruning worst case).
fn inputs(w: usize, h: usize, peaked: bool) -> Inputs {
    let maps = plane_maps(&PlaneSet::default(), &[], &CropGrid::full(w, h)).unwrap();
    let hw = w * h;
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 40) as f32) / (1u64 << 24) as f32
    };
    let mut logits: Vec<f32> = (0..63 * hw).map(|_| (next() - 0.5) * 8.0).collect();
    let sigma: Vec<f32> = if peaked {
        (0..63 * hw).map(|_| 0.01 + next() * 0.1).collect()
    } else {
        (0..63 * hw).map(|_| 0.01 + next() * 0.99).collect()
    };
    if peaked {
        for p in 0..hw {
            logits[((p / 7) % 63) * hw + p] += 10.0;
        }
    }
    Inputs {
        maps,
        logits,
        sigma,
    }
}

fn official(c: &mut Criterion) {
    let mut g = c.benchmark_group("official");
    g.sample_size(10);
    for &(w, h) in &[(640usize, 192usize), (1280, 384)] {
        let x = inputs(w, h, true);
        g.throughput(Throughput::Elements((w * h) as u64));
        g.bench_function(BenchmarkId::new("maps", format!("{w}x{h}")), |b| {
            b.iter(|| compose_official(&x.logits, &x.sigma, &x.maps, 49).unwrap())
        });
        let rows = plane_rows(&PlaneSet::default(), &[], &CropGrid::full(w, h)).unwrap();
        g.bench_function(BenchmarkId::new("rows", format!("{w}x{h}")), |b| {
            b.iter(|| compose_official_rows(&x.logits, &x.sigma, &rows, 49).unwrap())
        });
    }
    g.finish();
}

fn density(c: &mut Criterion) {
    let mut g = c.benchmark_group("density");
    g.sample_size(10);
    for &w in &[640usize, 1280] {
        for (name, peaked) in [("peaked", true), ("uniform", false)] {
            // 8 rows spread over the whole image height (gy from -1 to 1), so the per-pixel
            // work (49 planes above the horizon, 63 below) is that of the full W×(W·0.3) frame
            let h = 8usize;
            let x = inputs(w, h, peaked);
            g.throughput(Throughput::Elements((w * h) as u64));
            let id = format!("{w}x{}/{name}", w * 3 / 10);
            g.bench_function(BenchmarkId::new("pruned", &id), |b| {
                b.iter(|| compose_density(&x.logits, &x.sigma, &x.maps, 49).unwrap())
            });
            g.bench_function(BenchmarkId::new("naive", &id), |b| {
                b.iter(|| compose_density_naive(&x.logits, &x.sigma, &x.maps, 49).unwrap())
            });
            let a = compose_density(&x.logits, &x.sigma, &x.maps, 49).unwrap();
            let n = compose_density_naive(&x.logits, &x.sigma, &x.maps, 49).unwrap();
            println!("density {id}: pruned output identical to naive: {}", a == n);
        }
    }
    g.finish();
}

criterion_group!(benches, official, density);
criterion_main!(benches, micro_g);

fn micro(c: &mut Criterion) {
    let xs: Vec<f32> = (0..1_000_000).map(|i| -(i as f32) * 1e-5).collect();
    let mut out = vec![0f32; xs.len()];
    let mut g = c.benchmark_group("micro");
    g.throughput(Throughput::Elements(xs.len() as u64));
    g.bench_function("exp_neg", |b| {
        b.iter(|| {
            for (o, &x) in out.iter_mut().zip(&xs) {
                *o = planedepth_core::mixture::exp_neg(x);
            }
            criterion::black_box(&out);
        })
    });
    g.bench_function("std_exp", |b| {
        b.iter(|| {
            for (o, &x) in out.iter_mut().zip(&xs) {
                *o = x.exp();
            }
            criterion::black_box(&out);
        })
    });
    g.finish();
}
criterion_group!(micro_g, micro);
