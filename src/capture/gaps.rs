//! Gaps in a device's data: stalls, unplugged ports, skipped samples.
//!
//! A gap opens when no sample arrived for more than `stall_periods` sample periods, when
//! the port fails, or when a device counter skips; it closes with the next sample. Each
//! closed gap becomes one `graspdb_msgs/msg/Event` (kind `gap`, start, end, device) on
//! `/events` and one row of the catalog's `session_events`.

/// Why a gap opened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GapCause {
    /// No data for more than the stall threshold.
    Stall,
    /// The port failed or vanished (unplug); the driver is reconnecting.
    Disconnected,
    /// The device's sample counter jumped: samples were lost before they reached us.
    Skipped,
}

impl GapCause {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Stall => "stall",
            Self::Disconnected => "disconnected",
            Self::Skipped => "skipped",
        }
    }
}

/// A closed gap, session-clock nanoseconds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Gap {
    pub start_ns: u64,
    pub end_ns: u64,
    pub cause: GapCause,
    pub detail: String,
}

/// Shortest silence counted as a stall: 5 periods of a 240 Hz tracker are 21 ms, less than
/// the scheduling hiccups of a busy host, which are not device faults.
pub const MIN_STALL_NS: u64 = 50_000_000;

/// Tracks one device's data flow and reports gaps.
#[derive(Debug, Clone)]
pub struct GapTracker {
    stall_after_ns: u64,
    last_data_ns: Option<u64>,
    open: Option<(u64, GapCause, String)>,
}

impl GapTracker {
    /// `period_ns`: the nominal sample period; a stall is `stall_periods` of them, but
    /// never less than [`MIN_STALL_NS`].
    pub fn new(period_ns: f64, stall_periods: f64) -> Self {
        let stall = ((period_ns * stall_periods).round() as u64).max(MIN_STALL_NS);
        Self { stall_after_ns: stall, last_data_ns: None, open: None }
    }

    /// A sample arrived at `now_ns`: closes an open gap.
    pub fn on_data(&mut self, now_ns: u64) -> Option<Gap> {
        self.last_data_ns = Some(now_ns);
        self.open.take().map(|(start_ns, cause, detail)| Gap {
            start_ns,
            end_ns: now_ns.max(start_ns),
            cause,
            detail,
        })
    }

    /// Called when nothing arrived; opens a stall gap once the threshold has passed.
    /// Returns true when a gap was opened now (for logging).
    pub fn on_idle(&mut self, now_ns: u64) -> bool {
        match (self.open.is_some(), self.last_data_ns) {
            (false, Some(last)) if now_ns.saturating_sub(last) > self.stall_after_ns => {
                self.open = Some((
                    last,
                    GapCause::Stall,
                    format!("no data for more than {} ms", self.stall_after_ns / 1_000_000),
                ));
                true
            }
            _ => false,
        }
    }

    /// The port failed: opens a gap (or turns a stall into a disconnect) from the last data.
    pub fn on_disconnect(&mut self, now_ns: u64, detail: String) {
        let start = match &self.open {
            Some((start, _, _)) => *start,
            None => self.last_data_ns.unwrap_or(now_ns),
        };
        self.open = Some((start, GapCause::Disconnected, detail));
    }

    /// A device counter jumped by `missing` samples between two samples.
    pub fn skipped(&self, start_ns: u64, end_ns: u64, missing: u64) -> Gap {
        Gap { start_ns, end_ns, cause: GapCause::Skipped, detail: format!("{missing} samples missing") }
    }

    /// Closes a gap still open when the session stops.
    pub fn finish(&mut self, now_ns: u64) -> Option<Gap> {
        self.open.take().map(|(start_ns, cause, detail)| Gap {
            start_ns,
            end_ns: now_ns.max(start_ns),
            cause,
            detail: format!("{detail}; still open when the session stopped"),
        })
    }

    pub fn in_gap(&self) -> bool {
        self.open.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stall_opens_after_threshold_and_closes_on_data() {
        let mut g = GapTracker::new(20_000_000.0, 5.0);
        assert!(g.on_data(10_000_000).is_none());
        assert!(!g.on_idle(100_000_000));
        assert!(g.on_idle(111_000_000));
        assert!(!g.on_idle(117_000_000), "opens once");
        let gap = g.on_data(130_000_000).unwrap();
        assert_eq!((gap.start_ns, gap.end_ns, gap.cause), (10_000_000, 130_000_000, GapCause::Stall));
        let fast = GapTracker::new(1e9 / 240.0, 5.0);
        assert_eq!(fast.stall_after_ns, MIN_STALL_NS);
        assert!(!g.in_gap());
    }

    #[test]
    fn disconnect_keeps_the_start_of_a_stall() {
        let mut g = GapTracker::new(1_000_000.0, 5.0);
        g.on_data(1_000_000);
        g.on_idle(60_000_000);
        g.on_disconnect(25_000_000, "port vanished".into());
        let gap = g.finish(40_000_000).unwrap();
        assert_eq!(gap.start_ns, 1_000_000);
        assert_eq!(gap.cause, GapCause::Disconnected);
        assert!(gap.detail.contains("still open"));
    }
}
