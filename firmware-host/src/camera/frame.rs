//! Video frames, pixel-format conversion and JPEG encoding.
//!
//! The recorder stores every camera stream as JPEG: a UVC camera delivering MJPEG is
//! stored byte for byte (no decode, no re-encode, no quality loss, almost no CPU), and
//! YUYV or rendered RGB is converted and encoded once. Encoding uses the pure-Rust
//! `jpeg-encoder` crate (AVX2 paths with runtime detection), 4:2:0 chroma below
//! quality 90 like most camera firmware.
//!
//! YUYV from V4L2 is BT.601 with *limited* ("studio") range, Y in 16–235 and Cb/Cr in
//! 16–240, which is what UVC devices send unless told otherwise; the conversion uses
//! the usual 8-bit fixed-point coefficients.

use super::CameraDeviceError;
use std::fmt;
use std::path::{Path, PathBuf};

/// JPEG quality used when none is given.
pub const DEFAULT_JPEG_QUALITY: u8 = 85;

/// Pixel layout of [`Frame::data`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum PixelFormat {
    /// One complete JPEG image (as delivered by MJPEG cameras).
    Mjpeg,
    /// Packed 4:2:2 `Y0 U Y1 V`, two bytes per pixel, BT.601 limited range.
    Yuyv,
    /// Packed `R G B`, three bytes per pixel, row-major, no padding.
    Rgb8,
}

impl PixelFormat {
    /// The V4L2 fourcc (`MJPG`, `YUYV`, `RGB3`).
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Rgb8 => *b"RGB3",
        }
    }

    /// Lower-case name (`"mjpeg"`, `"yuyv"`, `"rgb8"`).
    pub fn as_str(self) -> &'static str {
        match self {
            PixelFormat::Mjpeg => "mjpeg",
            PixelFormat::Yuyv => "yuyv",
            PixelFormat::Rgb8 => "rgb8",
        }
    }

    /// Exact data length of an uncompressed `width × height` image (`None` for MJPEG).
    pub fn packed_len(self, width: u32, height: u32) -> Option<usize> {
        let px = (width as usize).checked_mul(height as usize)?;
        match self {
            PixelFormat::Mjpeg => None,
            PixelFormat::Yuyv => px.checked_mul(2),
            PixelFormat::Rgb8 => px.checked_mul(3),
        }
    }
}

impl fmt::Display for PixelFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One image from a camera.
#[derive(Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Layout of `data`.
    pub format: PixelFormat,
    /// Pixel data or one JPEG image.
    pub data: Vec<u8>,
    /// Frame counter of the device; gaps mean frames lost before delivery.
    pub sequence: u32,
    /// Device timestamp, nanoseconds: the V4L2 buffer timestamp (CLOCK_MONOTONIC on
    /// uvcvideo) or the emulator's device clock.
    pub device_time_ns: u64,
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("format", &self.format)
            .field("data_len", &self.data.len())
            .field("sequence", &self.sequence)
            .field("device_time_ns", &self.device_time_ns)
            .finish()
    }
}

impl Frame {
    /// Checks that `data` has the exact size of the format (JPEG: starts with SOI).
    pub fn validate(&self) -> Result<(), CameraDeviceError> {
        match self.format.packed_len(self.width, self.height) {
            Some(expected) if expected != self.data.len() => Err(CameraDeviceError::BadFrameSize {
                width: self.width,
                height: self.height,
                format: self.format,
                expected,
                actual: self.data.len(),
            }),
            Some(_) if self.format == PixelFormat::Yuyv && !self.width.is_multiple_of(2) => {
                Err(CameraDeviceError::OddYuyvWidth { width: self.width })
            }
            Some(_) => Ok(()),
            None if self.data.starts_with(&[0xFF, 0xD8]) => Ok(()),
            None => Err(CameraDeviceError::NotJpeg { len: self.data.len() }),
        }
    }

    /// The same image as packed RGB (`Rgb8` is cloned; `Mjpeg` is not decoded here).
    pub fn to_rgb8(&self) -> Result<Frame, CameraDeviceError> {
        self.validate()?;
        let data = match self.format {
            PixelFormat::Rgb8 => self.data.clone(),
            PixelFormat::Yuyv => yuyv_to_rgb(&self.data, self.width, self.height, self.width * 2)?,
            PixelFormat::Mjpeg => {
                return Err(CameraDeviceError::Unsupported { what: "decoding MJPEG frames".to_string() })
            }
        };
        Ok(Frame { data, format: PixelFormat::Rgb8, ..self.header() })
    }

