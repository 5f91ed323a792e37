//! Image files as masks or RGB frames (PNG, JPEG, BMP, GIF, PBM/PGM/PPM via the `image` crate),
//! image-set folders, and PNG output.

use std::path::{Path, PathBuf};

use crate::recognition::posture::{Mask, RgbPixels};

use super::{io_err, DatasetError};

/// Which side of the threshold is the shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Foreground {
    /// Bright shape on a dark background (Kimia, MPEG-7, the hand silhouettes).
    Light,
    /// Dark shape on a light background.
    Dark,
}

fn open(path: &Path) -> Result<image::DynamicImage, DatasetError> {
    image::open(path).map_err(|e| DatasetError::Image { path: path.to_path_buf(), message: e.to_string() })
}

/// Loads an image file and thresholds its luma: foreground where `luma > threshold` (`Light`) or
/// `luma <= threshold` (`Dark`).
pub fn load_mask(path: &Path, threshold: u8, fg: Foreground) -> Result<Mask, DatasetError> {
    let g = open(path)?.to_luma8();
    let (w, h) = (g.width() as usize, g.height() as usize);
    let data = g
        .as_raw()
        .iter()
        .map(|&v| if fg == Foreground::Light { v > threshold } else { v <= threshold })
        .collect();
    Ok(Mask { width: w, height: h, data })
}

/// Loads an image file as 8-bit RGB.
pub fn load_rgb(path: &Path) -> Result<RgbPixels, DatasetError> {
    let im = open(path)?.to_rgb8();
    Ok(RgbPixels { width: im.width() as usize, height: im.height() as usize, data: im.into_raw() })
}

/// Encodes an RGB buffer as PNG bytes.
pub fn encode_png(img: &RgbPixels) -> Result<Vec<u8>, DatasetError> {
    img.validate()?;
    let mut out = std::io::Cursor::new(Vec::new());
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.data.clone()).ok_or_else(
        || DatasetError::Format {
            path: PathBuf::from("<memory>"),
            message: "RGB buffer size mismatch".into(),
        },
    )?;
    buf.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| DatasetError::Image { path: PathBuf::from("<memory>"), message: e.to_string() })?;
    Ok(out.into_inner())
}

/// Writes an RGB buffer as a PNG file.
pub fn save_png(img: &RgbPixels, path: &Path) -> Result<(), DatasetError> {
    let bytes = encode_png(img)?;
    std::fs::write(path, bytes).map_err(io_err(path))
}

const EXTS: [&str; 9] = ["png", "jpg", "jpeg", "bmp", "gif", "pbm", "pgm", "ppm", "pnm"];

fn is_image(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| EXTS.contains(&e.to_ascii_lowercase().as_str()))
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .map(|e| e.map(|e| e.path()).map_err(io_err(dir)))
        .collect::<Result<_, _>>()?;
    v.sort();
    Ok(v)
}

/// A labelled set of image files.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImageSet {
    /// Class names; `labels` index into it.
    pub classes: Vec<String>,
    pub files: Vec<PathBuf>,
    pub labels: Vec<usize>,
}

/// A folder with one sub-folder per class (sub-folder name = class name, sorted).
pub fn image_folder(dir: &Path) -> Result<ImageSet, DatasetError> {
    let mut set = ImageSet { classes: Vec::new(), files: Vec::new(), labels: Vec::new() };
    for sub in sorted_entries(dir)? {
        if !sub.is_dir() {
            continue;
        }
        let name = sub.file_name().and_then(|n| n.to_str()).unwrap_or("?").to_string();
        let label = set.classes.len();
        let mut any = false;
        for f in sorted_entries(&sub)? {
            if f.is_file() && is_image(&f) {
                set.files.push(f);
                set.labels.push(label);
                any = true;
            }
        }
        if any {
            set.classes.push(name);
        }
    }
    Ok(set)
}

/// Splits `stem` into `(class, index)` by a separator followed by a number (`bat-12`, `x_3`).
fn split_class_index(stem: &str, seps: &[char]) -> Option<(String, u32)> {
    let pos = stem.rfind(|c| seps.contains(&c))?;
    let idx = stem[pos + 1..].parse().ok()?;
    Some((stem[..pos].to_string(), idx))
}

/// A flat folder of `<class><sep><n>.<ext>` files (MPEG-7: `apple-1.gif`; Kimia: `trainimage1_4.png`).
/// Classes sorted by name, files by (class, n).
pub fn flat_folder(dir: &Path, seps: &[char]) -> Result<ImageSet, DatasetError> {
    let mut items: Vec<(String, u32, PathBuf)> = Vec::new();
    for f in sorted_entries(dir)? {
        if !f.is_file() || !is_image(&f) {
            continue;
        }
        let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        if let Some((class, idx)) = split_class_index(stem, seps) {
            items.push((class, idx, f));
        }
    }
    items.sort();
    let mut classes: Vec<String> = items.iter().map(|i| i.0.clone()).collect();
    classes.dedup();
    let labels = items.iter().map(|i| classes.iter().position(|c| *c == i.0).unwrap_or(0)).collect();
    Ok(ImageSet { classes, files: items.into_iter().map(|i| i.2).collect(), labels })
}

