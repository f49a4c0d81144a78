//! Rust against the independent numpy reference `tests/golden/reference.py` (schema in
//! `tests/golden/README.md`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{Matrix3, Vector3};
use planedepth_core::camera::Intrinsics;
use planedepth_core::homography::PlaneWarp;
use planedepth_core::mixture::{compose_density, compose_density_naive, compose_official};
use planedepth_core::planes::{plane_maps, PlaneSet};
use planedepth_core::postprocess::{post_process, PostProcess};
use planedepth_core::rectify::{rectified_ground_normal, rectify_plane, rectify_pose, CropGrid};
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = format!("{}/../../tests/golden/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

fn data(v: &Value) -> Vec<f64> {
    v["data"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn data_f32(v: &Value) -> Vec<f32> {
    data(v).into_iter().map(|x| x as f32).collect()
}

fn close<A: Copy + Into<f64>>(what: &str, got: &[A], want: &[f64], rel: f64, abs: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let g: f64 = g.into();
        assert!(
            (g - w).abs() <= rel * w.abs() + abs,
            "{what}[{i}]: got {g}, want {w}"
        );
    }
}

fn mat(v: &Value) -> Matrix3<f64> {
    Matrix3::from_row_slice(&data(v))
}

fn vec3(v: &Value) -> Vector3<f64> {
    Vector3::from_row_slice(&data(v))
}

fn grid_of(case: &Value) -> CropGrid {
    let u = |k: &str| case[k].as_u64().unwrap() as usize;
    let f = |k: &str| case[k].as_f64().unwrap();
    match case["kind"].as_str().unwrap() {
        "full" => CropGrid::full(u("width"), u("height")),
        "crop" => {
            CropGrid::from_crop(u("width"), u("height"), f("fs"), f("gx0"), f("gy0")).unwrap()
        }
        "resize_crop" => CropGrid::resize_crop(
            u("resized_w"),
            u("resized_h"),
            u("x0"),
            u("y0"),
            u("width"),
            u("height"),
        )
        .unwrap(),
        k => panic!("unknown kind {k}"),
    }
}

fn residual(case: &Value) -> Vec<f32> {
    case["residual"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

#[test]
fn planes_grids_and_rectification() {
    let g = load("planes.json");
    let set: PlaneSet = serde_json::from_value(g["planes"].clone()).unwrap();
    assert_eq!(set, PlaneSet::default());
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4);
    for c in cases {
        let name = c["case"]["name"].as_str().unwrap();
        let grid = grid_of(&c["case"]);
        let res = residual(&c["case"]);
        close(
            &format!("{name} grid"),
            &grid.grid(),
            &data(&c["grid"]),
            1e-6,
            1e-7,
        );
        let from_buf = CropGrid::from_grid(&grid.grid(), grid.width, grid.height).unwrap();
        close(
            &format!("{name} fs"),
            &[grid.fs(), from_buf.fs()],
            &[c["fs"].as_f64().unwrap(); 2],
            1e-6,
            1e-7,
        );
        close(
            &format!("{name} gx0"),
            &[grid.gx0()],
            &[c["gx0"].as_f64().unwrap()],
            1e-6,
            1e-7,
        );
        close(
            &format!("{name} gy0"),
            &[grid.gy0()],
            &[c["gy0"].as_f64().unwrap()],
            1e-6,
            1e-7,
        );
        let rc = grid.rc();
        close(
            &format!("{name} rc"),
            rc.transpose().as_slice(),
            &data(&c["rc"]),
            1e-12,
            1e-14,
        );
        close(
            &format!("{name} d"),
            &set.vertical_disparities(&res).unwrap(),
            &data(&c["vertical_disparity_px"]),
            1e-7,
            0.0,
        );
        let h = set.ground_heights_m(&res).unwrap();
        close(
            &format!("{name} h"),
            &h,
            &data(&c["ground_height_m"]),
            1e-7,
            0.0,
        );
        let (n, delta) = rectify_plane(&rc, &Vector3::y(), 1.0).unwrap();
        let (n2, s) = rectified_ground_normal(grid.fs(), grid.gy0(), 1.92);
        close(
            &format!("{name} normal"),
            n.as_slice(),
            &data(&c["ground_normal"]),
            1e-8,
            1e-12,
        );
        close(
            &format!("{name} normal closed form"),
            n2.as_slice(),
            &data(&c["ground_normal"]),
            1e-8,
            1e-12,
        );
        assert!((delta - s).abs() < 1e-12);
        let dist: Vec<f64> = h.iter().map(|x| x * delta).collect();
        close(
            &format!("{name} distance"),
            &dist,
            &data(&c["ground_distance_m"]),
            1e-7,
            0.0,
        );
        let (rr, tt) = rectify_pose(&rc, &mat(&c["pose"]["r"]), &vec3(&c["pose"]["t"])).unwrap();
        close(
            &format!("{name} R~"),
            rr.transpose().as_slice(),
            &data(&c["pose"]["r_rect"]),
            1e-8,
            1e-10,
        );
        close(
            &format!("{name} t~"),
            tt.as_slice(),
            &data(&c["pose"]["t_rect"]),
            1e-8,
            1e-10,
        );
        let maps = plane_maps(&set, &res, &grid).unwrap();
        close(
            &format!("{name} disp"),
            &maps.disp,
            &data(&c["disp"]),
            2e-6,
            1e-12,
        );
        close(
            &format!("{name} mask"),
            &maps.mask,
            &data(&c["mask"]),
            0.0,
            0.0,
        );
    }
}

#[test]
fn compositions_official_and_density() {
    let g = load("composition.json");
    let set = PlaneSet::default();
    for c in g["cases"].as_array().unwrap() {
        let name = c["case"]["name"].as_str().unwrap();
        let maps = plane_maps(&set, &residual(&c["case"]), &grid_of(&c["case"])).unwrap();
        let (l, s) = (data_f32(&c["logits"]), data_f32(&c["sigma"]));
        if let Some(o) = c.get("official") {
            let r = compose_official(&l, &s, &maps, 49).unwrap();
            close(
                &format!("{name} official disp"),
                &r.disp,
                &data(&o["disp"]),
                2e-6,
                0.0,
            );
            close(
                &format!("{name} official ground"),
                &r.ground_prob,
                &data(&o["ground_prob"]),
                2e-6,
                1e-7,
            );
            close(
                &format!("{name} official conf"),
                &r.confidence,
                &data(&o["confidence"]),
                2e-6,
                0.0,
            );
            close(
                &format!("{name} official argmax"),
                &r.argmax,
                &data(&o["argmax"]),
                0.0,
                0.0,
            );
        }
        let de = &c["density"];
        for r in [
            compose_density(&l, &s, &maps, 49).unwrap(),
            compose_density_naive(&l, &s, &maps, 49).unwrap(),
        ] {
            close(
                &format!("{name} density disp"),
                &r.disp,
                &data(&de["disp"]),
                1e-6,
                0.0,
            );
            close(
                &format!("{name} density ground"),
                &r.ground_prob,
                &data(&de["ground_prob"]),
                1e-6,
                1e-9,
            );
            close(
                &format!("{name} density conf"),
                &r.confidence,
                &data(&de["confidence"]),
                1e-6,
                0.0,
            );
            close(
                &format!("{name} density argmax"),
                &r.argmax,
                &data(&de["argmax"]),
                0.0,
                0.0,
            );
            close(
                &format!("{name} mmp"),
                &[r.mean_confidence()],
                &[de["mmp"].as_f64().unwrap()],
                1e-6,
                0.0,
            );
        }
    }
}

#[test]
fn homographies() {
    let g = load("homography.json");
    for c in g["cases"].as_array().unwrap() {
        let k = mat(&c["k"]);
        let k = Intrinsics::new(k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]).unwrap();
        let w = PlaneWarp::new(
            k,
            mat(&c["r"]),
            vec3(&c["t"]),
            vec3(&c["n"]),
            c["delta"].as_f64().unwrap(),
        )
        .unwrap();
        close(
            "H",
            w.h.transpose().as_slice(),
            &data(&c["h"]),
            1e-12,
            1e-12,
        );
        let pts = c["points"].as_array().unwrap();
        for (p, want) in pts.iter().zip(c["mapped"].as_array().unwrap()) {
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            match (w.map(x, y), want.as_array()) {
                (None, None) => {}
                (Some((u, v)), Some(q)) => {
                    close(
                        "mapped",
                        &[u, v],
                        &[q[0].as_f64().unwrap(), q[1].as_f64().unwrap()],
                        1e-9,
                        1e-9,
                    );
                    // the homography agrees, and mapping back returns the pixel
                    let hp = w.h * Vector3::new(x, y, 1.0);
                    close("H p", &[hp.x / hp.z, hp.y / hp.z], &[u, v], 1e-9, 1e-9);
                    let (bx, by) = w.map_back(u, v).unwrap();
                    close("map_back", &[bx, by], &[x, y], 1e-9, 1e-9);
                }
                (got, want) => panic!("validity of ({x}, {y}): got {got:?}, want {want:?}"),
            }
        }
    }
}

#[test]
fn post_processing() {
    let g = load("postprocess.json");
    let (d, f) = (data_f32(&g["disp"]), data_f32(&g["disp_flipped"]));
    let mean = post_process(PostProcess::Plain, &d, &f, 4, 25).unwrap();
    close("pp mean", &mean, &data(&g["mean"]), 1e-6, 0.0);
    let edge = post_process(PostProcess::Edge, &d, &f, 4, 25).unwrap();
    close("pp edge", &edge, &data(&g["edge"]), 1e-6, 0.0);
}
