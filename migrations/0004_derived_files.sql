-- Files derived from a session by recognition (e.g. per-frame hand postures as an MCAP
-- channel). The session's own file is never rewritten; derived files live beside it under
-- <data>/derived/<session-id>/ and are deleted with the session.
CREATE TABLE derived_files (
    id          INTEGER PRIMARY KEY,
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    kind        TEXT NOT NULL,                -- "posture", ...
    job_id      INTEGER REFERENCES jobs(id) ON DELETE SET NULL,   -- NULL: written by the CLI
    model_id    INTEGER,                      -- the model that produced it (kept if the model goes)
    path        TEXT NOT NULL UNIQUE,         -- relative to the data directory
    topics      TEXT NOT NULL DEFAULT '[]',   -- JSON list of channel topics
    messages    INTEGER NOT NULL,
    bytes       INTEGER NOT NULL,
    sha256      TEXT NOT NULL,
    created_ns  INTEGER NOT NULL
) STRICT;
CREATE INDEX derived_files_session ON derived_files(session_id);
