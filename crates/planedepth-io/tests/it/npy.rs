//! `.npy` encoding/decoding: byte-exact agreement with `np.save` (numpy 2.4) and round trips.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
use planedepth_io::npy::{decode_f32, encode_f32, NpyArray};

/// Header `np.save` writes (for a (2, 3) float32 array: padded to 128 bytes in total).
fn numpy_header(descr: &str, shape: &str) -> Vec<u8> {
    super::npy_bytes(descr, shape, &[])
}

#[test]
fn encode_matches_numpy_bytes() {
    let data: Vec<f32> = (0..6).map(|i| i as f32).collect();
    let bytes = encode_f32(&[2, 3], &data).unwrap();
    // np.save(np.arange(6, dtype='<f4').reshape(2, 3)): 152 bytes, header "...(2, 3), }" + pad.
    let mut expected = numpy_header("<f4", "(2, 3)");
    assert_eq!(expected.len(), 128);
    expected.extend_from_slice(&[
        0, 0, 0, 0, 0, 0, 128, 63, 0, 0, 0, 64, 0, 0, 64, 64, 0, 0, 128, 64, 0, 0, 160, 64,
    ]);
    assert_eq!(bytes, expected);
}

#[test]
fn encode_one_d_and_scalar_shapes() {
    let b = encode_f32(&[3], &[1.0, 2.0, 3.0]).unwrap();
    assert!(String::from_utf8_lossy(&b[10..128]).contains("'shape': (3,)"));
    let s = encode_f32(&[], &[1.5]).unwrap();
    assert!(String::from_utf8_lossy(&s[10..128]).contains("'shape': ()"));
    assert_eq!(decode_f32(&s, "s").unwrap().data, vec![1.5]);
    assert!(encode_f32(&[2, 2], &[1.0; 3]).is_err());
}

#[test]
fn decode_numpy_f8_bytes() {
    // np.save(np.array([0.5, -1.25, 3e-40], dtype='<f8'))
    let mut bytes = numpy_header("<f8", "(3,)");
    bytes.extend_from_slice(&[
        0, 0, 0, 0, 0, 0, 224, 63, 0, 0, 0, 0, 0, 0, 244, 191, 107, 3, 51, 59, 57, 34, 186, 55,
    ]);
    let a = decode_f32(&bytes, "x.npy").unwrap();
    assert_eq!(a.shape, vec![3]);
    assert_eq!(a.data[0], 0.5);
    assert_eq!(a.data[1], -1.25);
    assert_eq!(a.data[2], 3e-40f64 as f32);
}

#[test]
fn round_trip_various_shapes() {
    for shape in [vec![0usize], vec![1, 1], vec![4, 5, 6], vec![375, 1242]] {
        let n: usize = shape.iter().product();
        let data: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin() * 80.0).collect();
        let bytes = encode_f32(&shape, &data).unwrap();
        assert_eq!((bytes.len() - 4 * n) % 64, 0);
        let back = decode_f32(&bytes, "rt").unwrap();
        assert_eq!(back, NpyArray { shape, data });
    }
}

