-- Sites, stored point clouds and API tokens.
-- One dialect serves SQLite and PostgreSQL: TEXT, BIGINT, DOUBLE PRECISION and simple constraints
-- mean the same in both. Times are integer microseconds since the Unix epoch.

CREATE TABLE sites (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    origin_lat  DOUBLE PRECISION,
    origin_lon  DOUBLE PRECISION,
    origin_h    DOUBLE PRECISION,
    created_us  BIGINT NOT NULL,
    updated_us  BIGINT NOT NULL
);

CREATE TABLE clouds (
    id              TEXT PRIMARY KEY,
    site_id         TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    name            TEXT NOT NULL,
    kind            TEXT NOT NULL,
    format          TEXT NOT NULL,
    format_version  TEXT,
    point_format    BIGINT,
    points          BIGINT NOT NULL,
    min_x DOUBLE PRECISION NOT NULL, min_y DOUBLE PRECISION NOT NULL, min_z DOUBLE PRECISION NOT NULL,
    max_x DOUBLE PRECISION NOT NULL, max_y DOUBLE PRECISION NOT NULL, max_z DOUBLE PRECISION NOT NULL,
    has_intensity   BIGINT NOT NULL,
    has_rgb         BIGINT NOT NULL,
    has_normals     BIGINT NOT NULL,
    has_gps_time    BIGINT NOT NULL,
    density_per_m2  DOUBLE PRECISION,
    crs             TEXT,
    crs_source      TEXT,
    file_crs        TEXT,
    sha256          TEXT NOT NULL,
    bytes           BIGINT NOT NULL,
    file_name       TEXT NOT NULL,
    laz_state       TEXT NOT NULL,
    laz_error       TEXT,
    laz_bytes       BIGINT,
    created_us      BIGINT NOT NULL,
    UNIQUE (site_id, name)
);
CREATE INDEX clouds_by_site ON clouds (site_id, created_us);

CREATE TABLE tokens (
    id          TEXT PRIMARY KEY,
    name        TEXT,
    role        TEXT NOT NULL,
    hash        TEXT NOT NULL UNIQUE,
    created_us  BIGINT NOT NULL,
    revoked_us  BIGINT
);
