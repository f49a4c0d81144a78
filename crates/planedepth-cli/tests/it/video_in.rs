//! Video inputs of `planedepth infer` (docs/video.md): clips made here with FFmpeg from
//! synthetic frames and `testsrc`; per-frame depth bit-equal to infer on the same frames
//! decoded to PNG; frame names, the frame table, selection by frame number and by
//! timestamp (variable frame rate), rotation, resume, and the bad inputs. Every test skips
//! (saying so) when FFmpeg is not installed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command as Std;

use assert_cmd::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn have_ffmpeg() -> bool {
    let ok = |b: &str| {
        Std::new(b)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if ok("ffmpeg") && ok("ffprobe") {
        return true;
    }
    eprintln!("skipped: ffmpeg/ffprobe not on PATH (apt install ffmpeg)");
    false
}

/// [`ffmpeg`] with the words of `line` as its arguments (none holds a space).
fn ffmpeg_line(dir: &Path, line: &str) {
    ffmpeg(dir, &line.split_whitespace().collect::<Vec<_>>());
}

/// Runs ffmpeg with `args` (quiet, overwriting), asserting success.
fn ffmpeg(dir: &Path, args: &[&str]) {
    let o = Std::new("ffmpeg")
        .current_dir(dir)
        .args(["-nostdin", "-hide_banner", "-loglevel", "error", "-y"])
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "ffmpeg {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn infer(args: &[&str], dir: &Path) -> (bool, String) {
    let o = Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(dir)
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL")
        .arg("infer")
        .args(["--threads", "1", "--quiet"])
        .args(args)
        .timeout(std::time::Duration::from_secs(300))
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| !n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A lossless 8-frame clip of the bundled synthetic frames and testsrc, 192×64 at 10 fps.
fn synth_clip(dir: &Path) -> PathBuf {
    let ex = repo().join("examples");
    for (i, f) in ["synth_0000", "synth_0012", "synth_0024", "synth_0036"]
        .iter()
        .enumerate()
    {
        std::fs::copy(ex.join(format!("{f}.png")), dir.join(format!("in_{i}.png"))).unwrap();
    }
    ffmpeg_line(
        dir,
        "-f lavfi -i testsrc=size=192x64:rate=10 -frames:v 4 -start_number 4 in_%d.png",
    );
    ffmpeg_line(
        dir,
        "-framerate 10 -i in_%d.png -vf scale=192:64 -c:v libx264rgb -crf 0 clip.mp4",
    );
    dir.join("clip.mp4")
}

#[test]
fn frames_of_a_clip_have_the_depth_of_the_same_frames_as_png() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    synth_clip(p);
    let (ok, err) = infer(
        &["clip.mp4", "--out", "v", "--outputs", "depth-npy,ground"],
        p,
    );
    assert!(ok, "{err}");
    std::fs::create_dir(p.join("png")).unwrap();
    ffmpeg_line(
        p,
        "-i clip.mp4 -pix_fmt rgb24 -start_number 0 png/f_%06d.png",
    );
    let (ok, err) = infer(&["png", "--out", "i", "--outputs", "depth-npy,ground"], p);
    assert!(ok, "{err}");
    for i in 0..8 {
        for suffix in ["depth.npy", "ground.png"] {
            let v = std::fs::read(p.join(format!("v/clip_{i:06}_{suffix}"))).unwrap();
            let png = std::fs::read(p.join(format!("i/f_{i:06}_{suffix}"))).unwrap();
            assert!(
                v == png,
                "frame {i} {suffix}: the video's differs from the PNG's"
            );
        }
    }
    let csv = std::fs::read_to_string(p.join("v/clip_frames.csv")).unwrap();
    let want: String = (0..8)
        .map(|i| format!("{i},{:.6},clip_{i:06}\n", i as f64 * 0.1))
        .collect();
    assert_eq!(csv, format!("frame,time_s,stem\n{want}"));
    // --every counts in decode order from the first frame in range; names keep the source's
    // frame numbers.
    let (ok, err) = infer(
        &[
            "clip.mp4",
            "--out",
            "e",
            "--outputs",
            "depth-npy",
            "--start",
            "f1",
            "--every",
            "3",
        ],
        p,
    );
    assert!(ok, "{err}");
    let want = [
        "clip_000001_depth.npy",
        "clip_000004_depth.npy",
        "clip_000007_depth.npy",
        "clip_frames.csv",
    ];
    assert_eq!(names(&p.join("e")), want);
    let a = std::fs::read(p.join("e/clip_000004_depth.npy")).unwrap();
    assert!(a == std::fs::read(p.join("v/clip_000004_depth.npy")).unwrap());
}

#[test]
fn variable_frame_rate_selects_by_timestamps_and_rotation_is_upright() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    // Frames 0-4 at 10 fps, then 2 fps: 0, .1, .2, .3, .4, .5, 1, 1.5, 2, 2.5 s.
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=96x32:rate=10 -frames:v 10 -vf \
         setpts='if(lt(N,5),N*0.1,0.5+(N-5)*0.5)/TB' -fps_mode vfr -c:v libx264rgb -crf 0 \
         vfr.mkv",
    );
    let (ok, err) = infer(
        &[
            "vfr.mkv",
            "--out",
            "o",
            "--outputs",
            "depth-npy",
            "--start",
            "0.45",
            "--end",
            "2s",
        ],
        p,
    );
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(p.join("o/vfr_frames.csv")).unwrap();
    assert_eq!(
        csv,
        "frame,time_s,stem\n5,0.500000,vfr_000005\n6,1.000000,vfr_000006\n7,1.500000,vfr_000007\n"
    );
    // A phone-style clip tagged "rotate 90" (a display matrix of 90°, counter-clockwise, as
    // ffprobe reports `rotation: 90`): its frames come out upright (48 wide, 64 high), equal
    // to the unrotated frames turned counter-clockwise.
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=64x48:rate=10 -frames:v 2 -c:v libx264rgb -crf 0 flat.mp4",
    );
    ffmpeg_line(p, "-i flat.mp4 -c copy -metadata:s:v:0 rotate=90 phone.mp4");
    let (ok, err) = infer(&["phone.mp4", "--out", "r", "--outputs", "depth-npy"], p);
    assert!(ok, "{err}");
    let npy = std::fs::read(p.join("r/phone_000000_depth.npy")).unwrap();
    let header = String::from_utf8_lossy(&npy[..128]).into_owned();
    assert!(header.contains("'shape': (64, 48)"), "{header}");
    std::fs::create_dir(p.join("t")).unwrap();
    ffmpeg_line(
        p,
        "-noautorotate -i flat.mp4 -vf transpose=cclock -pix_fmt rgb24 -start_number 0 \
         t/phone_%06d.png",
    );
    let (ok, err) = infer(&["t", "--out", "rt", "--outputs", "depth-npy"], p);
    assert!(ok, "{err}");
    assert!(npy == std::fs::read(p.join("rt/phone_000000_depth.npy")).unwrap());
}

