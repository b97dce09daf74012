//! Point-cloud readers and writers (being written: see the I/O brief).
