-- Large models live in files under <data>/models/ (posture models: format 2, a compact
-- binary container); the catalog row keeps kind, name, parameters, a small JSON summary in
-- `data`, and where the payload is with its size and checksum, both checked on every load.
-- Rows with `file` NULL keep the whole model as JSON in `data`, as before.
ALTER TABLE models ADD COLUMN file TEXT;            -- relative to the data directory, e.g. models/posture-<sha16>.gdbm
ALTER TABLE models ADD COLUMN file_bytes INTEGER;  -- the file's exact size
ALTER TABLE models ADD COLUMN file_sha256 TEXT;    -- hex SHA-256 of the whole file
