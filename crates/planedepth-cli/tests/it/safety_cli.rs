//! Issue 29's data safety, from the command line: infer replaces only files it made (its
//! per-file record), never an input or a file outside `--out`; eval's outputs are not inputs,
//! are distinct, take `-` only for `--json`, and are all left out on exit 1.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use planedepth_io::npy::encode_f32;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL");
    c
}

fn output(c: &mut Command) -> (i32, String) {
    let o = c.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn frame(path: &Path) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::RgbImage::from_pixel(40, 24, image::Rgb([40, 90, 60]))
        .save(path)
        .unwrap();
}

fn infer(out: &Path, inputs: &[&Path], extra: &[&str]) -> (i32, String) {
    let mut c = cmd();
    c.arg("infer")
        .args(inputs)
        .arg("--out")
        .arg(out)
        .args(["--outputs", "depth-npy", "--threads", "1", "-q"])
        .args(extra);
    output(&mut c)
}

#[test]
fn infer_keeps_a_users_file_and_refuses_inputs_and_links_out_of_out() {
    let d = tempfile::tempdir().unwrap();
    let src = d.path().join("in/scene.png");
    frame(&src);
    let out = d.path().join("out");
    fs::create_dir_all(&out).unwrap();
    let mine = out.join("scene_depth.npy");
    fs::write(&mine, b"mine").unwrap();
    let (code, err) = infer(&out, &[&src], &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("scene_depth.npy") && err.contains("--overwrite"),
        "{err}"
    );
    assert_eq!(fs::read(&mine).unwrap(), b"mine");
    let (code, err) = infer(&out, &[&src], &["--overwrite"]);
    assert_eq!(code, 0, "{err}");
    assert_ne!(fs::read(&mine).unwrap(), b"mine");
    // The run's own outputs are resumed from the record.
    let (code, err) = infer(&out, &[&src], &[]);
    assert_eq!(code, 0, "{err}");

    // An output that is an input of the run.
    let (code, err) = infer(&d.path().join("in"), &[&src], &["--outputs", "depth-png"]);
    assert_eq!(code, 0, "{err}");
    let pic = d.path().join("in/scene_depth.png");
    let before = fs::read(&pic).unwrap();
    let (code, err) = infer(
        &d.path().join("in"),
        &[&src, &pic],
        &["--outputs", "depth-png", "--overwrite"],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("is an input of this run"), "{err}");
    assert_eq!(fs::read(&pic).unwrap(), before);

    // A symbolic link inside --out to a folder outside it.
    let outside = d.path().join("outside");
    fs::create_dir_all(&outside).unwrap();
    let tree = d.path().join("tree");
    frame(&tree.join("sub/a.png"));
    let out2 = d.path().join("out2");
    fs::create_dir_all(&out2).unwrap();
    std::os::unix::fs::symlink(&outside, out2.join("sub")).unwrap();
    let (code, err) = infer(&out2, &[&tree], &["--overwrite"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("outside --out"), "{err}");
    assert_eq!(fs::read_dir(&outside).unwrap().count(), 0);

    // --timings on an input.
    let (code, err) = infer(
        &d.path().join("o3"),
        &[&src],
        &["--timings", src.to_str().unwrap()],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--timings") && err.contains("input"), "{err}");
    assert!(!d.path().join("o3").exists(), "no empty --out left");
}

fn arrays(dir: &Path, value: f32) {
    fs::create_dir_all(dir).unwrap();
    for name in ["a", "b"] {
        let bytes = encode_f32(&[4, 6], &[value; 24]).unwrap();
        fs::write(dir.join(format!("{name}.npy")), bytes).unwrap();
    }
}

fn eval(gt: &Path, pred: &Path, extra: &[&std::ffi::OsStr]) -> (i32, String) {
    let mut c = cmd();
    c.args(["eval", "--crop", "none", "--gt"])
        .arg(gt)
        .arg("--pred")
        .arg(pred)
        .args(extra);
    output(&mut c)
}

#[test]
fn eval_outputs_are_not_inputs_are_distinct_and_vanish_on_exit_1() {
    let d = tempfile::tempdir().unwrap();
    let (gt, pred) = (d.path().join("gt"), d.path().join("pred"));
    arrays(&gt, 10.0);
    arrays(&pred, 11.0);
    let os = |p: &Path| p.as_os_str().to_owned();
    let base = d.path().join("base.json");
    let (code, err) = eval(&gt, &pred, &["--json".as_ref(), base.as_os_str()]);
    assert_eq!(code, 0, "{err}");
    let before = fs::read(&base).unwrap();
    for flag in ["--per-image", "--summary-md", "--json"] {
        let args = [
            os(Path::new("--baseline-metrics")),
            os(&base),
            os(Path::new(flag)),
            os(&base),
        ];
        let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let (code, err) = eval(&gt, &pred, &args);
        assert_eq!(code, 2, "{flag}: {err}");
        assert!(
            err.contains("--baseline-metrics") && err.contains(flag),
            "{err}"
        );
        assert_eq!(fs::read(&base).unwrap(), before);
    }
    let same = d.path().join("same");
    let (code, err) = eval(
        &gt,
        &pred,
        &[
            "--json".as_ref(),
            same.as_os_str(),
            "--per-image".as_ref(),
            same.as_os_str(),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("both write"), "{err}");
    let (code, err) = eval(&gt, &pred, &["--summary-md".as_ref(), "-".as_ref()]);
    assert_eq!(code, 2, "{err}");
    assert!(!repo().join("-").exists());
    // A failed image (--keep-going, exit 1): none of the files.
    fs::write(pred.join("b.npy"), b"broken").unwrap();
    let (js, csv) = (d.path().join("m.json"), d.path().join("p.csv"));
    let (code, err) = eval(
        &gt,
        &pred,
        &[
            "--keep-going".as_ref(),
            "--json".as_ref(),
            js.as_os_str(),
            "--per-image".as_ref(),
            csv.as_os_str(),
        ],
    );
    assert_eq!(code, 1, "{err}");
    assert!(!js.exists() && !csv.exists());
    let hidden = fs::read_dir(d.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with('.')
        })
        .count();
    assert_eq!(hidden, 0, "no temporary left");
}
