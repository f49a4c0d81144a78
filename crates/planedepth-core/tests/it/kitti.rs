//! KITTI readers and velodyne → depth-map projection: analytic cases and the shared split lists.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use planedepth_core::kitti::{
    decode_points, improved_depth, parse_split, velodyne_depth_map, velodyne_depth_map_with, Calib,
    CalibValue, Side, VeloProjection, VeloScratch,
};
use planedepth_core::Error;

const CAM: &str = "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n\
S_rect_02: 1.242000e+03 3.750000e+02\n\
R_rect_00: 1 0 0 0 1 0 0 0 1\n\
P_rect_02: 700 0 600 0 0 700 180 0 0 0 1 0\n\
S_rect_03: 1.242000e+03 3.750000e+02\n\
P_rect_03: 700 0 600 -350 0 700 180 0 0 0 1 0\n";
/// velodyne (x fwd, y left, z up) -> camera (x right, y down, z fwd), no offset.
const VELO: &str = "calib_time: 15-Mar-2012 11:37:16\nR: 0 -1 0 0 0 -1 1 0 0\nT: 0 0 0\n";

fn proj(side: Side) -> VeloProjection {
    let c = Calib::parse(CAM, "cam.txt").unwrap();
    let v = Calib::parse(VELO, "velo.txt").unwrap();
    VeloProjection::from_calib(&c, &v, side).unwrap()
}

#[test]
fn calib_numbers_and_text() {
    let c = Calib::parse(CAM, "cam.txt").unwrap();
    assert_eq!(
        c.get("calib_time"),
        Some(&CalibValue::Text("09-Jan-2012 13:57:47".into()))
    );
    assert_eq!(c.numbers("corner_dist", 1).unwrap(), &[0.0995]);
    assert_eq!(c.numbers("S_rect_02", 2).unwrap(), &[1242.0, 375.0]);
    let e = c.numbers("P_rect_01", 12).unwrap_err();
    assert!(matches!(e, Error::MissingKey { .. }));
    assert_eq!(e.to_string(), "cam.txt: missing key `P_rect_01`");
    assert!(c
        .numbers("S_rect_02", 3)
        .unwrap_err()
        .to_string()
        .contains("has 2 numbers, expected 3"));
    assert!(c
        .numbers("calib_time", 1)
        .unwrap_err()
        .to_string()
        .contains("not a list of numbers"));
    let bad = Calib::parse("R: 1 2\nnonsense line\n", "x.txt").unwrap_err();
    assert_eq!(bad.to_string(), "x.txt: line 2: expected `key: values`");
    assert!(Calib::parse_bytes(&[0xff, b':'], "b").is_err());
}