    /// The same image as JPEG; an `Mjpeg` frame is returned unchanged.
    pub fn to_jpeg(&self, quality: u8) -> Result<Frame, CameraDeviceError> {
        self.validate()?;
        let data = match self.format {
            PixelFormat::Mjpeg => self.data.clone(),
            PixelFormat::Rgb8 => encode_jpeg_rgb(&self.data, self.width, self.height, quality)?,
            PixelFormat::Yuyv => {
                let rgb = yuyv_to_rgb(&self.data, self.width, self.height, self.width * 2)?;
                encode_jpeg_rgb(&rgb, self.width, self.height, quality)?
            }
        };
        Ok(Frame { data, format: PixelFormat::Mjpeg, ..self.header() })
    }

    /// The left and right halves of a side-by-side stereo frame, each half as wide, with
    /// the frame's sequence and device time. Raw formats are split as they are (YUYV needs
    /// a width divisible by 4); a JPEG is decoded, split and each half encoded again at
    /// `jpeg_quality`.
    pub fn split_side_by_side(&self, jpeg_quality: u8) -> Result<(Frame, Frame), CameraDeviceError> {
        self.validate()?;
        let half = self.width / 2;
        let bad = || CameraDeviceError::Unsupported {
            what: format!("splitting a {}x{} {} frame into two halves", self.width, self.height, self.format),
        };
        if half == 0
            || !self.width.is_multiple_of(2)
            || (self.format == PixelFormat::Yuyv && !half.is_multiple_of(2))
        {
            return Err(bad());
        }
        let (rgb, format);
        let packed: &[u8] = match self.format {
            PixelFormat::Mjpeg => {
                rgb = image::load_from_memory_with_format(&self.data, image::ImageFormat::Jpeg)
                    .map_err(|e| CameraDeviceError::Jpeg {
                        width: self.width,
                        height: self.height,
                        message: e.to_string(),
                    })?
                    .to_rgb8();
                if (rgb.width(), rgb.height()) != (self.width, self.height) {
                    return Err(bad());
                }
                format = PixelFormat::Rgb8;
                rgb.as_raw()
            }
            other => {
                format = other;
                &self.data
            }
        };
        let bytes_per_px = if format == PixelFormat::Rgb8 { 3 } else { 2 };
        let (row, half_row) = (self.width as usize * bytes_per_px, half as usize * bytes_per_px);
        let mut left = Vec::with_capacity(half_row * self.height as usize);
        let mut right = Vec::with_capacity(half_row * self.height as usize);
        for line in packed.chunks_exact(row) {
            left.extend_from_slice(&line[..half_row]);
            right.extend_from_slice(&line[half_row..]);
        }
        let view = |data: Vec<u8>| -> Result<Frame, CameraDeviceError> {
            let f = Frame { width: half, data, format, ..self.header() };
            if self.format == PixelFormat::Mjpeg {
                let jpeg = encode_jpeg_rgb(&f.data, half, self.height, jpeg_quality)?;
                Ok(Frame { data: jpeg, format: PixelFormat::Mjpeg, ..f })
            } else {
                Ok(f)
            }
        };
        Ok((view(left)?, view(right)?))
    }

    /// A copy of the metadata with empty data.
    fn header(&self) -> Frame {
        Frame {
            width: self.width,
            height: self.height,
            format: self.format,
            data: Vec::new(),
            sequence: self.sequence,
            device_time_ns: self.device_time_ns,
        }
    }
}

/// Packed RGB of `width`×`height` has exactly its size.
fn check_rgb_len(rgb: &[u8], width: u32, height: u32) -> Result<(), CameraDeviceError> {
    let expected = PixelFormat::Rgb8.packed_len(width, height).unwrap_or(usize::MAX);
    if rgb.len() != expected {
        return Err(CameraDeviceError::BadFrameSize {
            width,
            height,
            format: PixelFormat::Rgb8,
            expected,
            actual: rgb.len(),
        });
    }
    Ok(())
}

/// Encodes packed RGB as a baseline JPEG at `quality` (clamped to 1..=100).
pub fn encode_jpeg_rgb(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
) -> Result<Vec<u8>, CameraDeviceError> {
    check_rgb_len(rgb, width, height)?;
    let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(CameraDeviceError::Jpeg {
            width,
            height,
            message: "JPEG is limited to 65535 pixels a side".into(),
        });
    };
    // Compressed camera images are well under a tenth of the raw size at q ≤ 90.
    let mut out = Vec::with_capacity(rgb.len() / 8 + 1024);
    let encoder = jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100));
    encoder.encode(rgb, w, h, jpeg_encoder::ColorType::Rgb).map_err(|e| CameraDeviceError::Jpeg {
        width,
        height,
        message: e.to_string(),
    })?;
    Ok(out)
}

