use super::*;

fn props() -> HashMap<String, String> {
    [
        ("format", "1"),
        ("n_vertical", "49"),
        ("n_ground", "14"),
        ("d_min", "2"),
        ("d_max", "300"),
        ("h_min", "1.0"),
        ("h_max", "2.0"),
        ("width", "640"),
        ("height", "192"),
        ("baseline_m", "0.54"),
        ("fx_norm", "0.58"),
        ("config", "paper"),
    ]
    .into_iter()
    .map(|(k, v)| (format!("{PREFIX}{k}"), v.to_string()))
    .collect()
}

#[test]
fn parses_and_rejects() {
    let m = ModelInfo::parse(&props(), "m.onnx").unwrap();
    assert_eq!((m.n_planes(), m.width, m.height), (63, 640, 192));
    assert_eq!(m.value("config"), Some("paper"));
    assert_eq!(m.variant, Variant::Fp32);
    let mut p = props();
    p.insert("planedepth.variant".into(), "int8-qdq".into());
    assert_eq!(ModelInfo::parse(&p, "m").unwrap().variant, Variant::Int8Qdq);
    assert_eq!(Variant::parse("int4").as_str(), "int4");
    let err = ModelInfo::parse(&HashMap::new(), "bare.onnx")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bare.onnx has no PlaneDepth metadata"),
        "{err}"
    );
    let mut p = props();
    p.remove("planedepth.d_max");
    assert!(ModelInfo::parse(&p, "m")
        .unwrap_err()
        .to_string()
        .contains("missing d_max"));
    let mut p = props();
    p.insert("planedepth.d_min".into(), "abc".into());
    assert!(ModelInfo::parse(&p, "m").is_err());
    for (key, value, fragment) in [
        ("baseline_m", "1e30", "baseline_m` = "),
        ("fx_norm", "1e-9", "fx_norm"),
        ("d_max", "1e9", "d_max"),
        ("h_max", "1e9", "h_max"),
        ("n_side", "5", "n_side"),
    ] {
        let mut p = props();
        p.insert(format!("planedepth.{key}"), value.into());
        let e = ModelInfo::parse(&p, "m.onnx").unwrap_err().to_string();
        assert!(e.contains("m.onnx") && e.contains(fragment), "{key}: {e}");
    }
    let mut p = props();
    p.insert("planedepth.n_side".into(), "0".into());
    ModelInfo::parse(&p, "m").unwrap();
}

#[test]
fn sizes_are_bounded_and_checked_against_the_graph() {
    for (k, v, msg) in [
        (
            "width",
            "100000",
            "`planedepth.width` = 100000 is over the limit of 8192",
        ),
        ("n_vertical", "100000000", "is over the limit of 1024"),
    ] {
        let mut p = props();
        p.insert(format!("{PREFIX}{k}"), v.into());
        let e = ModelInfo::parse(&p, "m.onnx").unwrap_err().to_string();
        assert!(e.starts_with("m.onnx: ") && e.contains(msg), "{e}");
    }
    let mut p = props();
    p.insert(format!("{PREFIX}width"), "8192".into());
    p.insert(format!("{PREFIX}height"), "8192".into());
    let e = ModelInfo::parse(&p, "m").unwrap_err().to_string();
    assert!(e.contains("over the limit of 16777216 pixels"), "{e}");
    let m = ModelInfo::parse(&props(), "m.onnx").unwrap();
    let (img, lg, res) = ([-1, 3, 192, 640], [-1, 63, 192, 640], [-1, 63]);
    m.check_graph(&img, &lg, &res, "m.onnx").unwrap();
    m.check_graph(&[-1, 3, -1, -1], &[-1, -1, -1, -1], &[-1, -1], "m")
        .unwrap();
    let e = m
        .check_graph(&img, &[-1, 40, 192, 640], &res, "m.onnx")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.onnx: metadata says 63 planes") && e.contains("`logits`"),
        "{e}"
    );
    let e = m
        .check_graph(&[-1, 3, 64, 192], &lg, &res, "m.onnx")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("input width 640 and height 192") && e.contains("[-1, 3, 64, 192]"),
        "{e}"
    );
}
