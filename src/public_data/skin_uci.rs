//! UCI Skin Segmentation file (`Skin_NonSkin.txt`): one pixel per line, `B<TAB>G<TAB>R<TAB>label`,
//! label 1 = skin, 2 = non-skin.

use std::path::Path;

use crate::recognition::posture::skin::LabelledPixel;

use super::{io_err, DatasetError};

/// Parses the UCI rows (blank lines skipped; any other malformed line is an error with its number).
pub fn parse(text: &str, path: &Path) -> Result<Vec<LabelledPixel>, DatasetError> {
    let mut out = Vec::new();
    for (ln, line) in crate::input::strip_bom(text).lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = |message: String| DatasetError::Parse { path: path.to_path_buf(), line: ln + 1, message };
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 4 {
            return Err(bad(format!("expected 4 fields, found {}", f.len())));
        }
        let mut v = [0u8; 3];
        for k in 0..3 {
            v[k] = f[k]
                .parse()
                .map_err(|_| bad(format!("bad channel value {:?}", crate::input::excerpt(f[k]))))?;
        }
        let skin = match f[3] {
            "1" => true,
            "2" => false,
            other => return Err(bad(format!("label {:?} is neither 1 nor 2", crate::input::excerpt(other)))),
        };
        out.push(LabelledPixel { rgb: [v[2], v[1], v[0]], skin });
    }
    Ok(out)
}

/// Loads the UCI file.
pub fn load(path: &Path) -> Result<Vec<LabelledPixel>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    parse(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let p = Path::new("x");
        let v = parse("74\t85\t123\t1\n\n0 0 255 2\n", p).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].rgb, [123, 85, 74]);
        assert!(v[0].skin && !v[1].skin);
        assert!(matches!(parse("1 2 3 4\n", p), Err(DatasetError::Parse { line: 1, .. })));
        assert!(matches!(parse("1 2 3\n", p), Err(DatasetError::Parse { .. })));
    }

    #[test]
    fn a_byte_order_mark_is_skipped_and_bad_values_are_cut() {
        let p = Path::new("x");
        assert_eq!(parse("\u{feff}1\t2\t3\t1\n", p).unwrap()[0].rgb, [3, 2, 1]);
        let long = format!("1 2 {} 1\n", "9".repeat(100_000));
        let e = parse(&long, p).unwrap_err().to_string();
        assert!(e.len() < 300 && e.contains("999…"), "{} bytes", e.len());
    }

    #[test]
    fn real_file_counts() {
        let Some(dir) = super::super::SKIN_UCI.or_skip() else { return };
        let v = load(&dir.join("Skin_NonSkin.txt")).unwrap();
        assert_eq!(v.len(), 245_057);
        assert_eq!(v.iter().filter(|p| p.skin).count(), 50_859);
    }
}
