//! The one conversion between the capture side's unsigned counters and times (`u64`:
//! nanoseconds since the Unix epoch, message and byte counts) and SQLite's signed
//! `INTEGER`: the catalog's public functions take and return `u64`, and every column of
//! that kind goes through [`Unsigned`] here, which refuses what does not fit instead of
//! saturating.

use rusqlite::types::{FromSql, FromSqlError, FromSqlResult, ToSql, ToSqlOutput, ValueRef};

/// A `u64` stored in an `INTEGER` column (0 ..= `i64::MAX`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Unsigned(pub u64);

/// A value that does not fit between `u64` and a catalog `INTEGER` column (carried inside
/// rusqlite's conversion errors, so it reaches callers as `CatalogError::Sqlite`).
#[derive(Debug, thiserror::Error)]
pub enum OutOfRange {
    #[error("{0} does not fit a catalog INTEGER column (at most {max})", max = i64::MAX)]
    TooLarge(u64),
    #[error("negative value {0} in a column of times or counts")]
    Negative(i64),
}

impl ToSql for Unsigned {
    fn to_sql(&self) -> rusqlite::Result<ToSqlOutput<'_>> {
        let v = i64::try_from(self.0)
            .map_err(|_| rusqlite::Error::ToSqlConversionFailure(Box::new(OutOfRange::TooLarge(self.0))))?;
        Ok(ToSqlOutput::from(v))
    }
}

impl FromSql for Unsigned {
    fn column_result(value: ValueRef<'_>) -> FromSqlResult<Self> {
        let v = i64::column_result(value)?;
        u64::try_from(v).map(Self).map_err(|_| FromSqlError::Other(Box::new(OutOfRange::Negative(v))))
    }
}

/// Reads column `i` as a `u64`.
pub(super) fn get_u64(r: &rusqlite::Row<'_>, i: usize) -> rusqlite::Result<u64> {
    Ok(r.get::<_, Unsigned>(i)?.0)
}

/// Reads nullable column `i` as a `u64`.
pub(super) fn get_u64_opt(r: &rusqlite::Row<'_>, i: usize) -> rusqlite::Result<Option<u64>> {
    Ok(r.get::<_, Option<Unsigned>>(i)?.map(|v| v.0))
}

/// `v` as a parameter.
pub(super) fn u(v: u64) -> Unsigned {
    Unsigned(v)
}

/// `v` as a nullable parameter.
pub(super) fn u_opt(v: Option<u64>) -> Option<Unsigned> {
    v.map(Unsigned)
}

/// Wall-clock nanoseconds since the Unix epoch, for bookkeeping columns (`created_ns` etc.).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_values_are_refused_both_ways() {
        let conn = rusqlite::Connection::open_in_memory().unwrap();
        let back: Unsigned = conn.query_row("SELECT ?1", [u(i64::MAX as u64)], |r| r.get(0)).unwrap();
        assert_eq!(back.0, i64::MAX as u64);
        let too_large = conn.query_row("SELECT ?1", [u(u64::MAX)], |r| r.get::<_, i64>(0));
        assert!(too_large.unwrap_err().to_string().contains("does not fit"));
        let negative = conn.query_row("SELECT -1", [], |r| r.get::<_, Unsigned>(0));
        assert!(negative.unwrap_err().to_string().contains("negative value -1"));
    }
}
