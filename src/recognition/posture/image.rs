//! Plain image containers used by the posture algorithms (no I/O).

use serde::{Deserialize, Serialize};

use super::PostureError;

/// The pixels of an 8-bit RGB image, row-major, interleaved `R, G, B` (3 bytes per pixel):
/// plain data, not the `image` crate's `RgbImage` (the decoders convert into it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RgbPixels {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbPixels {
    /// A `width`×`height` image filled with one colour.
    pub fn filled(width: usize, height: usize, rgb: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            data.extend_from_slice(&rgb);
        }
        Self { width, height, data }
    }

    /// Checks that `data` holds exactly `width * height * 3` bytes and that the image is not empty.
    pub fn validate(&self) -> Result<(), PostureError> {
        if self.width == 0 || self.height == 0 || self.data.len() != self.width * self.height * 3 {
            return Err(PostureError::BadDimensions {
                width: self.width,
                height: self.height,
                len: self.data.len(),
                channels: 3,
            });
        }
        Ok(())
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    #[inline]
    pub fn put(&mut self, x: usize, y: usize, rgb: [u8; 3]) {
        let i = (y * self.width + x) * 3;
        self.data[i..i + 3].copy_from_slice(&rgb);
    }
}

/// A binary mask, row-major, `true` = foreground (hand / shape / skin).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<bool>,
}

impl Mask {
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![false; width * height] }
    }

    /// Builds a mask from bytes: any non-zero byte is foreground.
    pub fn from_u8(width: usize, height: usize, bytes: &[u8]) -> Result<Self, PostureError> {
        let m = Self { width, height, data: bytes.iter().map(|&b| b != 0).collect() };
        m.validate()?;
        Ok(m)
    }

    /// Checks `data.len() == width * height` and a non-empty size.
    pub fn validate(&self) -> Result<(), PostureError> {
        if self.width == 0 || self.height == 0 || self.data.len() != self.width * self.height {
            return Err(PostureError::BadDimensions {
                width: self.width,
                height: self.height,
                len: self.data.len(),
                channels: 1,
            });
        }
        Ok(())
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> bool {
        self.data[y * self.width + x]
    }

    /// Like [`Mask::get`] but `false` outside the image (signed coordinates).
    #[inline]
    pub fn get_i(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.data[y as usize * self.width + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: bool) {
        self.data[y * self.width + x] = v;
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// The mask as bytes (0 / 1).
    pub fn to_u8(&self) -> Vec<u8> {
        self.data.iter().map(|&b| u8::from(b)).collect()
    }

    /// Adds `pad` background pixels on every side.
    pub fn padded(&self, pad: usize) -> Mask {
        let w = self.width + 2 * pad;
        let h = self.height + 2 * pad;
        let mut out = Mask::new(w, h);
        for y in 0..self.height {
            let src = &self.data[y * self.width..(y + 1) * self.width];
            out.data[(y + pad) * w + pad..(y + pad) * w + pad + self.width].copy_from_slice(src);
        }
        out
    }

    /// Mirror image (left-right).
    pub fn flipped_horizontally(&self) -> Mask {
        let mut out = Mask::new(self.width, self.height);
        for y in 0..self.height {
            for x in 0..self.width {
                out.data[y * self.width + x] = self.data[y * self.width + self.width - 1 - x];
            }
        }
        out
    }

    /// Bounding box `(x0, y0, x1, y1)` (inclusive) of the foreground, `None` if empty.
    pub fn bbox(&self) -> Option<(usize, usize, usize, usize)> {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.data[y * self.width + x] {
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x);
                    y1 = y1.max(y);
                }
            }
        }
        (x0 != usize::MAX).then_some((x0, y0, x1, y1))
    }

    /// The sub-mask inside the inclusive box.
    pub fn crop(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> Mask {
        let w = x1 + 1 - x0;
        let h = y1 + 1 - y0;
        let mut out = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                out.data[y * w + x] = self.data[(y + y0) * self.width + x + x0];
            }
        }
        out
    }
}

/// Connectivity used for connected components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Connectivity {
    Four,
    Eight,
}

