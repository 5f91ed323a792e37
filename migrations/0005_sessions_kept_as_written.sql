-- A session whose writer failed (a full disk, a file-size limit) when there was no room to
-- index its file is `failed` with kept_as_written = 1: the file is a clean MCAP prefix
-- (cut back to its last flush) without a summary. Every start indexes it once there is
-- room (the session then becomes `interrupted`), which clears the flag.
ALTER TABLE sessions ADD COLUMN kept_as_written INTEGER NOT NULL DEFAULT 0 CHECK (kept_as_written IN (0, 1));
