//! `planedepth infer`'s video outputs: `--as-video` directories of frames become
//! `<stem>_color.mp4` … that FFmpeg decodes with the right frame count, size and rate; the
//! colour video is `_color.png` on one fixed scale (compared byte for byte through a
//! lossless encode); a failed frame leaves no video; no FFmpeg is an error before any work.
//! Tests that need FFmpeg are skipped (with the reason) when it is absent.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command as Std;

use assert_cmd::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cmd() -> Command {
    let mut c = Command::cargo_bin("planedepth").unwrap();
    c.current_dir(repo())
        .env_remove("ORT_DYLIB_PATH")
        .env_remove("PLANEDEPTH_MODEL")
        .env_remove("PLANEDEPTH_FFMPEG")
        .env_remove("PLANEDEPTH_VIDEO_LOSSLESS");
    c
}

fn run(c: &mut Command) -> (bool, String, String) {
    let o = c.output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Whether FFmpeg and ffprobe run here; says why not when they do not.
fn have_ffmpeg() -> bool {
    let ok = ["ffmpeg", "ffprobe"].iter().all(|b| {
        Std::new(b)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if !ok {
        eprintln!("skipped: ffmpeg/ffprobe are not on PATH");
    }
    ok
}

/// `n` frames `0000.png` … in `dir`: the examples' four synthetic frames, in turn.
fn frames(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    let ex = ["0000", "0012", "0024", "0036"];
    for i in 0..n {
        let src = repo().join(format!("examples/synth_{}.png", ex[i % 4]));
        std::fs::copy(src, dir.join(format!("{i:04}.png"))).unwrap();
    }
}

/// `(codec, width, height, rate, frames)` of a video's first stream.
fn probe(p: &Path) -> (String, u32, u32, String, u64) {
    let o = Std::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-count_frames"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,r_frame_rate,nb_read_frames",
        ])
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(p)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let get = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{k}=")))
            .expect("ffprobe names every field asked for")
            .to_string()
    };
    (
        get("codec_name"),
        get("width").parse().unwrap(),
        get("height").parse().unwrap(),
        get("r_frame_rate"),
        get("nb_read_frames").parse().unwrap(),
    )
}

/// The frames of a video as RGB bytes, each `w × h × 3`.
fn decode(p: &Path, w: usize, h: usize) -> Vec<Vec<u8>> {
    let o = Std::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(p)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.stdout.len() % (w * h * 3), 0);
    o.stdout.chunks(w * h * 3).map(<[u8]>::to_vec).collect()
}

/// The top-left `w × h` of a `vw`-wide RGB frame.
fn crop(frame: &[u8], vw: usize, w: usize, h: usize) -> Vec<u8> {
    (0..h)
        .flat_map(|y| frame[y * vw * 3..(y * vw + w) * 3].to_vec())
        .collect()
}

fn even(v: u32) -> u32 {
    v + v % 2
}

/// The names in `dir` (none when it does not exist).
fn names_in(dir: &Path) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<String> = rd
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn as_video_writes_videos_of_the_frames_count_size_and_rate() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("2011_09_26_drive_0001_sync/image_02/data");
    frames(&data, 6);
    let out = d.path().join("out");
    let infer = || {
        let mut c = cmd();
        c.args([
            "infer",
            "--as-video",
            "--fps",
            "5",
            "--threads",
            "2",
            "--json",
        ])
        .args([
            "--outputs",
            "color,ground,panel,color-video,ground-video,panel-video",
        ])
        .arg(&data)
        .arg("--out")
        .arg(&out);
        c
    };
    let (ok, stdout, err) = run(&mut infer());
    assert!(ok, "{err}");
    assert!(
        err.contains("videos: H.264 (libx264"),
        "the encoder is said: {err}"
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["video_encoder"], "libx264");
    assert_eq!(v["videos"][0]["frames"], 6);
    assert_eq!(v["videos"][0]["fps"], 5.0);
    let stem = "2011_09_26_drive_0001_sync_image_02_data";
    assert_eq!(v["videos"][0]["sequence"], stem);
    for (kind, png) in [("color", "color"), ("ground", "ground"), ("panel", "panel")] {
        let video = out.join(format!("{stem}_{kind}.mp4"));
        let pic = image::open(out.join(format!("0003_{png}.png"))).unwrap();
        let (codec, w, h, rate, n) = probe(&video);
        assert_eq!(codec, "h264", "{kind}");
        assert_eq!((w, h), (even(pic.width()), even(pic.height())), "{kind}");
        assert_eq!(rate, "5/1", "{kind}");
        assert_eq!(n, 6, "{kind}");
    }
    // 621 wide: the videos are padded to even sizes.
    assert_eq!(probe(&out.join(format!("{stem}_ground.mp4"))).1, 622);
    assert!(!names_in(&out).iter().any(|n| n.starts_with(".pdtmp")));
    // The record covers the videos: a rerun skips everything and rewrites nothing.
    let record = std::fs::read_to_string(out.join(".planedepth-infer.json")).unwrap();
    assert!(record.contains(&format!("{stem}_panel.mp4")), "{record}");
    let video = out.join(format!("{stem}_color.mp4"));
    let before = std::fs::metadata(&video).unwrap().modified().unwrap();
    let (ok, _, err) = run(&mut infer());
    assert!(ok && err.contains("done 0, skipped 6"), "{err}");
    assert_eq!(
        std::fs::metadata(&video).unwrap().modified().unwrap(),
        before
    );
    // A video removed by hand is made again, from every frame of its sequence.
    std::fs::remove_file(&video).unwrap();
    let (ok, _, err) = run(&mut infer());
    assert!(ok && err.contains("done 6, skipped 0"), "{err}");
    assert_eq!(probe(&video).4, 6);
    // A foreign file under a video's name is not replaced without --overwrite.
    let foreign = d.path().join("out2");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join(format!("{stem}_ground.mp4")), b"mine").unwrap();
    let mut c = cmd();
    c.args(["infer", "--as-video", "--outputs", "ground-video"])
        .arg(&data)
        .arg("--out")
        .arg(&foreign);
    let (ok, _, err) = run(&mut c);
    assert!(!ok && err.contains("not made by planedepth infer"), "{err}");
    assert_eq!(
        std::fs::read(foreign.join(format!("{stem}_ground.mp4"))).unwrap(),
        b"mine"
    );
}

