//! Calibrations: versioned rows per (kind, device, subject); the newest valid one of each
//! is "in force" and is recorded with every new session.

use rusqlite::{params, OptionalExtension, Row};
use serde::Serialize;

use super::time::{get_u64, u};
use super::{json_column, now_ns, Catalog, CatalogError, Result};

/// A stored calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    pub id: i64,
    pub kind: String,
    pub device: String,
    /// The subject it belongs to (glove ranges), or None for the rig (camera extrinsics).
    pub subject: Option<String>,
    pub version: i64,
    pub valid: bool,
    pub params: serde_json::Value,
    pub inputs: serde_json::Value,
    pub quality: serde_json::Value,
    pub created_ns: u64,
}

/// What is needed to store one.
#[derive(Debug, Clone)]
pub struct NewCalibration<'a> {
    pub kind: &'a str,
    pub device: &'a str,
    pub subject_id: Option<i64>,
    pub params: &'a serde_json::Value,
    pub inputs: &'a serde_json::Value,
    pub quality: &'a serde_json::Value,
}

const SELECT: &str = "SELECT c.id, c.kind, c.device, su.code, c.version, c.valid, c.params, c.inputs,
        c.quality, c.created_ns
    FROM calibrations c LEFT JOIN subjects su ON su.id = c.subject_id";

type RawRow = (Calibration, String, String, String);

fn row(r: &Row<'_>) -> rusqlite::Result<RawRow> {
    Ok((
        Calibration {
            id: r.get(0)?,
            kind: r.get(1)?,
            device: r.get(2)?,
            subject: r.get(3)?,
            version: r.get(4)?,
            valid: r.get::<_, i64>(5)? != 0,
            params: serde_json::Value::Null,
            inputs: serde_json::Value::Null,
            quality: serde_json::Value::Null,
            created_ns: get_u64(r, 9)?,
        },
        r.get(6)?,
        r.get(7)?,
        r.get(8)?,
    ))
}

fn finish((mut c, params, inputs, quality): RawRow) -> Result<Calibration> {
    c.params = json_column("calibrations.params", &params)?;
    c.inputs = json_column("calibrations.inputs", &inputs)?;
    c.quality = json_column("calibrations.quality", &quality)?;
    Ok(c)
}

impl Catalog {
    /// Stores a new version for (kind, device, subject); returns it.
    pub fn add_calibration(&mut self, c: &NewCalibration<'_>) -> Result<Calibration> {
        let tx = self.conn.transaction()?;
        let version: i64 = tx.query_row(
            "SELECT COALESCE(MAX(version), 0) + 1 FROM calibrations
             WHERE kind = ?1 AND device = ?2 AND subject_id IS ?3",
            params![c.kind, c.device, c.subject_id],
            |r| r.get(0),
        )?;
        let id: i64 = tx.query_row(
            "INSERT INTO calibrations (kind, device, subject_id, version, params, inputs, quality, created_ns)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8) RETURNING id",
            params![
                c.kind,
                c.device,
                c.subject_id,
                version,
                c.params.to_string(),
                c.inputs.to_string(),
                c.quality.to_string(),
                u(now_ns())
            ],
            |r| r.get(0),
        )?;
        tx.commit()?;
        self.calibration(id)
    }

    pub fn calibration(&self, id: i64) -> Result<Calibration> {
        let raw = self.conn.query_row(&format!("{SELECT} WHERE c.id = ?1"), [id], row).optional()?;
        finish(raw.ok_or_else(|| CatalogError::NotFound { what: "calibration", key: id.to_string() })?)
    }

    /// All calibrations, newest first, optionally of one kind.
    pub fn list_calibrations(&self, kind: Option<&str>) -> Result<Vec<Calibration>> {
        let mut stmt = self.conn.prepare(&format!(
            "{SELECT} WHERE (?1 IS NULL OR c.kind = ?1) ORDER BY c.created_ns DESC, c.id DESC"
        ))?;
        let rows = stmt.query_map([kind], row)?;
        rows.map(|r| finish(r?)).collect()
    }

    /// Marks a calibration invalid: it is no longer put in force.
    pub fn invalidate_calibration(&self, id: i64) -> Result<()> {
        let n = self.conn.execute("UPDATE calibrations SET valid = 0 WHERE id = ?1", [id])?;
        if n == 0 {
            return Err(CatalogError::NotFound { what: "calibration", key: id.to_string() });
        }
        Ok(())
    }

    /// The newest valid calibration of each (kind, device): rig-wide ones, and the
    /// subject's own where `subject_id` is given (a subject's row wins over a rig-wide one).
    pub fn calibrations_in_force(&self, subject_id: Option<i64>) -> Result<Vec<Calibration>> {
        let mut stmt = self.conn.prepare(&format!(
            "{SELECT} WHERE c.valid = 1 AND (c.subject_id IS NULL OR c.subject_id IS ?1)
             ORDER BY c.kind, c.device, (c.subject_id IS NULL), c.version DESC"
        ))?;
        let rows = stmt.query_map([subject_id], row)?;
        let mut out: Vec<Calibration> = Vec::new();
        for r in rows {
            let c = finish(r?)?;
            let seen = out.iter().any(|o| o.kind == c.kind && o.device == c.device);
            if !seen {
                out.push(c);
            }
        }
        Ok(out)
    }

    pub fn link_session_calibrations(&self, session_id: &str, ids: &[i64]) -> Result<()> {
        for id in ids {
            self.conn.execute(
                "INSERT OR IGNORE INTO session_calibrations (session_id, calibration_id) VALUES (?1, ?2)",
                params![session_id, id],
            )?;
        }
        Ok(())
    }

    pub fn session_calibrations(&self, session_id: &str) -> Result<Vec<Calibration>> {
        let mut stmt = self.conn.prepare(&format!(
            "{SELECT} JOIN session_calibrations sc ON sc.calibration_id = c.id
             WHERE sc.session_id = ?1 ORDER BY c.kind, c.device"
        ))?;
        let rows = stmt.query_map([session_id], row)?;
        rows.map(|r| finish(r?)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn add(cat: &mut Catalog, kind: &str, subject: Option<i64>, value: i64) -> Calibration {
        let p = serde_json::json!({ "value": value });
        let empty = serde_json::json!({});
        cat.add_calibration(&NewCalibration {
            kind,
            device: "dev",
            subject_id: subject,
            params: &p,
            inputs: &empty,
            quality: &empty,
        })
        .unwrap()
    }

    #[test]
    fn versions_and_what_is_in_force() {
        let mut cat = Catalog::open_in_memory().unwrap();
        let s1 = cat.ensure_subject("s01").unwrap().id;
        let s2 = cat.ensure_subject("s02").unwrap().id;
        let a = add(&mut cat, "tracker_camera", None, 1);
        let b = add(&mut cat, "tracker_camera", None, 2);
        assert_eq!((a.version, b.version), (1, 2));
        let g1 = add(&mut cat, "glove_range", Some(s1), 10);
        add(&mut cat, "glove_range", Some(s2), 20);
        assert_eq!(g1.subject.as_deref(), Some("s01"));

        let force = cat.calibrations_in_force(Some(s1)).unwrap();
        let ids: Vec<i64> = force.iter().map(|c| c.id).collect();
        assert_eq!(ids, vec![g1.id, b.id]);
        cat.invalidate_calibration(b.id).unwrap();
        let force = cat.calibrations_in_force(None).unwrap();
        assert_eq!(force.len(), 1);
        assert_eq!(force[0].id, a.id, "the older valid version is in force again");
        assert!(matches!(cat.calibration(999), Err(CatalogError::NotFound { .. })));
    }
}