#[test]
fn an_interrupted_run_resumes_at_the_first_missing_frame() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=96x32:rate=10 -frames:v 10 -c:v libx264rgb -crf 0 c.mp4",
    );
    let run = |extra: &[&str]| {
        let mut a = vec![
            "c.mp4",
            "--out",
            "o",
            "--outputs",
            "depth-npy",
            "--every",
            "2",
        ];
        a.extend_from_slice(extra);
        let o = Command::cargo_bin("planedepth")
            .unwrap()
            .current_dir(p)
            .args(["infer", "--threads", "1"])
            .args(&a)
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (ok, err) = run(&["--end", "f5"]);
    assert!(ok && err.contains("done 3, skipped 0"), "{err}");
    let first = std::fs::read(p.join("o/c_000002_depth.npy")).unwrap();
    let (ok, err) = run(&[]);
    assert!(ok && err.contains("done 2, skipped 3"), "{err}");
    assert!(first == std::fs::read(p.join("o/c_000002_depth.npy")).unwrap());
    let csv = std::fs::read_to_string(p.join("o/c_frames.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6, "{csv}");
    let rec = std::fs::read_to_string(p.join("o/.planedepth-infer.json")).unwrap();
    for i in [0, 2, 4, 6, 8] {
        assert!(
            rec.contains(&format!("\"c_{i:06}_depth.npy\": \"")),
            "{rec}"
        );
    }
    assert!(
        rec.contains("\"c_frames.csv\": \"") && !rec.contains("null"),
        "{rec}"
    );
    let (ok, err) = run(&[]);
    assert!(ok && err.contains("done 0, skipped 5"), "{err}");
    // A file this tool did not make, named like a frame's output, refuses the run.
    std::fs::write(p.join("o/c_000003_depth.npy"), b"mine").unwrap();
    let (ok, err) = run(&[]);
    assert!(
        !ok && err.contains("not made by planedepth infer") && err.contains("c_000003_depth.npy"),
        "{err}"
    );
    // Other settings: refused without --overwrite.
    std::fs::remove_file(p.join("o/c_000003_depth.npy")).unwrap();
    let (ok, err) = run(&["--post-process", "plain"]);
    assert!(
        !ok && err.contains("--post-process: none -> plain"),
        "{err}"
    );
}

#[test]
fn a_corrupt_clip_writes_the_frames_before_the_error_and_keep_going_goes_on() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=320x240:rate=10,noise=alls=40:allf=t -frames:v 100 -c:v \
         libx264 -pix_fmt yuv420p -movflags +faststart full.mp4",
    );
    let mut bytes = std::fs::read(p.join("full.mp4")).unwrap();
    let at = bytes.len() * 6 / 10;
    bytes[at..at + 2000].fill(0x5a);
    std::fs::write(p.join("bad.mp4"), &bytes).unwrap();
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=96x32:rate=10 -frames:v 3 -c:v libx264rgb -crf 0 good.mp4",
    );
    let args = [
        "bad.mp4",
        "good.mp4",
        "--out",
        "o",
        "--outputs",
        "depth-npy",
        "--every",
        "10",
    ];
    let (ok, err) = infer(&args, p);
    assert!(
        !ok && err.contains("bad.mp4: decode error at frame "),
        "{err}"
    );
    let frame: u64 = err
        .split("decode error at frame ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((20..90).contains(&frame), "{err}");
    let written = names(&p.join("o"));
    let want: Vec<String> = (0..frame.div_ceil(10))
        .map(|i| format!("bad_{:06}_depth.npy", i * 10))
        .chain(["bad_frames.csv".to_string()])
        .collect();
    assert_eq!(written, want, "{err}");
    assert!(
        err.contains("h264") && err.len() < 1500,
        "summarised, not dumped: {err}"
    );
    let (ok, err) = infer(&[&args[..], &["--keep-going"]].concat(), p);
    assert!(
        !ok && err.contains("failed: bad.mp4: decode error at frame"),
        "{err}"
    );
    assert!(
        p.join("o/good_000000_depth.npy").exists() && p.join("o/good_frames.csv").exists(),
        "{err}"
    );
}

