// The viewer's CPU-side ray queries (web/viewer/picking.js, web/viewer/heightgrid.js) on synthetic
// levels whose answers are known in closed form. Plain `node --test tests/web/`.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { PointIndex } from '../../web/viewer/picking.js';
import { HeightGrid } from '../../web/viewer/heightgrid.js';
import { vec3 } from '../../web/viewer/math.js';

/** Records (as the Float32Array view the viewer keeps) for `points`. */
function level(points) {
  const f = new Float32Array(points.length * 4);
  points.forEach((p, i) => f.set(p, i * 4));
  return f;
}

/** A 1 m ground grid on z = 0 over 0..100 × 0..100, and a 4 × 4 m roof at z = 10 over (50, 50). */
function site() {
  const points = [];
  for (let x = 0; x <= 100; x++) for (let y = 0; y <= 100; y++) points.push([x, y, 0]);
  for (let x = 48; x <= 52; x += 0.5) for (let y = 48; y <= 52; y += 0.5) points.push([x, y, 10]);
  return { positions: level(points), count: points.length };
}

const down = [0, 0, -1];
// Looking straight down from 100 m with 1 mrad per pixel: 6 px is 0.6 m on the ground.
const PIXEL_ANGLE = 0.001;

test('a ray picks the nearest point within the pixel tolerance, and nothing outside it', () => {
  const { positions, count } = site();
  const index = new PointIndex(positions, count);
  const hit = index.nearestToRay([20.2, 30.1, 100], down, down, PIXEL_ANGLE, 6);
  assert.deepEqual(hit.position, [20, 30, 0]);
  // 0.5 m from the nearest grid point is 5 px at 100 m: inside 6 px, outside 4 px.
  assert.ok(index.nearestToRay([20.5, 30, 100], down, down, PIXEL_ANGLE, 6));
  assert.equal(index.nearestToRay([20.5, 30, 100], down, down, PIXEL_ANGLE, 4), null);
  assert.equal(index.nearestToRay([20.5, 30.5, 100], down, down, PIXEL_ANGLE, 6), null, '0.71 m is 7.1 px at 100 m');
  assert.equal(index.nearestToRay([300, 300, 100], down, down, PIXEL_ANGLE, 6), null, 'off the map');
});

test('the surface seen wins over a point closer to the ray behind it', () => {
  const { positions, count } = site();
  const index = new PointIndex(positions, count);
  // Over the roof the ground points straight below are hidden: the roof point is picked, even where
  // a ground point lies exactly on the ray (50, 50, 0) and the roof point is 0.1 m off it.
  const hit = index.nearestToRay([50.1, 50, 100], down, down, PIXEL_ANGLE, 6);
  assert.equal(hit.position[2], 10);
  assert.deepEqual(hit.position.slice(0, 2), [50, 50]);
});

test('an oblique ray picks the first point along it', () => {
  const { positions, count } = site();
  const index = new PointIndex(positions, count);
  // Aimed from (0, 50, 40) at the roof's west edge (48, 50, 10): that point, not the ground behind.
  const origin = [0, 50, 40];
  const dir = vec3.normalize(vec3.sub([48, 50, 10], origin));
  const hit = index.nearestToRay(origin, dir, dir, PIXEL_ANGLE, 6);
  assert.deepEqual(hit.position, [48, 50, 10]);
});

test('the height grid meets a flat surface where the ray does, and misses upward rays', () => {
  const points = [];
  for (let x = 0; x <= 50; x += 0.5) for (let y = 0; y <= 50; y += 0.5) points.push([x, y, 2]);
  const grid = new HeightGrid(level(points), points.length);
  const dir = vec3.normalize([1, 0, -1]);
  const t = grid.intersect([10, 20, 12], dir, 1000);
  // z = 2 is 10 m down along a 45° ray: t = 10 √2, at (20, 20, 2).
  assert.ok(Math.abs(t - 10 * Math.SQRT2) < 1e-3, `t = ${t}`);
  assert.equal(grid.intersect([10, 20, 12], vec3.normalize([1, 0, 0.2]), 1000), null);
  // A shallow ray that would land past the east edge (x = 50) misses, and ends on that edge.
  const shallow = vec3.normalize([1, 0, -0.02]); // reaches z = 2 at x = 60
  assert.equal(grid.intersect([10, 20, 3], shallow, 1000), null);
  const edge = grid.edgePoint([10, 20, 3], shallow, 1000);
  assert.ok(Math.abs(edge[0] - 50) < grid.cell && Math.abs(edge[1] - 20) < 1e-9 && edge[2] === 2, `edge ${edge}`);
  assert.equal(grid.edgePoint([10, 20, 3], vec3.normalize([1, 0, 0.1]), 1000), null, 'an upward ray has no edge point');
});

test('a gap in the surface does not let a grazing ray through', () => {
  // Ground at z = 0 with a 3 m wide strip of no points across x = 20..23; a ray grazing down at
  // 1:10 crosses z = 0 inside the strip and must stop there, not under the ground beyond it.
  const points = [];
  for (let x = 0; x <= 50; x += 0.25) for (let y = 0; y <= 10; y += 0.25) if (x < 20 || x > 23) points.push([x, y, 0]);
  const grid = new HeightGrid(level(points), points.length);
  const dir = vec3.normalize([1, 0, -0.1]);
  const t = grid.intersect([0, 5, 2.15], dir, 1000);
  const hit = vec3.add([0, 5, 2.15], vec3.scale(dir, t));
  assert.ok(hit[0] > 20 && hit[0] < 23, `hit at x = ${hit[0]}`);
});
