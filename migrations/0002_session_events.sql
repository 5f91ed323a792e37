-- Events of a session that are not annotations: gaps in a device's data (stall, unplug,
-- skipped samples) and device faults. Mirrors the /events channel of the session's MCAP.
CREATE TABLE session_events (
    id          INTEGER PRIMARY KEY,
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    kind        TEXT NOT NULL,              -- "gap", "device_error"
    device      TEXT NOT NULL DEFAULT '',
    start_ns    INTEGER NOT NULL,
    end_ns      INTEGER NOT NULL,
    detail      TEXT NOT NULL DEFAULT '{}'  -- JSON: cause, free text
) STRICT;
CREATE INDEX session_events_by_session ON session_events(session_id, start_ns);