#[test]
fn projection_is_p_times_rect_times_velo() {
    let p = proj(Side::Left);
    assert_eq!((p.width, p.height), (1242, 375));
    // Camera point (X, Y, Z) = (-y, -z, x): row 0 = 700*X + 600*Z.
    assert_eq!(p.p[0], [600.0, -700.0, 0.0, 0.0]);
    assert_eq!(p.p[1], [180.0, 0.0, -700.0, 0.0]);
    assert_eq!(p.p[2], [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(proj(Side::Right).p[0][3], -350.0);
}

#[test]
fn missing_p_rect_02_names_file_and_key() {
    let c = Calib::parse(
        &CAM.replace("P_rect_02", "P_rect_09"),
        "2011/calib_cam_to_cam.txt",
    )
    .unwrap();
    let v = Calib::parse(VELO, "v").unwrap();
    let e = VeloProjection::from_calib(&c, &v, Side::Left).unwrap_err();
    assert_eq!(
        e.to_string(),
        "2011/calib_cam_to_cam.txt: missing key `P_rect_02`"
    );
    let big = Calib::parse(&CAM.replace("1.242000e+03 3.75", "1e9 3.75"), "c").unwrap();
    assert!(VeloProjection::from_calib(&big, &v, Side::Left).is_err());
}

#[test]
fn absurd_sizes_and_non_finite_numbers_name_the_key() {
    let v = Calib::parse(VELO, "v").unwrap();
    let err = |cam: String| {
        let c = Calib::parse(&cam, "cam.txt").unwrap();
        VeloProjection::from_calib(&c, &v, Side::Left)
            .unwrap_err()
            .to_string()
    };
    let s = "S_rect_02: 1.242000e+03 3.750000e+02";
    let e = err(CAM.replace(s, "S_rect_02: 65535 65535"));
    assert!(
        e.starts_with("cam.txt: `S_rect_02` image size 65535 "),
        "{e}"
    );
    let e = err(CAM.replace(s, "S_rect_02: 16384 16384"));
    assert!(
        e.contains("16384x16384 is over the limit of 67108864 pixels"),
        "{e}"
    );
    for bad in ["0 0", "-1242 375"] {
        let e = err(CAM.replace(s, &format!("S_rect_02: {bad}")));
        assert!(
            e.contains("`S_rect_02` image size") && e.contains("not in [1, 16384]"),
            "{e}"
        );
    }
    let e = err(CAM.replace("P_rect_02: 700", "P_rect_02: 1e999"));
    assert_eq!(e, "cam.txt: `P_rect_02` holds a number that is not finite");
    let ok = Calib::parse(&CAM.replace(s, "S_rect_02: 16384 4096"), "c").unwrap();
    let p = VeloProjection::from_calib(&ok, &v, Side::Left).unwrap();
    assert_eq!((p.width, p.height), (16384, 4096));
}

#[test]
fn depth_map_rounding_ranges_and_duplicates() {
    let p = proj(Side::Left);
    // A point at x=10 m straight ahead: u = 600, v = 180 -> pixel (599, 179).
    // x = 175/64 makes 700/x = 256, so y = 1.5/256 gives u = 598.5 exactly: np.round
    // rounds half to even (598), so the pixel column is 597 (half-up would give 598).
    let (xt, yt) = (175.0f32 / 64.0, 1.5f32 / 256.0);
    let pts = [
        [10.0, 0.0, 0.0, 0.3],
        [20.0, 0.0, 0.0, 0.1], // same pixel, farther: the nearer 10 m wins
        [-5.0, 0.0, 0.0, 0.0], // behind: dropped
        [xt, yt, 0.0, 0.0],
        [10.0, 100.0, 0.0, 0.0], // far left: u < 0, dropped
        [0.0, 0.0, 0.0, 0.0],    // x = 0: u = 0/0 = NaN, dropped
        [f32::NAN, 0.0, 0.0, 0.0],
    ];
    let d = velodyne_depth_map(&p, &pts);
    assert_eq!((d.width, d.height), (1242, 375));
    assert_eq!(d.data[179 * 1242 + 599], 10.0);
    assert_eq!(d.data[179 * 1242 + 597], xt);
    assert_eq!(d.data[179 * 1242 + 598], 0.0);
    assert_eq!(d.data.iter().filter(|&&v| v > 0.0).count(), 2);

    // Reused scratch (a longer frame first, then this one and one with no hit at all)
    // gives the same maps as fresh buffers.
    let (mut scratch, mut data) = (VeloScratch::default(), Vec::new());
    let many: Vec<[f32; 4]> = (0..500)
        .map(|i| [5.0 + i as f32 * 0.1, (i % 7) as f32 - 3.0, 0.5, 0.0])
        .collect();
    velodyne_depth_map_with(&p, many.iter().copied(), &mut scratch, &mut data);
    assert_eq!(data, velodyne_depth_map(&p, &many).data);
    assert!(data.iter().filter(|&&v| v > 0.0).count() > 10);
    velodyne_depth_map_with(&p, pts.iter().copied(), &mut scratch, &mut data);
    assert_eq!(data, d.data);
    velodyne_depth_map_with(&p, [[-1.0f32, 0.0, 0.0, 0.0]], &mut scratch, &mut data);
    assert!(data.iter().all(|&v| v == 0.0));
}

#[test]
fn velodyne_decoding() {
    let mut b = Vec::new();
    for v in [1.0f32, -2.0, 3.5, 0.25, 4.0, 5.0, 6.0, 7.0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let pts = decode_points(&b, "a.bin").unwrap();
    assert_eq!(pts, vec![[1.0, -2.0, 3.5, 0.25], [4.0, 5.0, 6.0, 7.0]]);
    let e = decode_points(&b[..31], "00.bin").unwrap_err().to_string();
    assert!(e.starts_with("00.bin: velodyne file size 31 bytes is not a multiple of 16"));
}

#[test]
fn split_lines() {
    let s = parse_split(
        "2030_01_01/2030_01_01_drive_0042_sync 0000000069 l\r\n\n2030_01_01/d 7 r",
        "t",
    )
    .unwrap();
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].frame, 69);
    assert_eq!(s[0].frame_name(), "0000000069");
    assert_eq!(s[0].date(), "2030_01_01");
    assert_eq!(s[0].drive(), "2030_01_01_drive_0042_sync");
    assert_eq!(s[1].side, Side::Right);
    assert_eq!(s[1].side.image_dir(), "image_03");
    for (bad, msg) in [
        (
            "a/b 1",
            "line 1: expected `date/drive frame side`, found 2 fields",
        ),
        ("a/b x l", "line 1: frame `x` is not a number"),
        ("a/b -1 l", "frame `-1` is not a number"),
        ("a/b 1 c", "side `c` is not `l` or `r`"),
        ("\n../b 1 l", "line 2: folder `../b` must be relative"),
        ("a/b 99999999999 l", "out of range"),
    ] {
        let e = parse_split(bad, "s.txt").unwrap_err().to_string();
        assert!(e.starts_with("s.txt: ") && e.contains(msg), "{bad:?}: {e}");
    }
}

#[test]
fn shared_split_lists_parse() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/kitti/splits");
    if !dir.is_dir() {
        eprintln!("skipping: {} not found", dir.display());
        return;
    }
    let mut files = Vec::new();
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "txt") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 9, "found {files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let n = text.lines().filter(|l| !l.trim().is_empty()).count();
        let s = parse_split(&text, &f.display().to_string()).unwrap();
        assert_eq!(s.len(), n, "{}", f.display());
        if f.ends_with("eigen/test_files.txt") {
            assert_eq!(s.len(), 697);
        }
    }
}

#[test]
fn improved_png_values() {
    let d = improved_depth(&[0, 256, 512, 65535], 2, 2, 256.0).unwrap();
    assert_eq!(d.data, vec![0.0, 1.0, 2.0, 65535.0 / 256.0]);
    let d = improved_depth(&[255, 510], 2, 1, 255.0).unwrap();
    assert_eq!(d.data, vec![1.0, 2.0]);
    assert!(improved_depth(&[1, 2, 3], 2, 2, 256.0).is_err());
    assert!(improved_depth(&[1], 1, 1, 0.0).is_err());
}

#[test]
fn a_repeated_calibration_key_is_refused_naming_it_and_the_file() {
    let text = format!("{CAM}P_rect_02: 1 0 0 0 0 1 0 0 0 0 1 0\n");
    let e = Calib::parse(&text, "calib_cam_to_cam.txt")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("calib_cam_to_cam.txt") && e.contains("`P_rect_02`") && e.contains("twice"),
        "{e}"
    );
    assert!(e.contains("line 8") && e.contains("first on line 5"), "{e}");
}
