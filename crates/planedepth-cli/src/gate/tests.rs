use super::*;
use serde_json::json;

fn doc(v: serde_json::Value) -> Doc {
    Doc::from_json(&v, "t.json").unwrap()
}

#[test]
fn documents_are_checked() {
    let d = doc(json!({"abs_rel": 0.1, "a1": 0.9, "n_images": 3, "ground_roughness": null}));
    assert_eq!(d.get("abs_rel"), Some(Some(0.1)));
    assert_eq!(d.get("ground_roughness"), Some(None));
    assert_eq!(d.get("rmse"), None);
    for (bad, msg) in [
        (json!({"abs_rel": 0.1}), "no `n_images`"),
        (
            json!({"abs_rel": 0.1, "n_images": 3, "acc": 1}),
            "unknown key `acc`",
        ),
        (
            json!({"abs_rel": "x", "n_images": 3}),
            "`abs_rel` must be a number",
        ),
        (json!({"n_images": 3}), "holds no metric"),
        (json!([1]), "expected a JSON object"),
    ] {
        let e = Doc::from_json(&bad, "t.json").unwrap_err().to_string();
        assert!(e.contains(msg) && e.starts_with("t.json"), "{e}");
    }
}

#[test]
fn allowances_parse_and_reject() {
    assert_eq!(
        parse_allowances("abs_rel=0.002, a1=0.003").unwrap(),
        vec![("abs_rel", 0.002), ("a1", 0.003)]
    );
    for bad in [
        "abs_rel",
        "foo=1",
        "abs_rel=-1",
        "abs_rel=x",
        "a1=1,a1=2",
        "",
    ] {
        let e = parse_allowances(bad).unwrap_err();
        assert_eq!(exit::code(&e), exit::USAGE, "{bad}: {e}");
    }
}

#[test]
fn gate_directions_and_allowances() {
    let base = doc(json!({"abs_rel": 0.100, "a1": 0.900, "rmse": 4.0, "n_images": 2}));
    let cur = doc(json!({"abs_rel": 0.102, "a1": 0.896, "rmse": 3.0, "n_images": 2}));
    let allow = parse_allowances("abs_rel=0.002,a1=0.003").unwrap();
    let g = Gate::new(&base, &cur, Some(&allow)).unwrap();
    // abs_rel is worse by exactly its allowance (passes), a1 by 0.004 > 0.003.
    assert_eq!(g.regressed(), vec!["a1"]);
    assert_eq!(g.gated(), 2);
    assert!(g.text().contains("REGRESSED") && g.text().contains("not gated"));
    assert_eq!(exit::code(&g.verdict().unwrap_err()), exit::REGRESSION);
    // Without allowances every common metric is gated at 0: rmse improved, others worse.
    let g = Gate::new(&base, &cur, None).unwrap();
    assert_eq!(g.regressed(), vec!["abs_rel", "a1"]);
    assert!(Gate::new(&base, &base, None).unwrap().verdict().is_ok());
    let e = Gate::new(
        &base,
        &cur,
        Some(&parse_allowances("ground_iou=0.1").unwrap()),
    );
    assert!(e.unwrap_err().to_string().contains("--gt-ground"));
}

#[test]
fn numbers_read_back_exactly_so_a_tie_is_equal() {
    // Values serde_json's default (not round-trip) parser reads one ULP off; with them a
    // run gated against its own JSON showed "▼ -1.1e-16 (worse)".
    for x in [0.9856906946328695, 0.21291890726713458, 0.44166130716816643] {
        let text = serde_json::to_string(&json!({"a1": x, "n_images": 1})).unwrap();
        let base = Doc::from_json(&strict::parse(&text).unwrap(), "b.json").unwrap();
        assert_eq!(base.get("a1"), Some(Some(x)));
        let cur = doc(json!({"a1": x, "n_images": 1}));
        let g = Gate::new(&base, &cur, None).unwrap();
        assert_eq!(g.rows[0].delta(), Some(0.0));
        assert_eq!(fmt_delta(g.rows[0].delta(), Better::Higher), "= 0.0000");
    }
}

#[test]
fn a_gate_over_nothing_is_an_error() {
    let cur = doc(json!({"abs_rel": 0.1, "a1": 0.9, "n_images": 2}));
    let nulls = doc(json!({"abs_rel": null, "a1": null, "n_images": 2}));
    let e = Gate::new(&nulls, &cur, None).unwrap_err().to_string();
    assert!(e.contains("nothing to gate"), "{e}");
    let allow = parse_allowances("abs_rel=0.1").unwrap();
    let e = Gate::new(&nulls, &cur, Some(&allow))
        .unwrap_err()
        .to_string();
    assert!(e.contains("holds `null`"), "{e}");
    let other = doc(json!({"ground_iou": 0.5, "n_images": 2}));
    let e = Gate::new(&other, &cur, None).unwrap_err().to_string();
    assert!(e.contains("share no metric"), "{e}");
    // A run that could not measure a named metric cannot pass it either.
    let cur_null = doc(json!({"abs_rel": null, "a1": 0.9, "n_images": 2}));
    let base = doc(json!({"abs_rel": 0.1, "n_images": 2}));
    let e = Gate::new(&base, &cur_null, Some(&allow))
        .unwrap_err()
        .to_string();
    assert!(e.contains("could not measure"), "{e}");
    // Without allowances, a null in this run against a number is a regression.
    let g = Gate::new(&base, &cur_null, None).unwrap();
    assert_eq!(g.regressed(), vec!["abs_rel"]);
}

#[test]
fn loaded_documents_must_be_possible() {
    let d = tempfile::tempdir().unwrap();
    let load = |text: &str| {
        let p = d.path().join("b.json");
        std::fs::write(&p, text).unwrap();
        Doc::load(&p, "--baseline-metrics").map_err(|e| format!("{e:#}"))
    };
    assert!(load(r#"{"abs_rel": 0.1, "a1": 0.9, "a2": 0.95, "n_images": 1}"#).is_ok());
    for (text, msg) in [
        (r#"{"a1": -1, "n_images": 1}"#, "`a1` = -1 is impossible"),
        (r#"{"a1": 1.01, "n_images": 1}"#, "must be in [0, 1]"),
        (r#"{"abs_rel": 100, "n_images": 1}"#, "`abs_rel` = 100"),
        (
            r#"{"rmse": -1, "n_images": 1}"#,
            "must be a finite number ≥ 0",
        ),
        (r#"{"a2": 0.9, "a3": 0.8, "n_images": 1}"#, "a1 ≤ a2 ≤ a3"),
        (r#"{"a1": 0.9, "n_images": 0}"#, "`n_images` is 0"),
        (r#"{"a1": 0.9, "a1": 0.8, "n_images": 1}"#, "appears twice"),
    ] {
        let e = load(text).unwrap_err();
        assert!(e.contains(msg) && e.contains("b.json"), "{text}: {e}");
    }
}

#[test]
fn same_set_check() {
    let base = doc(json!({"abs_rel": 0.1, "n_images": 2, "n_pixels": 100}));
    assert!(check_same_set(&base, 2, Some(100)).is_ok());
    assert!(check_same_set(&base, 2, None).is_ok());
    let e = check_same_set(&base, 3, Some(100)).unwrap_err().to_string();
    assert!(e.contains("n_images 2") && e.contains("evaluates 3"), "{e}");
    assert!(check_same_set(&base, 2, Some(99)).is_err());
}
