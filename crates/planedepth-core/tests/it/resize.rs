//! `resize_bilinear` against `cv2.resize(..., INTER_LINEAR)` values (OpenCV 5.1, float32)
//! and analytic cases.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::resize::{axis_taps, resize_bilinear, sample_bilinear};

fn close(got: &[f32], want: &[f32], rel: f32) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= rel * w.abs().max(1.0),
            "index {i}: got {g}, want {w}"
        );
    }
}

fn pow15() -> Vec<f32> {
    (0..12).map(|i| (i as f32).powf(1.5)).collect()
}

#[test]
fn matches_cv2_upsample_3x4_to_5x7() {
    // cv2.resize(np.arange(12, dtype=np.float32).reshape(3, 4) ** 1.5, (7, 5))
    let want = [
        0.0, 0.35714287, 0.9285714, 1.9142135, 2.9975502, 4.3505363, 5.1961527, 3.2, 3.8686202,
        4.9384117, 6.3239837, 7.7865434, 9.472237, 10.525795, 8.0, 9.135836, 10.953173, 12.938639,
        14.970033, 17.154787, 18.520258, 16.776451, 18.167767, 20.393873, 22.76229, 25.16997,
        27.71019, 29.297827, 22.627417, 24.189054, 26.687672, 29.311388, 31.969925, 34.747124,
        36.482872,
    ];
    close(&resize_bilinear(&pow15(), 4, 3, 7, 5).unwrap(), &want, 3e-7);
}

#[test]
fn matches_cv2_downsample_3x4_to_2x3() {
    let want = [2.2575142, 4.67032, 8.071908, 19.649649, 25.2182, 31.2254];
    close(&resize_bilinear(&pow15(), 4, 3, 3, 2).unwrap(), &want, 3e-7);
}

#[test]
fn matches_cv2_12x20_to_9x13_rows() {
    // src[i][j] = ((7i + 3j) % 11) * 1.7 + 0.3; cv2 output rows 0, 4 and 8.
    let src: Vec<f32> = (0..12)
        .flat_map(|i| (0..20).map(move |j| (((i * 7 + j * 3) % 11) as f32) * 1.7 + 0.3))
        .collect();
    let out = resize_bilinear(&src, 20, 12, 13, 9).unwrap();
    let row0 = [
        3.65641, 8.985256, 10.83782, 5.73782, 13.22436, 6.086539, 10.21667, 2.479487, 8.527564,
        13.25705, 5.280128, 12.04744, 8.505769,
    ];
    let row4 = [
        8.50577, 9.519231, 8.015385, 7.590384, 10.40192, 3.863461, 11.35, 9.486538, 8.342308,
        6.838462, 8.571154, 11.38269, 4.844231,
    ];
    let row8 = [
        2.806411, 10.65256, 9.987821, 7.644871, 12.37436, 5.236539, 10.925, 1.629487, 9.475641,
        12.40705, 6.467948, 11.19744, 7.655769,
    ];
    close(&out[..13], &row0, 1e-6);
    close(&out[52..65], &row4, 1e-6);
    close(&out[104..], &row8, 1e-6);
}

#[test]
fn identity_and_constant() {
    let src: Vec<f32> = (0..30).map(|i| i as f32 * 0.25 - 1.0).collect();
    assert_eq!(resize_bilinear(&src, 6, 5, 6, 5).unwrap(), src);
    let c = vec![3.5f32; 1280 * 3];
    let out = resize_bilinear(&c, 1280, 3, 1242, 7).unwrap();
    assert_eq!(out.len(), 1242 * 7);
    close(&out, &vec![3.5; 1242 * 7], 1e-6);
}

#[test]
fn exact_half_downsample_averages_blocks() {
    // 4x2 -> 2x1: each output is the mean of a 2x2 block (weights 0.5).
    let src = [1.0, 3.0, 5.0, 7.0, 2.0, 4.0, 6.0, 8.0];
    assert_eq!(resize_bilinear(&src, 4, 2, 2, 1).unwrap(), vec![2.5, 6.5]);
}

#[test]
fn unused_infinite_neighbour_does_not_leak() {
    // Upsampling 2 -> 4: output 0 clamps to source 0 with weight 0; source 1 is never mixed
    // into it even when it is infinite.
    let out = resize_bilinear(&[1.0, f32::INFINITY], 2, 1, 4, 1).unwrap();
    assert_eq!(out[0], 1.0);
    assert!(out[3].is_infinite());
}

#[test]
fn bad_sizes_are_errors() {
    assert!(resize_bilinear(&[1.0; 6], 3, 2, 0, 1).is_err());
    assert!(resize_bilinear(&[1.0; 5], 3, 2, 4, 4).is_err());
}

#[test]
fn sparse_sampling_is_bit_identical_to_full_resize() {
    let (sw, sh, dw, dh) = (37, 23, 31, 29);
    let src: Vec<f32> = (0..sw * sh)
        .map(|i| ((i * 7919) % 1000) as f32 * 0.013 + 0.1)
        .collect();
    let full = resize_bilinear(&src, sw, sh, dw, dh).unwrap();
    let (xt, yt) = (axis_taps(sw, dw), axis_taps(sh, dh));
    for r in 0..dh {
        for c in 0..dw {
            let v = sample_bilinear(|i| src[i], sw, xt[c], yt[r]);
            assert_eq!(v.to_bits(), full[r * dw + c].to_bits(), "({r}, {c})");
        }
    }
}