#[test]
fn bad_video_inputs_are_clean_errors_with_nothing_written() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::write(p.join("text.mp4"), b"not a video\n").unwrap();
    ffmpeg(p, &["-f", "lavfi", "-i", "sine=d=1", "audio.mp4"]);
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=64x48 -frames:v 0 -c:v mpeg4 zero.avi",
    );
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=64x48:rate=10 -frames:v 3 -c:v libx264 k.mkv",
    );
    let mkv = std::fs::read(p.join("k.mkv")).unwrap();
    let at = mkv
        .windows(15)
        .position(|w| w == b"V_MPEG4/ISO/AVC")
        .unwrap();
    let mut unknown = mkv.clone();
    unknown[at..at + 15].copy_from_slice(b"V_XQZW/ISO/ABCD");
    std::fs::write(p.join("codec.mkv"), unknown).unwrap();
    let fifo = p.join("fifo.mp4");
    assert!(Std::new("mkfifo").arg(&fifo).status().unwrap().success());
    let cases: [(&str, &str); 5] = [
        ("text.mp4", "is not a video FFmpeg can read (mov,mp4,m4a,3gp,3g2,mj2: moov atom not found"),
        ("audio.mp4", "has no video stream (FFmpeg reads it as mov,mp4,m4a,3gp,3g2,mj2 with one stream: audio)"),
        ("zero.avi", "has no frames"),
        ("codec.mkv", "its video codec is unknown to this FFmpeg"),
        ("fifo.mp4", "is a FIFO (named pipe), not a regular file"),
    ];
    for (file, want) in cases {
        let (ok, err) = infer(&[file, "--out", "o"], p);
        assert!(
            !ok && err.contains(&format!("{file}: {want}")),
            "{file}: {err}"
        );
        assert!(names(&p.join("o")).is_empty(), "{file}: nothing written");
    }
    // A 1x1 video works; --end not after --start is a usage error.
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=64x48:rate=10 -frames:v 2 -vf scale=1:1 -c:v ffv1 one.mkv",
    );
    let (ok, err) = infer(
        &["one.mkv", "--out", "one", "--outputs", "depth-npy,color"],
        p,
    );
    assert!(ok, "{err}");
    let npy = std::fs::read(p.join("one/one_000001_depth.npy")).unwrap();
    assert!(String::from_utf8_lossy(&npy[..128]).contains("'shape': (1, 1)"));
    let o = Command::cargo_bin("planedepth")
        .unwrap()
        .current_dir(p)
        .args([
            "infer", "one.mkv", "--out", "x", "--start", "f5", "--end", "f5",
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn without_ffmpeg_videos_fail_naming_what_to_install_and_images_work() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let empty = p.join("empty-path");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(p.join("clip.mp4"), b"whatever").unwrap();
    let png = repo().join("examples/synth_0000.png");
    let run = |args: &[&std::ffi::OsStr], env: &[(&str, &Path)]| {
        let mut c = Command::cargo_bin("planedepth").unwrap();
        c.current_dir(p)
            .env("PATH", &empty)
            .env_remove("PLANEDEPTH_FFMPEG")
            .env_remove("PLANEDEPTH_FFPROBE")
            .args(["infer", "--threads", "1", "--outputs", "depth-npy"])
            .args(args);
        for (k, v) in env {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let os = |s: &str| std::ffi::OsString::from(s);
    let (ok, err) = run(
        &[
            os("clip.mp4").as_os_str(),
            png.as_os_str(),
            &os("--out"),
            &os("o"),
            &os("--keep-going"),
        ],
        &[],
    );
    assert!(
        !ok && err.contains(
            "failed: clip.mp4: reading videos needs FFmpeg's ffmpeg, which is not on PATH"
        ),
        "{err}"
    );
    assert!(err.contains("sudo apt install ffmpeg"), "{err}");
    assert!(
        p.join("o/synth_0000_depth.npy").exists(),
        "the image was done: {err}"
    );
    let (ok, err) = run(&[png.as_os_str(), &os("--out"), &os("i")], &[]);
    assert!(ok && p.join("i/synth_0000_depth.npy").exists(), "{err}");
    let (ok, err) = run(
        &[&os("clip.mp4"), &os("--out"), &os("b")],
        &[("PLANEDEPTH_FFMPEG", &p.join("nope"))],
    );
    assert!(
        !ok && err.contains("PLANEDEPTH_FFMPEG=") && err.contains("not an executable file"),
        "{err}"
    );
}

#[test]
fn the_ffmpeg_child_is_reaped_when_the_reader_stops_early() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    ffmpeg(
        d.path(),
        &[
            "-f",
            "lavfi",
            "-i",
            "testsrc=size=320x240:rate=30",
            "-frames:v",
            "600",
            "-c:v",
            "libx264",
            "long.mp4",
        ],
    );
    let tools = planedepth_cli::video::tools::Tools::find().unwrap();
    let mut r =
        planedepth_cli::video::decode::FrameReader::start(&tools, &d.path().join("long.mp4"), 30.0)
            .unwrap();
    let f = r
        .next(|_, _| planedepth_cli::video::select::Decision::Take)
        .unwrap()
        .unwrap();
    assert_eq!(
        (f.index, f.width, f.height, f.rgb.len()),
        (0, 320, 240, 320 * 240 * 3)
    );
    let pid = r.pid();
    assert!(Path::new(&format!("/proc/{pid}")).exists());
    drop(r);
    assert!(
        !Path::new(&format!("/proc/{pid}")).exists(),
        "ffmpeg {pid} is still there (zombie?)"
    );
}

/// FFmpeg writes `n:1000` (no space) once a frame number fills its column: frames from
/// 1,000 on are read like the others (they once hung the decoder).
#[test]
fn frames_past_a_thousand_are_read() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    ffmpeg_line(
        p,
        "-f lavfi -i testsrc=size=48x16:rate=100 -frames:v 1003 -c:v ffv1 long.mkv",
    );
    let (ok, err) = infer(
        &[
            "long.mkv",
            "--out",
            "o",
            "--start",
            "f998",
            "--outputs",
            "depth-npy",
        ],
        p,
    );
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(p.join("o/long_frames.csv")).unwrap();
    let frames: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(frames, ["998", "999", "1000", "1001", "1002"], "{csv}");
    assert!(p.join("o/long_001002_depth.npy").is_file());
}