#[test]
fn the_colour_video_is_color_png_on_one_fixed_scale() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let clip = d.path().join("clip");
    frames(&clip, 5);
    let out = d.path().join("out");
    let mut c = cmd();
    c.env("PLANEDEPTH_VIDEO_LOSSLESS", "1")
        .args([
            "infer",
            "--as-video",
            "--json",
            "--outputs",
            "color,color-video",
        ])
        .arg(&clip)
        .arg("--out")
        .arg(&out);
    let (ok, stdout, err) = run(&mut c);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["video_encoder"], "libx264rgb");
    // No --depth-range: the scale of the first frames, said on stderr and in --json.
    let range = &v["videos"][0]["depth_range"];
    let (near, far) = (range[0].as_f64().unwrap(), range[1].as_f64().unwrap());
    assert!(0.0 < near && near < far, "{range}");
    assert!(err.contains("fixed depth scale of"), "{err}");
    // `_color.png` of the same frames with that --depth-range.
    let fixed = d.path().join("fixed");
    let mut c = cmd();
    c.args(["infer", "--outputs", "color", "-q", "--depth-range"])
        .arg(format!("{near},{far}"))
        .arg(&clip)
        .arg("--out")
        .arg(&fixed);
    let (ok, _, err) = run(&mut c);
    assert!(ok, "{err}");
    let png0 = image::open(fixed.join("0000_color.png")).unwrap().to_rgb8();
    let (w, h) = (png0.width() as usize, png0.height() as usize);
    let (vw, vh) = (even(w as u32) as usize, even(h as u32) as usize);
    let video = decode(&out.join("clip_color.mp4"), vw, vh);
    assert_eq!(video.len(), 5);
    let mut own_differs = false;
    for (i, frame) in video.iter().enumerate() {
        let want = image::open(fixed.join(format!("{i:04}_color.png")))
            .unwrap()
            .to_rgb8();
        assert!(
            crop(frame, vw, w, h) == want.as_raw().as_slice(),
            "video frame {i}"
        );
        // The padding is black.
        assert!(frame[(vw - 1) * 3..vw * 3].iter().all(|&b| b == 0));
        let own = image::open(out.join(format!("{i:04}_color.png")))
            .unwrap()
            .to_rgb8();
        own_differs |= own.as_raw() != want.as_raw();
    }
    assert!(own_differs, "some frame's own scale is not the clip's");
}

#[test]
fn a_failed_frame_leaves_no_video() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let clip = d.path().join("clip");
    frames(&clip, 5);
    std::fs::write(clip.join("0002.png"), b"not a png").unwrap();
    for keep_going in [true, false] {
        let out = d.path().join(format!("out{keep_going}"));
        let mut c = cmd();
        c.args([
            "infer",
            "--as-video",
            "--outputs",
            "color,color-video,ground-video",
        ])
        .arg(&clip)
        .arg("--out")
        .arg(&out);
        if keep_going {
            c.arg("--keep-going");
        }
        let (ok, _, err) = run(&mut c);
        assert!(!ok, "{err}");
        let names = names_in(&out);
        assert!(!names.iter().any(|n| n.ends_with(".mp4")), "{names:?}");
        assert!(!names.iter().any(|n| n.starts_with(".pdtmp")), "{names:?}");
        if keep_going {
            assert!(
                err.contains("no video written for clip: frame 2") && err.contains("0002.png"),
                "{err}"
            );
            assert!(
                err.contains("1 of 5 inputs and the videos of 1 sequence failed"),
                "{err}"
            );
            for i in [0, 1, 3, 4] {
                assert!(names.contains(&format!("{i:04}_color.png")), "{names:?}");
            }
        }
        if !keep_going {
            assert!(
                err.contains("0002.png: is not a PNG"),
                "the frame's error: {err}"
            );
        }
        // The record says nothing of videos that are not there.
        if let Ok(r) = std::fs::read_to_string(out.join(".planedepth-infer.json")) {
            assert!(!r.contains(".mp4"), "{r}");
        }
    }
}

