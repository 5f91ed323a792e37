//! Binary hand silhouettes (S. Schneider, "Binary Hand Gesture Dataset", 2018, CC BY 4.0):
//! `derived/{train_9724,test_667}_images_64x64.pbm` are concatenations of P4 records
//! (`"P4\n64 64\n"` + packed rows, MSB first, bit 1 = hand); `{train,test}_labels.txt` hold one
//! label 0–6 per line.

use std::path::Path;

use crate::recognition::posture::Mask;

use super::{io_err, DatasetError};

/// Posture names of labels 0–6.
pub const CLASS_NAMES: [&str; 7] = ["fist", "thumb", "pistol", "three", "four", "five", "peace"];

/// One split of the silhouette set.
#[derive(Debug, Clone, PartialEq)]
pub struct SilhouetteSet {
    pub masks: Vec<Mask>,
    pub labels: Vec<usize>,
}

/// Parses concatenated binary PBM (P4) records (any size; whitespace/comments in headers allowed).
pub fn parse_pbm_records(bytes: &[u8], path: &Path) -> Result<Vec<Mask>, DatasetError> {
    let fmt = |message: String| DatasetError::Format { path: path.to_path_buf(), message };
    let mut pos = 0usize;
    let mut out = Vec::new();
    let skip_ws = |pos: &mut usize| {
        while *pos < bytes.len() {
            if bytes[*pos] == b'#' {
                while *pos < bytes.len() && bytes[*pos] != b'\n' {
                    *pos += 1;
                }
            } else if bytes[*pos].is_ascii_whitespace() {
                *pos += 1;
            } else {
                break;
            }
        }
    };
    let read_num = |pos: &mut usize| -> Option<usize> {
        let start = *pos;
        while *pos < bytes.len() && bytes[*pos].is_ascii_digit() {
            *pos += 1;
        }
        std::str::from_utf8(&bytes[start..*pos]).ok()?.parse().ok()
    };
    loop {
        skip_ws(&mut pos);
        if pos >= bytes.len() {
            break;
        }
        if bytes.len() < pos + 2 || &bytes[pos..pos + 2] != b"P4" {
            return Err(fmt(format!("record {} at byte {pos}: missing P4 magic", out.len())));
        }
        pos += 2;
        skip_ws(&mut pos);
        let w = read_num(&mut pos).ok_or_else(|| fmt(format!("record {}: bad width", out.len())))?;
        skip_ws(&mut pos);
        let h = read_num(&mut pos).ok_or_else(|| fmt(format!("record {}: bad height", out.len())))?;
        // exactly one whitespace byte before the raster
        if pos >= bytes.len() || !bytes[pos].is_ascii_whitespace() {
            return Err(fmt(format!("record {}: no separator before raster", out.len())));
        }
        pos += 1;
        let row_bytes = w.div_ceil(8);
        let need = row_bytes * h;
        if w == 0 || h == 0 || pos + need > bytes.len() {
            return Err(fmt(format!("record {}: truncated raster ({w}x{h})", out.len())));
        }
        let mut m = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let b = bytes[pos + y * row_bytes + x / 8];
                m.data[y * w + x] = (b >> (7 - (x % 8))) & 1 == 1;
            }
        }
        pos += need;
        out.push(m);
    }
    Ok(out)
}

/// Parses a label file (one integer per line).
pub fn parse_labels(text: &str, path: &Path) -> Result<Vec<usize>, DatasetError> {
    crate::input::strip_bom(text)
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            l.trim().parse().map_err(|_| DatasetError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("bad label {:?}", crate::input::excerpt(l)),
            })
        })
        .collect()
}

/// Loads one split from a PBM-records file and its label file (counts must agree).
pub fn load_split(images: &Path, labels: &Path) -> Result<SilhouetteSet, DatasetError> {
    let bytes = std::fs::read(images).map_err(io_err(images))?;
    let masks = parse_pbm_records(&bytes, images)?;
    let text = std::fs::read_to_string(labels).map_err(io_err(labels))?;
    let labels_v = parse_labels(&text, labels)?;
    if labels_v.len() != masks.len() {
        return Err(DatasetError::Format {
            path: labels.to_path_buf(),
            message: format!("{} labels for {} images", labels_v.len(), masks.len()),
        });
    }
    Ok(SilhouetteSet { masks, labels: labels_v })
}

/// Loads `(train, test)` from the data set's folder (`.../hand-silhouettes-stes`).
pub fn load(dir: &Path) -> Result<(SilhouetteSet, SilhouetteSet), DatasetError> {
    let d = dir.join("derived");
    let train = load_split(&d.join("train_9724_images_64x64.pbm"), &d.join("train_labels.txt"))?;
    let test = load_split(&d.join("test_667_images_64x64.pbm"), &d.join("test_labels.txt"))?;
    Ok((train, test))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_skip_a_byte_order_mark() {
        assert_eq!(parse_labels("\u{feff}3\n\n5\n", Path::new("x")).unwrap(), vec![3, 5]);
    }

    #[test]
    fn parses_records() {
        let mut b = b"P4\n9 2\n".to_vec();
        b.extend_from_slice(&[0b1000_0000, 0b1000_0000, 0, 0]);
        b.extend_from_slice(b"P4 # c\n1 1\n\x80");
        let m = parse_pbm_records(&b, Path::new("x")).unwrap();
        assert_eq!(m.len(), 2);
        assert!(m[0].get(0, 0) && m[0].get(8, 0) && !m[0].get(1, 0));
        assert!(m[1].get(0, 0));
        assert!(parse_pbm_records(b"P4\n8 8\n\x00", Path::new("x")).is_err());
        assert!(parse_pbm_records(b"P5\n1 1\n\x00", Path::new("x")).is_err());
    }

    #[test]
    fn real_set_counts() {
        let Some(dir) = super::super::HAND_SILHOUETTES.or_skip() else { return };
        let (train, test) = load(&dir).unwrap();
        assert_eq!((train.masks.len(), test.masks.len()), (9724, 667));
        assert_eq!(test.labels.iter().filter(|&&l| l == 4).count(), 131);
        assert!(train.masks.iter().all(|m| m.width == 64 && m.height == 64));
    }
}