/// Labels connected foreground components; returns `(labels, sizes)` where `labels[i]` is
/// `0` for background and `k + 1` for component `k`, whose size is `sizes[k]`.
pub fn label_components(mask: &Mask, conn: Connectivity) -> (Vec<u32>, Vec<usize>) {
    let (w, h) = (mask.width, mask.height);
    let mut labels = vec![0u32; w * h];
    let mut sizes = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    for start in 0..w * h {
        if !mask.data[start] || labels[start] != 0 {
            continue;
        }
        let id = sizes.len() as u32 + 1;
        let mut size = 0usize;
        labels[start] = id;
        stack.push(start);
        while let Some(p) = stack.pop() {
            size += 1;
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            let mut visit = |nx: i64, ny: i64| {
                if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                    let q = ny as usize * w + nx as usize;
                    if mask.data[q] && labels[q] == 0 {
                        labels[q] = id;
                        stack.push(q);
                    }
                }
            };
            visit(x - 1, y);
            visit(x + 1, y);
            visit(x, y - 1);
            visit(x, y + 1);
            if conn == Connectivity::Eight {
                visit(x - 1, y - 1);
                visit(x + 1, y - 1);
                visit(x - 1, y + 1);
                visit(x + 1, y + 1);
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// The largest connected component (ties: the first in raster order), or `None` for an empty mask.
pub fn largest_component(mask: &Mask, conn: Connectivity) -> Option<Mask> {
    let (labels, sizes) = label_components(mask, conn);
    let mut best: Option<(usize, usize)> = None;
    for (k, &s) in sizes.iter().enumerate() {
        if best.is_none_or(|(_, bs)| s > bs) {
            best = Some((k, s));
        }
    }
    let (k, _) = best?;
    let id = k as u32 + 1;
    Some(Mask { width: mask.width, height: mask.height, data: labels.iter().map(|&l| l == id).collect() })
}

/// Flood fill on the 4-neighbourhood of a `w`×`h` raster: pops pixels from `stack` and pushes
/// each neighbour `j` of a popped `i` (left, right, up, down) for which `admit(i, j)` says yes
/// (`admit` marks it reached, so each pixel is admitted once), until the stack is empty.
pub fn flood4(w: usize, h: usize, stack: &mut Vec<usize>, mut admit: impl FnMut(usize, usize) -> bool) {
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        let mut go = |j: usize| {
            if admit(i, j) {
                stack.push(j);
            }
        };
        if x > 0 {
            go(i - 1);
        }
        if x + 1 < w {
            go(i + 1);
        }
        if y > 0 {
            go(i - w);
        }
        if y + 1 < h {
            go(i + w);
        }
    }
}

/// Fills background regions not connected (4-connectivity) to the image border.
pub fn fill_holes(mask: &Mask) -> Mask {
    let (w, h) = (mask.width, mask.height);
    let mut outside = vec![false; w * h];
    let mut stack = Vec::new();
    for x in 0..w {
        for y in [0, h - 1] {
            let p = y * w + x;
            if !mask.data[p] && !outside[p] {
                outside[p] = true;
                stack.push(p);
            }
        }
    }
    for y in 0..h {
        for x in [0, w - 1] {
            let p = y * w + x;
            if !mask.data[p] && !outside[p] {
                outside[p] = true;
                stack.push(p);
            }
        }
    }
    flood4(w, h, &mut stack, |_, q| {
        let admit = !mask.data[q] && !outside[q];
        outside[q] |= admit;
        admit
    });
    Mask { width: w, height: h, data: outside.iter().map(|&o| !o).collect() }
}

/// 3×3 (8-neighbour) binary dilation, applied `iterations` times.
pub fn dilate3x3(mask: &Mask, iterations: usize) -> Mask {
    let mut cur = mask.clone();
    let (w, h) = (mask.width, mask.height);
    for _ in 0..iterations {
        // separable: horizontal then vertical max
        let mut tmp = vec![false; w * h];
        for y in 0..h {
            let row = &cur.data[y * w..(y + 1) * w];
            for x in 0..w {
                let l = x > 0 && row[x - 1];
                let r = x + 1 < w && row[x + 1];
                tmp[y * w + x] = row[x] || l || r;
            }
        }
        let mut out = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let u = y > 0 && tmp[(y - 1) * w + x];
                let d = y + 1 < h && tmp[(y + 1) * w + x];
                out[y * w + x] = tmp[y * w + x] || u || d;
            }
        }
        cur.data = out;
    }
    cur
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_and_holes() {
        let mut m = Mask::new(10, 10);
        for y in 1..6 {
            for x in 1..6 {
                m.set(x, y, true);
            }
        }
        m.set(3, 3, false); // hole
        m.set(8, 8, true);
        let (_, sizes) = label_components(&m, Connectivity::Four);
        assert_eq!(sizes, vec![24, 1]);
        let big = largest_component(&m, Connectivity::Four).unwrap();
        assert_eq!(big.count(), 24);
        assert_eq!(fill_holes(&big).count(), 25);
        assert!(largest_component(&Mask::new(3, 3), Connectivity::Eight).is_none());
        let d = dilate3x3(&Mask::from_u8(3, 3, &[0, 0, 0, 0, 1, 0, 0, 0, 0]).unwrap(), 1);
        assert_eq!(d.count(), 9);
        assert_eq!(m.padded(2).count(), m.count());
        assert_eq!(m.bbox(), Some((1, 1, 8, 8)));
    }
}
