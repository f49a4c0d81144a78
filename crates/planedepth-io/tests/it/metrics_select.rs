//! The fast ground-truth mask selection of the Eigen evaluation (`metrics::ValidBits`,
//! `Pixels::select_valid`) and row windows (`LeF32Rows`) give exactly the plain results.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::metrics::{
    eigen_crop, evaluate_image, evaluate_pixels_with, valid_bits, Crop, EvalOptions, EvalScratch,
    ImageRef, Pixels, PredKind,
};
use planedepth_io::le::{LeF32, LeF32Rows};

/// xorshift64*: deterministic test bits.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

const BOUNDS: [(f64, f64); 7] = [
    (1e-3, 80.0),
    (0.0, 80.0),
    (0.1, 0.1 + 1e-12),
    (0.0, 1e300),
    (5.0, 5.000001),
    (1e-45, 3e38),
    (3.5e38, 1e39),
];

/// Special values and the f32 neighbours of both bounds.
fn edge_values(min: f64, max: f64) -> Vec<f32> {
    let mut v = vec![
        0.0,
        -0.0,
        -1.0,
        f32::NAN,
        -f32::NAN,
        f32::from_bits(0x7fc0_0001),
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::MIN_POSITIVE,
        f32::from_bits(1),
        f32::MAX,
        1.0,
        79.99999,
        80.0,
    ];
    for b in [min as f32, max as f32] {
        for d in -3i64..=3 {
            let bits = (b.to_bits() as i64 + d).clamp(0, u32::MAX as i64) as u32;
            v.push(f32::from_bits(bits));
        }
    }
    v
}

#[test]
fn valid_bits_agree_with_the_float_compare() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for (min, max) in BOUNDS {
        let vb = valid_bits(min, max).unwrap();
        let check = |v: f32| {
            let want = (v as f64 > min) & ((v as f64) < max);
            assert_eq!(
                vb.contains(v),
                want,
                "{v:e} ({:#x}) in ({min}, {max})",
                v.to_bits()
            );
        };
        edge_values(min, max).into_iter().for_each(check);
        for _ in 0..200_000 {
            check(f32::from_bits(rng.next() as u32));
            // Also values near the interesting range.
            check((min as f32) * (1.0 + (rng.next() % 1000) as f32 * 1e-7));
        }
    }
    assert!(valid_bits(-1.0, 80.0).is_none());
    assert!(valid_bits(0.0, f64::INFINITY).is_none());
    // 80 < v < 80.000001: no f32 there except the neighbours above 80.
    let vb = valid_bits(80.0, 80.0 + 1e-9).unwrap();
    assert!(!vb.contains(80.0) && !vb.contains(f32::from_bits(80f32.to_bits() + 1)));
}

#[test]
fn select_valid_matches_select_on_every_storage() {
    let mut rng = Rng(7);
    for (min, max) in BOUNDS {
        let vb = valid_bits(min, max).unwrap();
        let edges = edge_values(min, max);
        for len in [0usize, 1, 15, 16, 17, 33, 64, 100] {
            let vals: Vec<f32> = (0..len)
                .map(|_| match rng.next() % 4 {
                    0 => edges[(rng.next() as usize) % edges.len()],
                    1 => 0.0,
                    2 => f32::from_bits(rng.next() as u32),
                    _ => (rng.next() % 10_000) as f32 * 0.01,
                })
                .collect();
            let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
            let (start, end) = (len / 5, len - len / 7);
            let mut want = vec![0usize; len + 2];
            let n = vals.select(start, end, |v| vb.contains(v), &mut want);
            assert_eq!(
                n,
                (start..end)
                    .filter(|&i| (vals[i] as f64 > min) & ((vals[i] as f64) < max))
                    .count()
            );
            let rows = LeF32Rows {
                bytes: &bytes[4 * start..],
                first: start,
                count: len,
            };
            for got_n in [
                vals.as_slice()
                    .select_valid(start, end, &vb, &mut vec![0; len + 2]),
                LeF32(&bytes).select_valid(start, end, &vb, &mut vec![0; len + 2]),
                rows.select_valid(start, end, &vb, &mut vec![0; len + 2]),
            ] {
                assert_eq!(got_n, n);
            }
            let mut got = vec![0usize; len + 2];
            let k = LeF32(&bytes).select_valid(start, end, &vb, &mut got);
            assert_eq!(got[..k], want[..n]);
            let k = rows.select_valid(start, end, &vb, &mut got);
            assert_eq!(got[..k], want[..n]);
            let k = vals.as_slice().select_valid(start, end, &vb, &mut got);
            assert_eq!(got[..k], want[..n]);
        }
    }
}

