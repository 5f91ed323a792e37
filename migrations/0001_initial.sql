-- graspdb catalog, first schema. Append-only: never edit a landed migration, add a new one.
-- Times are integer nanoseconds since the Unix epoch (*_ns). JSON columns hold objects.

CREATE TABLE scenarios (
    id          INTEGER PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    task        TEXT NOT NULL DEFAULT '',
    object      TEXT NOT NULL DEFAULT '',
    device_set  TEXT NOT NULL DEFAULT '[]',   -- JSON array of device names
    created_ns  INTEGER NOT NULL,
    updated_ns  INTEGER NOT NULL
) STRICT;

CREATE TABLE subjects (
    id          INTEGER PRIMARY KEY,
    code        TEXT NOT NULL UNIQUE,
    notes       TEXT NOT NULL DEFAULT '',
    created_ns  INTEGER NOT NULL,
    updated_ns  INTEGER NOT NULL
) STRICT;

CREATE TABLE devices (
    id            INTEGER PRIMARY KEY,
    name          TEXT NOT NULL UNIQUE,       -- the config's name, e.g. "tracker"
    kind          TEXT NOT NULL,              -- "liberty", "glove5dt", ...
    model         TEXT NOT NULL DEFAULT '',
    serial        TEXT NOT NULL DEFAULT '',
    spec          TEXT NOT NULL DEFAULT '{}', -- JSON: port, rate, stations, units, items
    last_seen_ns  INTEGER
) STRICT;

CREATE TABLE sessions (
    id             TEXT PRIMARY KEY,          -- UUIDv7
    scenario_id    INTEGER NOT NULL REFERENCES scenarios(id),
    subject_id     INTEGER NOT NULL REFERENCES subjects(id),
    state          TEXT NOT NULL CHECK (state IN ('recording', 'complete', 'interrupted', 'failed')),
    labels         TEXT NOT NULL DEFAULT '{}', -- JSON object of string labels
    started_ns     INTEGER NOT NULL,
    stopped_ns     INTEGER,
    mcap_path      TEXT NOT NULL,             -- relative to the data directory
    bytes          INTEGER NOT NULL DEFAULT 0,
    sha256         TEXT,
    checkpoint_ns  INTEGER,
    error          TEXT
) STRICT;
CREATE INDEX sessions_by_state ON sessions(state);
CREATE INDEX sessions_by_scenario ON sessions(scenario_id, started_ns);
CREATE INDEX sessions_by_subject ON sessions(subject_id, started_ns);

CREATE TABLE session_devices (
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    device_id   INTEGER NOT NULL REFERENCES devices(id),
    info        TEXT NOT NULL DEFAULT '{}',   -- JSON: what the device reported at start
    PRIMARY KEY (session_id, device_id)
) STRICT;

CREATE TABLE session_streams (
    session_id      TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    topic           TEXT NOT NULL,
    device          TEXT NOT NULL,
    message_type    TEXT NOT NULL,
    messages        INTEGER NOT NULL DEFAULT 0,
    bytes           INTEGER NOT NULL DEFAULT 0,
    drops           INTEGER NOT NULL DEFAULT 0,
    decode_errors   INTEGER NOT NULL DEFAULT 0,
    gaps            INTEGER NOT NULL DEFAULT 0,
    first_log_ns    INTEGER,
    last_log_ns     INTEGER,
    clock           TEXT,                     -- JSON: the final ClockModel of the stream
    PRIMARY KEY (session_id, topic)
) STRICT;

CREATE TABLE calibrations (
    id          INTEGER PRIMARY KEY,
    kind        TEXT NOT NULL,                -- "tracker_camera", "glove_range", ...
    device      TEXT NOT NULL DEFAULT '',
    subject_id  INTEGER REFERENCES subjects(id),
    version     INTEGER NOT NULL,
    valid       INTEGER NOT NULL DEFAULT 1 CHECK (valid IN (0, 1)),
    params      TEXT NOT NULL,                -- JSON: the full matrices / ranges
    inputs      TEXT NOT NULL DEFAULT '{}',   -- JSON: what it was computed from
    quality     TEXT NOT NULL DEFAULT '{}',   -- JSON: error figures
    created_ns  INTEGER NOT NULL,
    UNIQUE (kind, device, subject_id, version)
) STRICT;

CREATE TABLE session_calibrations (
    session_id      TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    calibration_id  INTEGER NOT NULL REFERENCES calibrations(id),
    PRIMARY KEY (session_id, calibration_id)
) STRICT;

CREATE TABLE models (
    id          INTEGER PRIMARY KEY,
    kind        TEXT NOT NULL,                -- "trajectory", "posture", "skin", ...
    name        TEXT NOT NULL DEFAULT '',
    params      TEXT NOT NULL DEFAULT '{}',
    data        TEXT NOT NULL,                -- JSON: the trained model
    training    TEXT NOT NULL DEFAULT '{}',   -- JSON: sessions / files it was trained on
    created_ns  INTEGER NOT NULL
) STRICT;

CREATE TABLE jobs (
    id           INTEGER PRIMARY KEY,
    kind         TEXT NOT NULL,
    state        TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    params       TEXT NOT NULL DEFAULT '{}',
    progress     REAL NOT NULL DEFAULT 0,
    items_done   INTEGER NOT NULL DEFAULT 0,
    items_total  INTEGER NOT NULL DEFAULT 0,
    error        TEXT,
    created_ns   INTEGER NOT NULL,
    started_ns   INTEGER,
    finished_ns  INTEGER
) STRICT;
CREATE INDEX jobs_by_state ON jobs(state, id);

CREATE TABLE job_results (
    id          INTEGER PRIMARY KEY,
    job_id      INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
    session_id  TEXT REFERENCES sessions(id) ON DELETE CASCADE,
    result      TEXT NOT NULL,                -- JSON
    created_ns  INTEGER NOT NULL
) STRICT;

CREATE TABLE annotations (
    id          INTEGER PRIMARY KEY,
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    time_ns     INTEGER NOT NULL,
    label       TEXT NOT NULL,
    source      TEXT NOT NULL DEFAULT 'user',
    created_ns  INTEGER NOT NULL
) STRICT;
CREATE INDEX annotations_by_session ON annotations(session_id, time_ns);
