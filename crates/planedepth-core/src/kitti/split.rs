//! KITTI split lists (`splits/*/test_files.txt` etc.): one `date/drive frame side` line per
//! sample, the frame zero-padded to 10 digits or not, the side `l` (camera 2, `image_02`) or
//! `r` (camera 3, `image_03`), as monodepth2's `KITTIDataset` reads them.

use crate::{Error, Result};

/// Which rectified colour camera a split line refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// `l`: the left colour camera, KITTI camera 2.
    Left,
    /// `r`: the right colour camera, KITTI camera 3.
    Right,
}

impl Side {
    /// The KITTI camera index (2 or 3).
    pub fn camera(self) -> u8 {
        match self {
            Side::Left => 2,
            Side::Right => 3,
        }
    }

    /// The image folder name (`image_02` or `image_03`).
    pub fn image_dir(self) -> &'static str {
        match self {
            Side::Left => "image_02",
            Side::Right => "image_03",
        }
    }
}

/// One line of a split list.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitEntry {
    /// `date/drive` folder, e.g. `2011_09_26/2011_09_26_drive_0002_sync`.
    pub folder: String,
    /// Frame index within the drive.
    pub frame: u32,
    /// Camera side.
    pub side: Side,
}

impl SplitEntry {
    /// The date folder (first path component), where the calibration files live.
    pub fn date(&self) -> &str {
        self.folder.split('/').next().unwrap_or(&self.folder)
    }

    /// The drive folder name (last path component).
    pub fn drive(&self) -> &str {
        self.folder.rsplit('/').next().unwrap_or(&self.folder)
    }

    /// The frame as KITTI names its files: 10 digits, zero-padded.
    pub fn frame_name(&self) -> String {
        format!("{:010}", self.frame)
    }
}

/// Parses a split list. Blank lines are skipped; any other line must have exactly three
/// fields: a relative folder, a decimal frame number and `l`/`r`. Errors name `what` and the
/// line number.
pub fn parse_split(text: &str, what: &str) -> Result<Vec<SplitEntry>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let err = |msg: String| Error::Parse {
            what: what.to_string(),
            msg: format!("line {}: {msg}", i + 1),
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let [folder, frame, side] = fields[..] else {
            return Err(err(format!(
                "expected `date/drive frame side`, found {} fields",
                fields.len()
            )));
        };
        if folder.starts_with('/') || folder.split('/').any(|c| c == "..") {
            return Err(err(format!(
                "folder `{folder}` must be relative, without `..`"
            )));
        }
        if frame.is_empty() || !frame.bytes().all(|b| b.is_ascii_digit()) {
            return Err(err(format!("frame `{frame}` is not a number")));
        }
        let frame: u32 = frame
            .parse()
            .map_err(|_| err(format!("frame `{frame}` is out of range")))?;
        let side = match side {
            "l" => Side::Left,
            "r" => Side::Right,
            s => return Err(err(format!("side `{s}` is not `l` or `r`"))),
        };
        out.push(SplitEntry {
            folder: folder.to_string(),
            frame,
            side,
        });
    }
    Ok(out)
}
