-- The ingest log: every detection frame a camera sent, as the line it arrived in, kept until the
-- positions computed from it are stored. It is what makes an acknowledged ingest batch durable: a
-- server that crashes replays the frames after its last stored fusion step.
-- (camera_id, t_us, frame) is the identity of a frame: a re-sent frame is a duplicate, a camera that
-- restarted and counts frames from zero again is not.

CREATE TABLE ingest_frames (
    site_id      TEXT NOT NULL REFERENCES sites(id) ON DELETE CASCADE,
    camera_id    TEXT NOT NULL,
    frame        BIGINT NOT NULL,
    t_us         BIGINT NOT NULL,
    received_us  BIGINT NOT NULL,
    line         TEXT NOT NULL,
    PRIMARY KEY (camera_id, t_us, frame)
);
CREATE INDEX ingest_frames_by_site_time ON ingest_frames (site_id, t_us, camera_id, frame);