/// A shape folder in any of the supported layouts: one sub-folder per class, else flat
/// `<class>-<n>.<ext>`, else flat `<class>_<n>.<ext>` files.
pub fn shape_folder(dir: &Path) -> Result<ImageSet, DatasetError> {
    if !dir.is_dir() {
        return Err(DatasetError::NotAFolder { path: dir.to_path_buf() });
    }
    let set = image_folder(dir)?;
    if !set.files.is_empty() {
        return Ok(set);
    }
    let set = flat_folder(dir, &['-'])?;
    if !set.files.is_empty() {
        return Ok(set);
    }
    let set = flat_folder(dir, &['_'])?;
    if set.files.is_empty() {
        return Err(DatasetError::Format {
            path: dir.to_path_buf(),
            message: "no shapes (one sub-folder per class, or <class>-<n>.<ext> / <class>_<n>.<ext> files)"
                .into(),
        });
    }
    Ok(set)
}

/// Image + mask pairs of a folder: `<name>.<ext>` with `<name>_mask.<ext>` (any extension), by name.
pub fn mask_pairs(dir: &Path) -> Result<Vec<(PathBuf, PathBuf)>, DatasetError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| DatasetError::ReadDir { path: dir.to_path_buf(), source })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let stem = |p: &Path| p.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string();
    let mut pairs = Vec::new();
    for m in files.iter().filter(|p| stem(p).ends_with("_mask")) {
        let base = stem(m).trim_end_matches("_mask").to_string();
        if let Some(img) = files.iter().find(|p| stem(p) == base) {
            pairs.push((img.clone(), m.clone()));
        }
    }
    Ok(pairs)
}

/// Kimia-99 (`trainimage<class>_<i>.png`): 99 masks with labels 0–8.
pub fn kimia99(dir: &Path) -> Result<(ImageSet, Vec<Mask>), DatasetError> {
    let set = flat_folder(dir, &['_'])?;
    if set.files.len() != 99 || set.classes.len() != 9 {
        return Err(DatasetError::Format {
            path: dir.to_path_buf(),
            message: format!(
                "expected 99 files in 9 classes, found {} in {}",
                set.files.len(),
                set.classes.len()
            ),
        });
    }
    let masks =
        set.files.iter().map(|f| load_mask(f, 127, Foreground::Light)).collect::<Result<Vec<_>, _>>()?;
    Ok((set, masks))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kimia_loads() {
        let Some(dir) = super::super::KIMIA99.or_skip() else { return };
        let (set, masks) = kimia99(&dir).unwrap();
        assert_eq!(set.labels.iter().filter(|&&l| l == 0).count(), 11);
        assert!(masks.iter().all(|m| m.width == 128 && m.count() > 100));
    }

    /// Ordered pairs of Kimia-99 shapes (every eleventh of the 99, one of each class: 81 pairs,
    /// seconds in a debug build): the divide-and-conquer shift search of
    /// `recognition::posture::matching` against the plain search on real silhouettes (random and
    /// tied matrices are checked there).
    #[test]
    fn kimia99_search_equals_plain_search() {
        use crate::recognition::posture::matching::{best_shift, best_shift_plain, cost_matrix};
        use crate::recognition::posture::{idsc, IdscParams};
        let Some(dir) = super::super::KIMIA99.or_skip() else { return };
        let (_, masks) = kimia99(&dir).unwrap();
        let p = IdscParams::default();
        let descs: Vec<_> = masks.iter().step_by(11).map(|m| idsc::describe(m, &p).unwrap()).collect();
        let mut worst = 0f64;
        for a in &descs {
            for b in &descs {
                let c = cost_matrix(a, b).unwrap();
                let x = best_shift(&c, a.n_points(), b.n_points(), 0.6);
                let y = best_shift_plain(&c, a.n_points(), b.n_points(), 0.6);
                worst = worst.max((x.0 - y.0).abs());
                assert!((x.0 - y.0).abs() < 1e-9 && x.2 == y.2, "{x:?} vs {y:?}");
            }
        }
        eprintln!("{0} x {0} pairs, largest cost difference {worst:e}", descs.len());
    }

    #[test]
    fn png_round_trip_and_folders() {
        let dir = std::env::temp_dir().join(format!("posture-ds-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("a")).unwrap();
        std::fs::create_dir_all(dir.join("b")).unwrap();
        let mut img = RgbPixels::filled(4, 3, [0, 0, 0]);
        img.put(1, 1, [255, 255, 255]);
        save_png(&img, &dir.join("a/x.png")).unwrap();
        save_png(&img, &dir.join("b/y.png")).unwrap();
        let set = image_folder(&dir).unwrap();
        assert_eq!(set.classes, vec!["a", "b"]);
        let m = load_mask(&set.files[0], 127, Foreground::Light).unwrap();
        assert_eq!(m.count(), 1);
        assert_eq!(load_mask(&set.files[0], 127, Foreground::Dark).unwrap().count(), 11);
        assert_eq!(load_rgb(&set.files[1]).unwrap(), img);
        std::fs::write(dir.join("bad.png"), b"nope").unwrap();
        assert!(matches!(
            load_mask(&dir.join("bad.png"), 1, Foreground::Light),
            Err(DatasetError::Image { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
