//! The fast velodyne path of `export-gt` into a directory: the depth map is projected
//! straight into the bytes of its `.npy` file (kept all zero between frames, so only the
//! pixels that points land on are written and then cleared), and the file is written
//! without the 4 KiB pages that hold only zeros (they become holes, which read back as
//! zeros: the file's content is the same bytes). Velodyne ground truth has no points in
//! the upper third of the image, so this saves about a third of the file writing.

use std::fs;
use std::os::unix::fs::FileExt;
use std::path::Path;

use anyhow::{Context, Result};
use planedepth_core::kitti::VeloProjection;
use planedepth_io::le::{velodyne_clear_le, velodyne_depth_le_with, LeDepthScratch};
use planedepth_io::npy;

/// Granularity of the skipped zero ranges (the usual file-system block and page size).
const PAGE: usize = 4096;

/// Per-thread state: `npy` is header + data, its data all zero between frames.
#[derive(Default)]
pub struct SparseNpy {
    npy: Vec<u8>,
    header_len: usize,
    velo: LeDepthScratch,
    pages: Vec<bool>,
}

impl SparseNpy {
    /// Projects `points` with `proj` into the buffer (see the module doc).
    pub fn project(
        &mut self,
        proj: &VeloProjection,
        points: impl IntoIterator<Item = [f32; 4]>,
    ) -> Result<()> {
        let header = npy::f32_header(&[proj.height, proj.width])?;
        let total = header.len() + 4 * proj.width * proj.height;
        if self.npy.len() != total || self.npy[..header.len()] != header[..] {
            self.npy.clear();
            self.npy.extend_from_slice(&header);
            self.npy.resize(total, 0);
        }
        self.header_len = header.len();
        velodyne_depth_le_with(proj, points, &mut self.velo, &mut self.npy[header.len()..])?;
        Ok(())
    }

    /// Writes the projected file to `path` (skipping zero pages), then clears the written
    /// pixels again, also when writing fails.
    pub fn write_and_clear(&mut self, path: &Path) -> Result<()> {
        let r = self.write(path);
        velodyne_clear_le(&mut self.velo, &mut self.npy[self.header_len..]);
        r.with_context(|| format!("cannot write {}", path.display()))
    }

    fn write(&mut self, path: &Path) -> std::io::Result<()> {
        let n_pages = self.npy.len().div_ceil(PAGE);
        self.pages.clear();
        self.pages.resize(n_pages, false);
        if let Some(p) = self.pages.first_mut() {
            *p = true; // the header
        }
        for i in self.velo.touched() {
            self.pages[(self.header_len + 4 * i) / PAGE] = true;
        }
        let f = fs::File::create(path)?;
        let mut p = 0;
        while p < n_pages {
            if !self.pages[p] {
                p += 1;
                continue;
            }
            let start = p;
            while p < n_pages && self.pages[p] {
                p += 1;
            }
            let (a, b) = (start * PAGE, (p * PAGE).min(self.npy.len()));
            f.write_all_at(&self.npy[a..b], a as u64)?;
        }
        f.set_len(self.npy.len() as u64)
    }
}
