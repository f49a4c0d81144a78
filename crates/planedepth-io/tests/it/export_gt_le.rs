//! `export-gt`'s fast path: projecting velodyne points straight into `.npy` bytes
//! (`le::velodyne_depth_le_with` + `velodyne_clear_le`) gives exactly the bytes of
//! encoding `velodyne_depth_map_with`'s map, frame after frame with reused buffers.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::kitti::{velodyne_depth_map_with, VeloProjection, VeloScratch};
use planedepth_io::le::{velodyne_clear_le, velodyne_depth_le_with, LeDepthScratch};
use planedepth_io::npy::{encode_f32, f32_header};

/// A pinhole looking along the velodyne x axis: u = cx − fx·y/x, v = cy − fy·z/x.
fn proj(w: usize, h: usize) -> VeloProjection {
    let (fx, cx, cy) = (0.8 * w as f64, w as f64 / 2.0, h as f64 / 2.0);
    VeloProjection {
        p: [
            [cx, -fx, 0.0, 0.0],
            [cy, 0.0, -fx, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ],
        width: w,
        height: h,
    }
}

/// A projection that ignores x (z = 1), so that points with x = +inf, 0 and −0 land too.
fn flat(w: usize, h: usize) -> VeloProjection {
    let (f, cx, cy) = (w as f64 / 2.0, w as f64 / 2.0, h as f64 / 2.0);
    VeloProjection {
        p: [[0.0, -f, 0.0, cx], [0.0, 0.0, -f, cy], [0.0, 0.0, 0.0, 1.0]],
        width: w,
        height: h,
    }
}

/// Points in view (many on few pixels, so they collide), behind, at x = ±0, NaN, inf.
fn points(seed: u64, n: usize) -> Vec<[f32; 4]> {
    let mut s = seed;
    let mut next = move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 33) as f32 / (1u64 << 31) as f32
    };
    (0..n)
        .map(|i| match i % 10 {
            0 => [-1.0 - 5.0 * next(), next(), next(), 0.0],
            1 => [0.0, 0.0, 0.0, 0.0],
            2 => [-0.0, 0.1, 0.1, 0.0],
            3 => [f32::NAN, 0.0, 0.0, 0.0],
            4 => [f32::INFINITY, 0.5, 0.5, 0.0],
            _ => {
                let x = 1.0 + 60.0 * next();
                // Quantised directions so that points share pixels.
                let (y, z) = (
                    (next() * 8.0).floor() / 8.0 - 0.5,
                    (next() * 6.0).floor() / 6.0 - 0.5,
                );
                [x, y * x, z * x * 0.6, next()]
            }
        })
        .collect()
}

#[test]
fn le_bytes_equal_the_encoded_map_across_frames() {
    let (mut fast, mut plain) = (LeDepthScratch::default(), VeloScratch::default());
    let mut npy: Vec<u8> = Vec::new();
    let mut map = Vec::new();
    let frames = [
        (40, 30, 900),
        (40, 30, 400),
        (50, 20, 2000),
        (40, 30, 0),
        (40, 30, 3000),
    ];
    for (f, &(w, h, n)) in frames.iter().enumerate() {
        let p = if f == 1 { flat(w, h) } else { proj(w, h) };
        let pts = points(f as u64 + 1, n);
        velodyne_depth_map_with(&p, pts.iter().copied(), &mut plain, &mut map);
        let want = encode_f32(&[h, w], &map).unwrap();
        let header = f32_header(&[h, w]).unwrap();
        let hl = header.len();
        if npy.len() != want.len() {
            npy = header.clone();
            npy.resize(want.len(), 0);
        }
        npy[..hl].copy_from_slice(&header);
        velodyne_depth_le_with(&p, pts.iter().copied(), &mut fast, &mut npy[hl..]).unwrap();
        assert_eq!(npy, want, "frame {f}");
        let touched: Vec<usize> = fast.touched().collect();
        assert!(touched.iter().all(|&i| i < w * h));
        if f == 1 {
            // x = +inf alone on a pixel gives 0; x = -0 is kept with its sign.
            assert!(map.iter().any(|v| v.to_bits() == 0x8000_0000));
        }
        if n > 100 && f != 1 {
            assert!(
                map.iter().filter(|&&v| v > 0.0).count() > 20,
                "frame {f} is not trivial"
            );
            // Collisions happened: more hits than distinct pixels.
            let mut u = touched.clone();
            u.sort_unstable();
            u.dedup();
            assert!(u.len() < touched.len());
        }
        velodyne_clear_le(&mut fast, &mut npy[hl..]);
        assert!(
            npy[hl..].iter().all(|&b| b == 0),
            "frame {f}: body not cleared"
        );
        assert_eq!(fast.touched().count(), 0);
    }
    // A body of the wrong size is an error and nothing is written.
    let mut small = vec![0u8; 12];
    assert!(velodyne_depth_le_with(&proj(4, 4), points(9, 50), &mut fast, &mut small).is_err());
    assert!(small.iter().all(|&b| b == 0));
}