#[test]
fn row_windows_give_the_full_results() {
    // 37x61 GT with 30 % valid pixels, 29x70 disparity; windows hold only the rows the
    // Eigen crop (GT) and its resize taps (prediction) use.
    let (gw, gh, pw, ph) = (61usize, 37usize, 70usize, 29usize);
    let mut rng = Rng(11);
    let gt: Vec<f32> = (0..gw * gh)
        .map(|_| {
            if rng.next() % 10 < 3 {
                1.0 + (rng.next() % 7000) as f32 * 0.01
            } else {
                0.0
            }
        })
        .collect();
    let pred: Vec<f32> = (0..pw * ph).map(|i| 5.0 + (i % 13) as f32).collect();
    let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let (gb, pb) = (bytes(&gt), bytes(&pred));
    let (r0, r1, _, _) = eigen_crop(gh, gw);
    let yt = planedepth_core::resize::axis_taps(ph, gh);
    let (y0, y1) = (yt[r0].0, yt[r1 - 1].1 + 1);
    let o = EvalOptions {
        pred_kind: PredKind::Disparity,
        crop: Crop::Eigen,
        ..EvalOptions::default()
    };
    let full = evaluate_image(
        ImageRef {
            data: &gt,
            width: gw,
            height: gh,
        },
        ImageRef {
            data: &pred,
            width: pw,
            height: ph,
        },
        &o,
        "x",
    )
    .unwrap();
    let g = LeF32Rows {
        bytes: &gb[4 * r0 * gw..4 * r1 * gw],
        first: r0 * gw,
        count: gw * gh,
    };
    let p = LeF32Rows {
        bytes: &pb[4 * y0 * pw..4 * y1 * pw],
        first: y0 * pw,
        count: pw * ph,
    };
    let mut s = EvalScratch::default();
    let win = evaluate_pixels_with((&g, gw, gh), (&p, pw, ph), &o, "x", &mut s).unwrap();
    assert_eq!(full, win);
    assert!(full.n_pixels > 100);
}

#[test]
fn byte_view_matches_decoded_values() {
    // A sparse 6x9 GT (every third pixel valid) and a 4x7 disparity: evaluating straight
    // on little-endian bytes gives exactly the slice result, for both crops.
    let gt: Vec<f32> = (0..54)
        .map(|i| if i % 3 == 0 { 2.0 + i as f32 } else { 0.0 })
        .collect();
    let pred: Vec<f32> = (0..28).map(|i| 1.0 + 0.25 * i as f32).collect();
    let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let (gb, pb) = (bytes(&gt), bytes(&pred));
    for crop in [Crop::Eigen, Crop::None] {
        let o = EvalOptions {
            crop,
            pred_kind: PredKind::Disparity,
            ..EvalOptions::default()
        };
        let a = evaluate_image(
            ImageRef::new(&gt, 9, 6),
            ImageRef::new(&pred, 7, 4),
            &o,
            "x",
        )
        .unwrap();
        let mut s = EvalScratch::default();
        let b = evaluate_pixels_with((&LeF32(&gb), 9, 6), (&LeF32(&pb), 7, 4), &o, "x", &mut s)
            .unwrap();
        assert_eq!(a, b);
        assert!(a.n_pixels > 0);
    }
}
