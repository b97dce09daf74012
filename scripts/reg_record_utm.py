"""Prints UTM reference points computed by PROJ (pyproj), for geodesy/tm.rs's unit test.

Run once in the Open3D venv (`scripts/.venv-o3d/bin/pip install pyproj`); the printed Rust array is
pasted into `registration/src/geodesy/tm.rs` (UTM_POINTS). PROJ's `utm` uses the same 6th-order
Krüger series (Poder/Engsager), so agreement to 1 mm is expected and a bug shows as metres.
"""
from pyproj import Transformer

POINTS = [  # (zone, north, lat, lon)
    (18, True, 38.8895, -76.5617),
    (18, True, 0.5, -77.9),
    (18, True, 72.0, -70.0),
    (31, True, 51.4778, 0.0015),
    (56, False, -33.8568, 151.2153),
    (56, False, -80.0, 150.5),
    (1, True, 10.0, -179.5),
    (33, True, 48.0, 20.9),
]
for zone, north, lat, lon in POINTS:
    epsg = (32600 if north else 32700) + zone
    t = Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True)
    e, n = t.transform(lon, lat)
    print(f"        ({zone}, {str(north).lower()}, {lat}, {lon}, {e:.4f}, {n:.4f}),")
