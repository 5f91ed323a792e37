-- The last sync check of each stream of a session (`graspdb sync check`, job kind
-- `sync_check`): how late the stream's stamps are against the tracker, measured on the
-- session itself. A new check of the same stream replaces the row.
CREATE TABLE sync_checks (
    session_id      TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    stream          TEXT NOT NULL,                -- the topic checked, e.g. /camera_left/image
    kind            TEXT NOT NULL,                -- "camera", "glove"
    reference       TEXT NOT NULL,                -- what it was checked against, e.g. /tracker/tf:object
    status          TEXT NOT NULL,                -- "ok", "too_little_motion", "no_calibration", ...
    lag_ns          INTEGER,                      -- signed; NULL unless status is ok
    uncertainty_ns  INTEGER,                      -- standard error of the lag
    samples         INTEGER NOT NULL,
    used            INTEGER NOT NULL,
    detail          TEXT NOT NULL DEFAULT '{}',   -- JSON: the estimate, calibration, parameters
    checked_ns      INTEGER NOT NULL,
    job_id          INTEGER REFERENCES jobs(id) ON DELETE SET NULL,   -- NULL: run by the CLI
    PRIMARY KEY (session_id, stream)
) STRICT;
