-- The fused object database: objects (one global identity each), the camera tracks bound to them, and
-- their positions over time. One dialect for SQLite and PostgreSQL; times are integer microseconds on
-- the site clock (seconds since the Unix epoch for live sites).

CREATE TABLE objects (
    id          TEXT PRIMARY KEY,
    site_id     TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    class       TEXT NOT NULL,
    first_us    BIGINT NOT NULL,
    last_us     BIGINT NOT NULL
);
-- `?from=&to=` lists a site's objects whose [first, last] seen overlaps the range.
CREATE INDEX objects_by_site ON objects (site_id, last_us);

-- A camera track (camera id + tracker track id) that contributed to an object, and when.
CREATE TABLE object_bindings (
    object_id   TEXT NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
    camera_id   TEXT NOT NULL,
    camera      TEXT NOT NULL,
    track       BIGINT NOT NULL,
    first_us    BIGINT NOT NULL,
    last_us     BIGINT NOT NULL,
    PRIMARY KEY (object_id, camera_id, track)
);

-- One row per object per fusion step. The primary key (object, t) makes a re-delivered step a no-op
-- (INSERT … ON CONFLICT DO NOTHING) and serves trajectories; the (site, t) index serves `?at=` and
-- time-range scans of a site, and retention.
CREATE TABLE positions (
    object_id   TEXT NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
    site_id     TEXT NOT NULL,
    t_us        BIGINT NOT NULL,
    x DOUBLE PRECISION NOT NULL, y DOUBLE PRECISION NOT NULL, z DOUBLE PRECISION NOT NULL,
    lat DOUBLE PRECISION NOT NULL, lon DOUBLE PRECISION NOT NULL, h DOUBLE PRECISION NOT NULL,
    -- Covariance (site frame, m²), upper triangle row by row.
    cxx DOUBLE PRECISION NOT NULL, cxy DOUBLE PRECISION NOT NULL, cxz DOUBLE PRECISION NOT NULL,
    cyy DOUBLE PRECISION NOT NULL, cyz DOUBLE PRECISION NOT NULL, czz DOUBLE PRECISION NOT NULL,
    vx DOUBLE PRECISION NOT NULL, vy DOUBLE PRECISION NOT NULL, vz DOUBLE PRECISION NOT NULL,
    method      TEXT NOT NULL,
    predicted   BIGINT NOT NULL,
    degraded    BIGINT NOT NULL,
    -- JSON array of {"camera_id","camera","track"}.
    sources     TEXT NOT NULL,
    map_version BIGINT,
    PRIMARY KEY (object_id, t_us)
);
CREATE INDEX positions_by_site_time ON positions (site_id, t_us);

-- The newest step stored per site (also steps with no objects), so the pipeline resumes after a restart.
CREATE TABLE object_progress (
    site_id     TEXT PRIMARY KEY REFERENCES sites(id) ON DELETE CASCADE,
    last_us     BIGINT NOT NULL
);