#[test]
fn video_outputs_need_ffmpeg_a_sequence_and_no_shard() {
    let d = tempfile::tempdir().unwrap();
    let clip = d.path().join("clip");
    frames(&clip, 2);
    let out = d.path().join("out");
    let mut c = cmd();
    c.env("PLANEDEPTH_FFMPEG", d.path().join("no-ffmpeg"))
        .args(["infer", "--as-video", "--outputs", "color,color-video"])
        .arg(&clip)
        .arg("--out")
        .arg(&out);
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--outputs color-video needs FFmpeg")
            && err.contains("apt-get install ffmpeg"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let mut c = cmd();
    c.env("PATH", "")
        .args(["infer", "--as-video", "--outputs", "panel-video"])
        .arg(&clip)
        .arg("--out")
        .arg(&out);
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no `ffmpeg` on PATH"), "{err}");
    assert!(!out.exists(), "nothing written");
    if !have_ffmpeg() {
        return;
    }
    for (extra, what) in [
        (&["--shard", "0/2"][..], "cannot go with --shard"),
        (&[][..], "no input is part of one"),
    ] {
        let mut c = cmd();
        c.args(["infer", "--outputs", "ground-video"])
            .args(extra)
            .arg(clip.join("0000.png"))
            .arg("--out")
            .arg(&out);
        let o = c.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(what), "{err}");
        assert!(!out.exists(), "nothing written");
    }
    // --fps is for --as-video.
    let mut c = cmd();
    c.args(["infer", "--fps", "5", "--out"])
        .arg(&out)
        .arg(&clip);
    assert_eq!(c.output().unwrap().status.code(), Some(2));
}

/// A lossless 15 fps clip of `n` frames (the examples' frames in turn) made with FFmpeg.
fn clip(dir: &Path, n: usize) -> PathBuf {
    let src = dir.join("src");
    frames(&src, n);
    let clip = dir.join("drive.mkv");
    let o = Std::new("ffmpeg")
        .args(["-v", "error", "-framerate", "15", "-i"])
        .arg(src.join("%04d.png"))
        .args(["-c:v", "ffv1", "-pix_fmt", "bgr0"])
        .arg(&clip)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(src).unwrap();
    clip
}

#[test]
fn a_video_input_gets_its_videos_at_its_rate_over_every_and_they_resume() {
    if !have_ffmpeg() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let clip = clip(d.path(), 12);
    let out = d.path().join("out");
    let infer = |extra: &[&str]| {
        let mut c = cmd();
        c.args(["infer", "--threads", "1", "--every", "2", "--json"])
            .args(["--outputs", "depth-npy,color,color-video,ground-video"])
            .args(extra)
            .arg(&clip)
            .arg("--out")
            .arg(&out);
        run(&mut c)
    };
    let (ok, stdout, err) = infer(&[]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["done"], 6, "{stdout}");
    assert_eq!(v["videos"][0]["frames"], 6, "{stdout}");
    assert_eq!(v["videos"][0]["fps"], 7.5, "{stdout}");
    let png = image::open(out.join("drive_000000_color.png")).unwrap();
    for (name, w, h) in [
        ("drive_color.mp4", png.width(), png.height()),
        ("drive_ground.mp4", 621, 188),
    ] {
        let (_, vw, vh, rate, n) = probe(&out.join(name));
        assert_eq!(
            (vw, vh, rate.as_str(), n),
            (even(w), even(h), "15/2", 6),
            "{name}"
        );
    }
    // Everything made: nothing to do. The videos are in the record.
    let rec = std::fs::read_to_string(out.join(".planedepth-infer.json")).unwrap();
    assert!(
        rec.contains("\"drive_color.mp4\": \"") && !rec.contains("null"),
        "{rec}"
    );
    let (ok, stdout, err) = infer(&[]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(
        (v["done"].as_u64(), v["skipped"].as_u64()),
        (Some(0), Some(6))
    );
    // A video gone: every frame is processed again (a video needs them all) and it is back.
    std::fs::remove_file(out.join("drive_color.mp4")).unwrap();
    let (ok, stdout, err) = infer(&[]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["done"], 6, "{stdout}");
    assert_eq!(probe(&out.join("drive_color.mp4")).4, 6);
    // A video this tool did not make is refused, named, and left alone.
    std::fs::write(out.join("drive_panel.mp4"), b"mine").unwrap();
    let mut c = cmd();
    c.args(["infer", "-q", "--every", "2", "--outputs", "panel-video"])
        .arg(&clip)
        .arg("--out")
        .arg(&out);
    let (ok, _, err) = run(&mut c);
    assert!(
        !ok && err.contains("drive_panel.mp4") && err.contains("not made by planedepth infer"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("drive_panel.mp4")).unwrap(), b"mine");
}