#[inline]
fn clamp_u8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

#[inline]
fn ycbcr601_to_rgb(y: u8, u: i32, v: i32, out: &mut [u8]) {
    let c = 298 * (i32::from(y) - 16);
    out[0] = clamp_u8((c + 409 * v + 128) >> 8);
    out[1] = clamp_u8((c - 100 * u - 208 * v + 128) >> 8);
    out[2] = clamp_u8((c + 516 * u + 128) >> 8);
}

/// Converts packed YUYV (BT.601 limited range) to packed RGB.
///
/// `stride` is the length of one source row in bytes (`bytesperline` in V4L2, at
/// least `2 · width`); rows in the output are unpadded.
pub fn yuyv_to_rgb(yuyv: &[u8], width: u32, height: u32, stride: u32) -> Result<Vec<u8>, CameraDeviceError> {
    if !width.is_multiple_of(2) {
        return Err(CameraDeviceError::OddYuyvWidth { width });
    }
    let (w, h, stride) = (width as usize, height as usize, stride as usize);
    let row_bytes = w * 2;
    let needed = if h == 0 { 0 } else { stride.max(row_bytes) * (h - 1) + row_bytes };
    if stride < row_bytes || yuyv.len() < needed {
        return Err(CameraDeviceError::BadFrameSize {
            width,
            height,
            format: PixelFormat::Yuyv,
            expected: needed.max(stride * h),
            actual: yuyv.len(),
        });
    }
    let mut rgb = vec![0u8; w * h * 3];
    for (row, out_row) in rgb.chunks_exact_mut(w * 3).enumerate() {
        let src = &yuyv[row * stride..row * stride + row_bytes];
        for (quad, px) in src.chunks_exact(4).zip(out_row.chunks_exact_mut(6)) {
            let u = i32::from(quad[1]) - 128;
            let v = i32::from(quad[3]) - 128;
            let (a, b) = px.split_at_mut(3);
            ycbcr601_to_rgb(quad[0], u, v, a);
            ycbcr601_to_rgb(quad[2], u, v, b);
        }
    }
    Ok(rgb)
}

