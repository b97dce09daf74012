// The camera field of view (web/viewer/cameras.js): drawn on the viewer's height grid, and with the
// server's exact hits where its `/cameras/{id}/view` answer has them. Plain `node --test tests/web/`.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { CameraSet, FOV_COLUMNS, FOV_ROWS } from '../../web/viewer/cameras.js';
import { HeightGrid } from '../../web/viewer/heightgrid.js';

/** Flat ground z = 0 over 0..60 × 0..60 at 1 m, as the viewer keeps a level (x, y, z, rgb). */
function ground() {
  const points = [];
  for (let x = 0; x <= 60; x++) for (let y = 0; y <= 60; y++) points.push([x, y, 0, 0]);
  const f = new Float32Array(points.length * 4);
  points.forEach((p, i) => f.set(p, i * 4));
  return new HeightGrid(f, points.length);
}

/** A camera 20 m over (30, 30) looking straight down (x_cam = R·X + t with R = diag(1, −1, −1)). */
function camera() {
  const set = new CameraSet();
  const R = [[1, 0, 0], [0, -1, 0], [0, 0, -1]];
  const C = [30, 30, 20];
  const t = R.map((r) => -(r[0] * C[0] + r[1] * C[1] + r[2] * C[2]));
  set.set([{ id: 'cam', name: 'cam', entry: { width: 640, height: 480 }, intrinsics: { fx: 800, fy: 800, cx: 319.5, cy: 239.5, distortion: [0, 0, 0, 0, 0] }, extrinsics: { rotation: R, translation: t } }]);
  return set.find('cam');
}

/** The z of every footprint triangle vertex (records of x, y, z, r, g, b, a). */
function heights(geometry) {
  const z = [];
  for (let k = 2; k < geometry.triangles.length; k += 7) z.push(geometry.triangles[k]);
  return z;
}

test('the footprint lies on the height grid, and takes the server view hits where it has them', () => {
  const c = camera(), grid = ground();
  assert.ok(c, 'the camera is drawable');
  const approximate = CameraSet.footprint(c, grid, 100);
  assert.ok(approximate && approximate.triangles.length > 0);
  assert.ok(heights(approximate).every((z) => Math.abs(z) < 0.01), 'on the flat ground');

  // The server says the left half of the image sees a roof 2 m up, and the rest nothing it hit.
  const cols = FOV_COLUMNS + 1, rows = FOV_ROWS + 1;
  const samples = [];
  for (let j = 0; j < rows; j++) {
    for (let i = 0; i < cols; i++) {
      samples.push(i <= FOV_COLUMNS / 2 ? { outcome: 'hit', point: [10 + i, 10 + j, 2] } : { outcome: 'left_map', point: null });
    }
  }
  const view = { corners: true, cols, rows, samples };
  const exact = CameraSet.footprint(c, grid, 100, view);
  const z = heights(exact);
  assert.ok(z.some((v) => Math.abs(v - 2) < 1e-6), 'the roof hits are used');
  assert.ok(z.some((v) => Math.abs(v) < 0.01), 'the rays the server did not see hit keep the height grid');

  // The server's centre may differ from the drawn camera's by rounding only.
  const same = CameraSet.footprint(c, grid, 100, { ...view, centre: [30.0004, 30, 20] });
  assert.deepEqual(heights(same), z, 'a view from the same centre is used');

  // A view on other nodes (or a cell-centre grid), or one marched from another pose (before a
  // recalibration), is not mixed in.
  const others = [
    { ...view, corners: false },
    { ...view, cols: cols - 1, samples: samples.slice(0, (cols - 1) * rows) },
    { ...view, centre: [30, 31, 20] },
    { ...view, centre: [30, 30, null] },
  ];
  for (const other of others) {
    assert.deepEqual(heights(CameraSet.footprint(c, grid, 100, other)), heights(approximate));
  }
});

test('a new map version makes the shown view stale and is announced, so the panel asks again', async () => {
  const { Viewer } = await import('../../web/viewer/viewer.js');
  const viewer = new Viewer({ getContext: () => null }); // no WebGL: the viewer keeps its state only
  const announced = [];
  viewer.on('mapversion', ({ version }) => announced.push(version));
  const index = (version) => ({ version, levels: [{ level: 0, points: 1 }], min: [0, 0, 0], max: [1, 1, 1] });
  const level = async () => new ArrayBuffer(0);

  await viewer.loadMap(index(3), level);
  assert.ok(viewer.viewIsCurrent({ map_version: 3 }), 'a view of the drawn version is current');
  assert.ok(!viewer.viewIsCurrent({ map_version: 2 }), 'a view of an older version is not');
  assert.ok(viewer.viewIsCurrent({}), "an older server's view, with no version, is taken as is");
  await viewer.loadMap(index(3), level);
  await viewer.loadMap(index(4), level);
  assert.deepEqual(announced, [3, 4], 'each new version is announced once, a reload of the same one is not');
  assert.ok(!viewer.viewIsCurrent({ map_version: 3 }));
});
