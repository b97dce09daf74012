-- Cameras of a site: the DESIGN.md cameras.json entry as posted, and what the server derived from it
-- (the intrinsics and extrinsics in force, the calibration report, the ground correspondences the
-- homography is fitted to). JSON columns are TEXT: they are read and written whole, never queried.
-- A camera's name (the entry's `id`) is unique per site.

CREATE TABLE cameras (
    id               TEXT PRIMARY KEY,
    site_id          TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    name             TEXT NOT NULL,
    record_json      TEXT NOT NULL,
    intrinsics_json  TEXT NOT NULL,
    extrinsics_json  TEXT NOT NULL,
    report_json      TEXT NOT NULL,
    ground_json      TEXT NOT NULL,
    created_us       BIGINT NOT NULL,
    updated_us       BIGINT NOT NULL,
    UNIQUE (site_id, name)
);
CREATE INDEX cameras_by_site ON cameras (site_id, created_us);
