//! Tests of [`super`]: the ordered per-sequence writers.

use super::super::encode::{find_ffmpeg, Encoder};
use super::*;

const W: usize = 16;
const H: usize = 16;

/// Lossless RGB video through the system's FFmpeg, or `None` (the test is skipped).
fn tool() -> Option<VideoTool> {
    match find_ffmpeg("test") {
        Ok(ffmpeg) => Some(VideoTool {
            ffmpeg,
            encoder: Encoder::H264RgbLossless,
        }),
        Err(e) => {
            eprintln!("skipped: {e:#}");
            None
        }
    }
}

fn decode(tool: &VideoTool, path: &Path) -> Vec<Vec<u8>> {
    let out = std::process::Command::new(&tool.ffmpeg)
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout.chunks(W * H * 3).map(<[u8]>::to_vec).collect()
}

/// Frame `i`'s maps: its first `i + 1` pixels are ground (so the video says which
/// frame came where), disparity `1 + i` everywhere (depth `10 / (1 + i)`).
fn maps(i: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let ground = (0..W * H).map(|k| if k <= i { 1.0 } else { 0.0 }).collect();
    let disp = vec![1.0 + i as f32; W * H];
    let depth = disp.iter().map(|d| 10.0 / d).collect();
    (depth, disp, ground)
}

fn frame<'a>(m: &'a (Vec<f32>, Vec<f32>, Vec<f32>)) -> Frame<'a> {
    Frame {
        width: W,
        height: H,
        depth: &m.0,
        disp: &m.1,
        ground_prob: &m.2,
        confidence: &[],
        rgb: &[],
        intrinsics: [10.0, 10.0, 8.0, 8.0],
    }
}

fn writers(
    tool: &VideoTool,
    dir: &Path,
    n: u64,
    range: Option<DepthRange>,
) -> (SequenceWriters, Arc<Sequence>) {
    let seq = Arc::new(Sequence {
        rel_stem: PathBuf::from("seq"),
        source: dir.join("frames"),
        fps: 5.0,
        frames: Some(n),
    });
    let settings = VideoSettings {
        tool: tool.clone(),
        kinds: vec![OutputKind::GroundVideo],
        out_dir: dir.to_path_buf(),
        pictures: PictureOptions {
            legend: false,
            depth_range: range,
        },
    };
    let w = SequenceWriters::new(settings, vec![(seq.clone(), (0..n).collect())], 1);
    (w, seq)
}

fn sf(seq: &Arc<Sequence>, index: u64) -> SeqFrame {
    SeqFrame {
        seq: seq.clone(),
        index,
        time_s: index as f64 / seq.fps,
    }
}

#[test]
fn frames_done_out_of_order_are_encoded_in_order() {
    let Some(tool) = tool() else { return };
    let order = [2usize, 0, 4, 1, 3, 6, 5, 9, 7, 8, 11, 10];
    // With --depth-range (drawn at once) and without (held until the scale is set).
    for range in [
        Some(DepthRange {
            min_m: 1.0,
            max_m: 20.0,
        }),
        None,
    ] {
        let d = tempfile::tempdir().unwrap();
        let (w, seq) = writers(&tool, d.path(), order.len() as u64, range);
        for &i in &order {
            let m = maps(i);
            w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
        }
        let out = w.finish();
        assert_eq!(out.len(), 1);
        let files = out[0].result.clone().unwrap();
        assert_eq!(files, vec![d.path().join("seq_ground.mp4")]);
        assert_eq!(out[0].frames, order.len() as u64);
        let frames = decode(&tool, &files[0]);
        assert_eq!(frames.len(), order.len());
        for (i, f) in frames.iter().enumerate() {
            let white = f.chunks(3).filter(|p| p == &[255, 255, 255]).count();
            assert_eq!(white, i + 1, "video frame {i}");
        }
        // Without --depth-range the scale is that of the first 8 frames: the nearest
        // depth 10/8 m (frame 7), the farthest 10 m (frame 0).
        if range.is_none() {
            let r = out[0].depth_range.unwrap();
            assert!((r.min_m - 1.25).abs() < 1e-5 && (r.max_m - 10.0).abs() < 1e-5);
        }
        let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "only the video is left");
    }
}

#[test]
fn a_failed_frame_fails_the_video_and_nothing_waits_for_it() {
    let Some(tool) = tool() else { return };
    let d = tempfile::tempdir().unwrap();
    let range = Some(DepthRange {
        min_m: 1.0,
        max_m: 20.0,
    });
    let (w, seq) = writers(&tool, d.path(), 6, range);
    for i in [0, 1, 3] {
        let m = maps(i);
        w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
    }
    w.frame_failed(&sf(&seq, 2), Path::new("frames/2.png"));
    for i in [4, 5] {
        let m = maps(i);
        w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
    }
    let out = w.finish();
    let e = out[0].result.clone().unwrap_err();
    assert!(e.contains("frame 2 (frames/2.png) failed"), "{e}");
    assert_eq!(
        std::fs::read_dir(d.path()).unwrap().count(),
        0,
        "no video, no temporary"
    );
    // A sequence whose last frames never came fails when the run ends.
    let (w, seq) = writers(&tool, d.path(), 3, range);
    let m = maps(0);
    w.frame_done(&sf(&seq, 0), Path::new("x.png"), &frame(&m));
    let e = w.finish()[0].result.clone().unwrap_err();
    assert!(e.contains("only 1 of its 3 frames"), "{e}");
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
}

#[test]
fn the_reorder_buffer_is_bounded() {
    let Some(tool) = tool() else { return };
    let d = tempfile::tempdir().unwrap();
    let range = Some(DepthRange {
        min_m: 1.0,
        max_m: 20.0,
    });
    let n = 40u64;
    let (w, seq) = writers(&tool, d.path(), n, range);
    assert_eq!(w.max_pending(), SCALE_FRAMES + 4);
    // Frame 0 never comes: the frames after it may not pile up.
    for i in 1..n as usize {
        let m = maps(i % 200);
        w.frame_done(&sf(&seq, i as u64), Path::new("x.png"), &frame(&m));
    }
    let e = w.finish()[0].result.clone().unwrap_err();
    assert!(e.contains("the reorder bound"), "{e}");
}

#[test]
fn the_scale_spans_the_first_frames() {
    let (a, b) = (maps(0), maps(3));
    let r = scale_of([frame(&a), frame(&b)]).unwrap();
    assert_eq!((r.min_m, r.max_m), (2.5, 10.0));
    let none = (vec![0.0; 4], vec![0.0; 4], vec![]);
    let f = Frame {
        width: 2,
        height: 2,
        ..frame(&none)
    };
    assert_eq!(scale_of([f]), None);
}