/// Converts packed RGB to YUYV (BT.601 limited range), averaging chroma over pixel pairs.
pub fn rgb_to_yuyv(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, CameraDeviceError> {
    if !width.is_multiple_of(2) {
        return Err(CameraDeviceError::OddYuyvWidth { width });
    }
    check_rgb_len(rgb, width, height)?;
    let mut out = vec![0u8; (width as usize) * (height as usize) * 2];
    for (px, quad) in rgb.chunks_exact(6).zip(out.chunks_exact_mut(4)) {
        let luma = |r: i32, g: i32, b: i32| ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16;
        let (r0, g0, b0) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
        let (r1, g1, b1) = (i32::from(px[3]), i32::from(px[4]), i32::from(px[5]));
        let (r, g, b) = ((r0 + r1) / 2, (g0 + g1) / 2, (b0 + b1) / 2);
        quad[0] = clamp_u8(luma(r0, g0, b0));
        quad[1] = clamp_u8(((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128);
        quad[2] = clamp_u8(luma(r1, g1, b1));
        quad[3] = clamp_u8(((112 * r - 94 * g - 18 * b + 128) >> 8) + 128);
    }
    Ok(out)
}

/// Loads up to `max_images` PNG/JPEG files from `dir` (sorted by file name) as RGB
/// frames of `width × height`, resizing those of another size.
///
/// Meant for [`super::emulator::EmulatedCameraConfig::backgrounds`]; each frame takes
/// `3 · width · height` bytes of memory, hence the explicit cap.
pub fn load_image_folder(
    dir: &Path,
    width: u32,
    height: u32,
    max_images: usize,
) -> Result<Vec<Frame>, CameraDeviceError> {
    let io_err = |source| CameraDeviceError::Io { path: dir.to_path_buf(), op: "read folder", source };
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err)?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    paths.sort();
    paths.truncate(max_images);
    let mut frames = Vec::with_capacity(paths.len());
    for (k, path) in paths.iter().enumerate() {
        let img = image::ImageReader::open(path)
            .and_then(|r| r.with_guessed_format())
            .map_err(|source| CameraDeviceError::Io { path: path.clone(), op: "open image", source })?
            .decode()
            .map_err(|e| CameraDeviceError::Image { path: path.clone(), message: e.to_string() })?
            .to_rgb8();
        let img = if img.width() == width && img.height() == height {
            img
        } else {
            image::imageops::resize(&img, width, height, image::imageops::FilterType::Triangle)
        };
        frames.push(Frame {
            width,
            height,
            format: PixelFormat::Rgb8,
            data: img.into_raw(),
            sequence: u32::try_from(k).unwrap_or(u32::MAX),
            device_time_ns: 0,
        });
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_known_colours() {
        // Y U Y V for white, black, and BT.601 limited-range red / green / blue pairs.
        let cases: [([u8; 4], [u8; 3]); 5] = [
            ([235, 128, 235, 128], [255, 255, 255]),
            ([16, 128, 16, 128], [0, 0, 0]),
            ([81, 90, 81, 240], [255, 0, 0]),
            ([145, 54, 145, 34], [0, 255, 0]),
            ([41, 240, 41, 110], [0, 0, 255]),
        ];
        for (yuyv, rgb) in cases {
            let out = yuyv_to_rgb(&yuyv, 2, 1, 4).unwrap();
            for px in out.chunks_exact(3) {
                for c in 0..3 {
                    assert!(
                        (i32::from(px[c]) - i32::from(rgb[c])).abs() <= 2,
                        "{yuyv:?} -> {px:?}, want {rgb:?}"
                    );
                }
            }
            let back = rgb_to_yuyv(&[rgb, rgb].concat(), 2, 1).unwrap();
            for c in 0..4 {
                assert!((i32::from(back[c]) - i32::from(yuyv[c])).abs() <= 2, "{rgb:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn yuyv_honours_stride_and_rejects_bad_input() {
        // 2×2 image, rows padded to 8 bytes; padding is garbage.
        let src = [235, 128, 235, 128, 9, 9, 9, 9, 16, 128, 16, 128];
        let rgb = yuyv_to_rgb(&src, 2, 2, 8).unwrap();
        assert_eq!(&rgb[..6], &[255; 6]);
        assert_eq!(&rgb[6..], &[0; 6]);
        assert!(matches!(yuyv_to_rgb(&src, 3, 2, 8), Err(CameraDeviceError::OddYuyvWidth { width: 3 })));
        assert!(matches!(yuyv_to_rgb(&src[..10], 2, 2, 8), Err(CameraDeviceError::BadFrameSize { .. })));
        assert!(matches!(yuyv_to_rgb(&src, 2, 2, 2), Err(CameraDeviceError::BadFrameSize { .. })));
    }

    #[test]
    fn frame_validation_messages_carry_sizes() {
        let f = Frame {
            width: 4,
            height: 2,
            format: PixelFormat::Rgb8,
            data: vec![0; 5],
            sequence: 0,
            device_time_ns: 0,
        };
        let msg = f.validate().unwrap_err().to_string();
        assert!(msg.contains("24") && msg.contains('5') && msg.contains("4x2"), "{msg}");
        let j = Frame { format: PixelFormat::Mjpeg, data: vec![1, 2, 3], ..f.clone() };
        assert!(matches!(j.validate(), Err(CameraDeviceError::NotJpeg { len: 3 })));
        assert!(format!("{f:?}").contains("data_len: 5"));
    }

    #[test]
    fn side_by_side_frames_split_into_their_halves() {
        let (w, h) = (8u32, 2u32);
        let rgb: Vec<u8> =
            (0..w * h).flat_map(|p| if p % w < w / 2 { [10, 20, 30] } else { [200, 100, 50] }).collect();
        let frame = Frame {
            width: w,
            height: h,
            format: PixelFormat::Rgb8,
            data: rgb,
            sequence: 7,
            device_time_ns: 99,
        };
        let (l, r) = frame.split_side_by_side(90).unwrap();
        assert_eq!((l.width, l.height, l.sequence, l.device_time_ns), (4, 2, 7, 99));
        assert!(l.data.chunks(3).all(|p| p == [10, 20, 30]));
        assert!(r.data.chunks(3).all(|p| p == [200, 100, 50]));
        let yuyv = Frame {
            format: PixelFormat::Yuyv,
            data: rgb_to_yuyv(&frame.data, w, h).unwrap(),
            ..frame.clone()
        };
        let (ly, ry) = yuyv.split_side_by_side(90).unwrap();
        assert_eq!((ly.format, ly.data.len(), ry.data.len()), (PixelFormat::Yuyv, 16, 16));
        let jpeg = frame.to_jpeg(95).unwrap();
        let (lj, rj) = jpeg.split_side_by_side(95).unwrap();
        assert_eq!((lj.format, lj.width, rj.width), (PixelFormat::Mjpeg, 4, 4));
        lj.validate().unwrap();
        let odd = Frame { width: 6, data: vec![0; 6 * 2 * 2], format: PixelFormat::Yuyv, ..frame };
        assert!(odd.split_side_by_side(90).is_err(), "YUYV halves need an even width");
    }
}
