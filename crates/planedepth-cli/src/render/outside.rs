//! The part of a frame outside the band the network saw (`--fit crop`): its disparity is
//! NaN, and the pictures grey it out, so that no one reads a colour there as depth. Maps
//! are hatched in two greys; the input's colours (panel) are kept, dimmed and desaturated.

/// The two greys of the hatching, and the grey of `_ground.png` outside the band (the
/// mask is 0 or 255 inside it).
pub const HATCH: [u8; 2] = [72, 112];
/// `_ground.png`'s value outside the band.
pub const GROUND_OUTSIDE: u8 = 128;

/// Whether pixel `i` lies outside the band (its disparity is NaN).
pub fn is_outside(disp: &[f32], i: usize) -> bool {
    disp.get(i).is_some_and(|d| d.is_nan())
}

/// Whether any pixel lies outside the band.
pub fn any(disp: &[f32]) -> bool {
    disp.iter().any(|d| d.is_nan())
}

/// The hatching grey at pixel `(x, y)`: diagonal stripes 4 pixels wide.
pub fn hatch(x: usize, y: usize) -> u8 {
    HATCH[((x + y) / 4) % 2]
}

/// Hatches the pixels outside the band of an interleaved RGB map `w` wide.
pub fn hatch_rgb(rgb: &mut [u8], disp: &[f32], w: usize) {
    if !any(disp) {
        return;
    }
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        if is_outside(disp, i) {
            let g = hatch(i % w.max(1), i / w.max(1));
            px.copy_from_slice(&[g, g, g]);
        }
    }
}

/// Hatches the pixels outside the band of a grey map `w` wide.
pub fn hatch_grey(grey: &mut [u8], disp: &[f32], w: usize) {
    if !any(disp) {
        return;
    }
    for (i, g) in grey.iter_mut().enumerate() {
        if is_outside(disp, i) {
            *g = hatch(i % w.max(1), i / w.max(1));
        }
    }
}

/// Dims and desaturates the input's colours outside the band (its luma at 40 %, on grey).
pub fn dim_rgb(rgb: &mut [u8], disp: &[f32]) {
    if !any(disp) {
        return;
    }
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        if is_outside(disp, i) {
            let luma = 0.299 * px[0] as f32 + 0.587 * px[1] as f32 + 0.114 * px[2] as f32;
            let g = (60.0 + 0.4 * luma).round().clamp(0.0, 255.0) as u8;
            px.copy_from_slice(&[g, g, g]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_pixels_outside_change() {
        let disp = [1.0, f32::NAN, 2.0, f32::NAN];
        let mut rgb = vec![200u8; 12];
        hatch_rgb(&mut rgb, &disp, 2);
        assert_eq!(&rgb[..3], &[200; 3]);
        assert_eq!(&rgb[3..6], &[hatch(1, 0); 3]);
        let mut grey = vec![9u8; 4];
        hatch_grey(&mut grey, &disp, 2);
        assert_eq!(grey, [9, hatch(1, 0), 9, hatch(1, 1)]);
        let mut input = vec![255u8; 12];
        dim_rgb(&mut input, &disp);
        assert_eq!(&input[3..6], &[162; 3]);
        assert_eq!(&input[6..9], &[255; 3]);
    }
}
