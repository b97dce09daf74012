-- Whether a stored position is the live pipeline's filtered one (0) or was revised with the states
-- smoothed over the frames after it (1, `serve --smoothing-lag`). Rows stored before this migration
-- are filtered. One dialect for SQLite and PostgreSQL.

ALTER TABLE positions ADD COLUMN smoothed BIGINT NOT NULL DEFAULT 0;