#[test]
fn decode_accepts_version_2_and_reordered_keys() {
    let h = "{'shape': (2,), 'fortran_order': False, 'descr': '<f4'}\n";
    let mut b = b"\x93NUMPY\x02\x00".to_vec();
    b.extend_from_slice(&(h.len() as u32).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(&2.0f32.to_le_bytes());
    b.extend_from_slice(&(-3.0f32).to_le_bytes());
    assert_eq!(decode_f32(&b, "v2").unwrap().data, vec![2.0, -3.0]);
}

#[test]
fn fortran_order_is_returned_in_c_order() {
    // (2, 3) in Fortran order stores column after column: element (i, j) at i + 2 j.
    let c = encode_f32(&[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    let header_end = c.len() - 6 * 4;
    let text = String::from_utf8_lossy(&c[10..header_end]).replace("False", "True ");
    let mut f = c[..10].to_vec();
    f.extend_from_slice(text.as_bytes());
    f.extend_from_slice(&c[header_end..]);
    let back = decode_f32(&f, "f.npy").unwrap();
    assert_eq!(back.shape, vec![2, 3]);
    assert_eq!(back.data, vec![0.0, 2.0, 4.0, 1.0, 3.0, 5.0]);
    // In-place readers still refuse it (they would read it transposed).
    let e = planedepth_io::npy::parse_layout(&f, "f.npy").unwrap_err();
    assert!(e.to_string().contains("f.npy: Fortran-order"), "{e}");
}

fn err(bytes: &[u8]) -> String {
    decode_f32(bytes, "bad.npy").unwrap_err().to_string()
}

#[test]
fn decode_errors_name_the_input_and_problem() {
    let good = encode_f32(&[2, 2], &[1.0; 4]).unwrap();
    assert!(err(b"hello").contains("bad.npy: not a .npy file"));
    assert!(err(&good[..good.len() - 1]).contains("needs 16 data bytes but the file has 15"));
    let mut v9 = good.clone();
    v9[6] = 9;
    assert!(err(&v9).contains("unsupported .npy version 9.0"));
    let swap = |from: &str, to: &str| {
        let s = String::from_utf8_lossy(&good[10..128]).replace(from, to);
        let mut b = good[..10].to_vec();
        b.extend_from_slice(s.as_bytes());
        b.extend_from_slice(&good[128..]);
        b
    };
    assert!(err(&swap("<f4", "<i4")).contains("unsupported dtype '<i4'"));
    assert!(err(&swap("<f4", ">f4")).contains("unsupported dtype '>f4'"));
    assert!(err(&swap("(2, 2)", "(2, x)")).contains("malformed .npy header"));
    assert!(err(&swap("(2, 2)", "(99999999999999999999, 2)")).contains("malformed"));
    let huge = swap("(2, 2)", "(4294967296, 4294967296)");
    assert!(err(&huge).contains("too large"));
    let mut short_hdr = good.clone();
    short_hdr[8] = 255;
    short_hdr.truncate(100);
    assert!(err(&short_hdr).contains("truncated .npy header"));
}

/// A writer that fails every write after `room` bytes and counts the writes tried after its
/// first failure.
struct Full {
    inner: std::io::Cursor<Vec<u8>>,
    room: usize,
    failed: bool,
    after_failure: std::rc::Rc<std::cell::Cell<usize>>,
}

impl std::io::Write for Full {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.failed {
            self.after_failure.set(self.after_failure.get() + 1);
        }
        if self.inner.get_ref().len() + buf.len() > self.room {
            self.failed = true;
            return Err(std::io::Error::other("disk full"));
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl std::io::Seek for Full {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn an_npz_is_not_written_again_after_a_failed_write() {
    let data: Vec<f32> = (0..128 * 128).map(|i| (i as f32 * 0.731).sin()).collect();
    let npy = encode_f32(&[128, 128], &data).unwrap();
    // Directly, and behind a buffer (whose seeks flush, so a seek fails too).
    for (room, buffered) in [(200, false), (200, true), (60_000, true)] {
        let after_failure = std::rc::Rc::new(std::cell::Cell::new(0));
        let full = Full {
            inner: std::io::Cursor::new(Vec::new()),
            room,
            failed: false,
            after_failure: after_failure.clone(),
        };
        let w: Box<dyn WriteSeek> = if buffered {
            Box::new(std::io::BufWriter::new(full))
        } else {
            Box::new(full)
        };
        let mut npz = planedepth_io::store::NpzWriter::new(w);
        let e = match npz.add("a", &npy).and_then(|()| npz.add("b", &npy)) {
            Err(e) => {
                drop(npz);
                e
            }
            Ok(()) => npz.finish().map(|_| ()).unwrap_err(),
        };
        assert!(
            e.to_string().contains("cannot write the .npz archive"),
            "{e}"
        );
        assert_eq!(after_failure.get(), 0, "room {room}, buffered {buffered}");
    }
}

trait WriteSeek: std::io::Write + std::io::Seek {}
impl<T: std::io::Write + std::io::Seek> WriteSeek for T {}
