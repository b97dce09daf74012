-- Registration jobs and the placement of clouds in the site frame.
-- Same shared dialect as 0001. Times are integer microseconds since the Unix epoch; JSON documents
-- (a job's parameters and result, a 4x4 transform) are TEXT.

CREATE TABLE registrations (
    id           TEXT PRIMARY KEY,
    site_id      TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    kind         TEXT NOT NULL,             -- 'cloud' (cloud onto cloud) or 'georef' (SfM cloud by camera GPS)
    source_id    TEXT NOT NULL REFERENCES clouds(id) ON DELETE CASCADE,
    target_id    TEXT REFERENCES clouds(id) ON DELETE CASCADE,
    params       TEXT NOT NULL,             -- the validated request (voxel, prior, init, thresholds, cameras)
    state        TEXT NOT NULL,             -- queued | running | succeeded | failed | cancelled
    stage        TEXT,
    progress     DOUBLE PRECISION NOT NULL,
    attempts     BIGINT NOT NULL,           -- how many times it was started
    error        TEXT,
    result       TEXT,                      -- the `sitetwin register --json` object (or the georef fit)
    created_us   BIGINT NOT NULL,
    started_us   BIGINT,
    finished_us  BIGINT
);
CREATE INDEX registrations_by_site ON registrations (site_id, created_us);
CREATE INDEX registrations_by_state ON registrations (state);

-- Where a cloud sits in the site frame: p_site = transform * f(p_file), where f converts the cloud's
-- CRS into the site frame when `by_crs` is 1 and is the identity otherwise. Georeferenced clouds
-- without a row are placed by their CRS alone.
CREATE TABLE placements (
    cloud_id     TEXT PRIMARY KEY REFERENCES clouds(id) ON DELETE CASCADE,
    site_id      TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    via          TEXT NOT NULL,             -- 'registration' or 'georef'
    job_id       TEXT NOT NULL,
    by_crs       BIGINT NOT NULL,
    transform    TEXT NOT NULL,             -- JSON 4x4, row-major
    updated_us   BIGINT NOT NULL
);
CREATE INDEX placements_by_site ON placements (site_id);

-- Map builds (jobs) and the map versions they produce. A version's files live in
-- DATA_DIR/maps/<site id>/ (v<N>.laz, v<N>.lod<k>.bin); `lod` describes the levels (JSON).
CREATE TABLE map_builds (
    id           TEXT PRIMARY KEY,
    site_id      TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    state        TEXT NOT NULL,             -- queued | running | succeeded | failed
    reason       TEXT NOT NULL,             -- why it was asked for (request, registration …)
    error        TEXT,
    version      BIGINT,
    created_us   BIGINT NOT NULL,
    finished_us  BIGINT
);
CREATE INDEX map_builds_by_site ON map_builds (site_id, created_us);

CREATE TABLE map_versions (
    site_id      TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    version      BIGINT NOT NULL,
    build_id     TEXT NOT NULL,
    points       BIGINT NOT NULL,
    bytes        BIGINT NOT NULL,
    min_x DOUBLE PRECISION NOT NULL, min_y DOUBLE PRECISION NOT NULL, min_z DOUBLE PRECISION NOT NULL,
    max_x DOUBLE PRECISION NOT NULL, max_y DOUBLE PRECISION NOT NULL, max_z DOUBLE PRECISION NOT NULL,
    sources      TEXT NOT NULL,             -- JSON: per source cloud, points in and kept
    report       TEXT NOT NULL,             -- JSON: vertical-surface density before/after, coverage
    lod          TEXT NOT NULL,             -- JSON: levels (voxel, points)
    created_us   BIGINT NOT NULL,
    PRIMARY KEY (site_id, version)
);
