//! The data directory layout.
//!
//! ```text
//! <data>/graspdb.sqlite
//! <data>/sessions/<yyyy>/<mm>/<session-id>.mcap
//! <data>/models/   <data>/exports/
//! ```

use std::path::{Path, PathBuf};

/// The default data directory, relative to where the program runs.
pub const DEFAULT_DATA_DIR: &str = "./graspdb-data";

/// A data directory root.
#[derive(Debug, Clone)]
pub struct DataDir {
    root: PathBuf,
}

impl DataDir {
    /// Uses `root`, creating it and its sub-folders.
    pub fn create(root: impl Into<PathBuf>) -> std::io::Result<Self> {
        let root = root.into();
        for sub in ["sessions", "models", "exports"] {
            std::fs::create_dir_all(root.join(sub))
                .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", root.join(sub).display())))?;
        }
        Ok(Self { root })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn catalog(&self) -> PathBuf {
        self.root.join("graspdb.sqlite")
    }

    /// A catalog-relative path resolved under the root.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// `sessions/<yyyy>/<mm>/<id>.mcap` for a session started at `started_ns` (UTC).
    pub fn session_rel_path(id: &str, started_ns: u64) -> PathBuf {
        let (y, m, _) = civil_from_unix_days((started_ns / 86_400_000_000_000) as i64);
        PathBuf::from(format!("sessions/{y:04}/{m:02}/{id}.mcap"))
    }
}

/// Year, month, day of a day count since 1970-01-01 (proleptic Gregorian calendar).
///
/// The standard era-based conversion: shift to a March-based year so the leap day is last.
pub fn civil_from_unix_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// RFC 3339 UTC text of a nanosecond timestamp, for people.
pub fn format_utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let (y, mo, d) = civil_from_unix_days((secs / 86_400) as i64);
    let rem = secs % 86_400;
    format!(
        "{y:04}-{mo:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        ns % 1_000_000_000 / 1_000_000
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_unix_days(0), (1970, 1, 1));
        assert_eq!(civil_from_unix_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_unix_days(20_800), (2026, 12, 13));
        assert_eq!(civil_from_unix_days(-1), (1969, 12, 31));
        assert_eq!(format_utc(1_797_120_000_123_000_000), "2026-12-13T00:00:00.123Z");
        let p = DataDir::session_rel_path("abc", 1_797_120_000_000_000_000);
        assert_eq!(p, PathBuf::from("sessions/2026/12/abc.mcap"));
    }
}
