// Closed-form checks of the viewer's geometry (web/viewer/math.js), runnable with plain
// `node --test tests/web/` — no browser, no packages.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import {
  mat4, vec3, projectToScreen, unprojectRay, ellipseFromCovariance, ellipsePoints, niceLength, formatLength,
  metresPerPixel, cameraCentre, pixelToSite, pixelRayDirection, undistortPixel, rayBoxRange, distanceToSegment2d,
} from '../../web/viewer/math.js';

const close = (a, b, eps = 1e-9, what = '') => assert.ok(Math.abs(a - b) <= eps, `${what} ${a} ≠ ${b} (±${eps})`);
const closeVec = (a, b, eps = 1e-9) => a.forEach((v, i) => close(v, b[i], eps, `[${i}]`));

test('mat4.invert inverts a general matrix and refuses a singular one', () => {
  // Dense, non-symmetric, integer entries: every cofactor term matters.
  const m = Float64Array.from([2, 1, 1, 3, 1, 3, 2, 1, 4, 1, 2, 2, 1, 2, 1, 5]);
  const inv = mat4.invert(m);
  assert.ok(inv, 'invertible');
  closeVec(mat4.multiply(m, inv), mat4.identity(), 1e-12);
  closeVec(mat4.multiply(inv, m), mat4.identity(), 1e-12);
  const singular = Float64Array.from([1, 2, 3, 4, 2, 4, 6, 8, 0, 1, 0, 0, 0, 0, 1, 0]);
  assert.equal(mat4.invert(singular), null);
});

test('mat4.invert of a perspective · lookAt is its inverse', () => {
  const vp = mat4.multiply(mat4.perspective(0.9, 1.5, 0.1, 500), mat4.lookAt([30, -40, 20], [0, 0, 0], [0, 0, 1]));
  closeVec(mat4.multiply(vp, mat4.invert(vp)), mat4.identity(), 1e-9);
});

test('lookAt maps the eye to the origin and the target onto −z', () => {
  const eye = [10, -20, 5], target = [10, 0, 5];
  const v = mat4.lookAt(eye, target, [0, 0, 1]);
  closeVec(mat4.transform4(v, eye), [0, 0, 0, 1], 1e-12);
  closeVec(mat4.transform4(v, target), [0, 0, -20, 1], 1e-12);
  // Looking north with z up: east is screen right (+x), up is screen up (+y).
  closeVec(mat4.transform4(v, [11, 0, 5]), [1, 0, -20, 1], 1e-12);
  closeVec(mat4.transform4(v, [10, 0, 6]), [0, 1, -20, 1], 1e-12);
});

test('projection puts the target at the screen centre and a point at the fov edge on the border', () => {
  const fovy = Math.PI / 2; // tan(45°) = 1: a point 10 m ahead and 10 m up is on the top edge
  const vp = mat4.multiply(mat4.perspective(fovy, 2, 0.1, 100), mat4.lookAt([0, 0, 0], [0, 10, 0], [0, 0, 1]));
  closeVec(projectToScreen(vp, [0, 10, 0], 800, 400), [400, 200, 10], 1e-9);
  closeVec(projectToScreen(vp, [0, 10, 10], 800, 400).slice(0, 2), [400, 0], 1e-9);
  closeVec(projectToScreen(vp, [20, 10, 0], 800, 400).slice(0, 2), [800, 200], 1e-9); // aspect 2
  assert.equal(projectToScreen(vp, [0, -5, 0], 800, 400), null, 'behind the eye');
});

test('unprojectRay is the inverse of the projection', () => {
  const vp = mat4.multiply(mat4.perspective(0.8, 1.6, 0.5, 800), mat4.lookAt([-50, -60, 40], [5, 5, 0], [0, 0, 1]));
  const inv = mat4.invert(vp);
  for (const p of [[5, 5, 0], [20, -10, 3], [-15, 30, 12]]) {
    const [x, y] = projectToScreen(vp, p, 1280, 800);
    const { origin, dir } = unprojectRay(inv, x, y, 1280, 800);
    // The point lies on the ray: its distance to the ray is ~0.
    const v = vec3.sub(p, origin);
    const off = vec3.sub(v, vec3.scale(dir, vec3.dot(v, dir)));
    close(vec3.length(off), 0, 1e-6, 'distance to ray');
    close(vec3.length(dir), 1, 1e-12, 'unit direction');
  }
});

test('ellipse from covariance: axis-aligned, rotated by 45°, degenerate and invalid', () => {
  const e = ellipseFromCovariance([[4, 0], [0, 1]], 2);
  close(e.a, 4); // 2 · √4
  close(e.b, 2); // 2 · √1
  close(e.angle, 0);
  // [[2, 1], [1, 2]] has eigenvalues 3 (along [1, 1]) and 1 (along [1, −1]).
  const r = ellipseFromCovariance([[2, 1], [1, 2]], 2);
  close(r.a, 2 * Math.sqrt(3), 1e-12);
  close(r.b, 2, 1e-12);
  close(r.angle, Math.PI / 4, 1e-12);
  // Every generated point satisfies xᵀ Σ⁻¹ x = 2² (on the 2σ contour).
  const inv = [[2 / 3, -1 / 3], [-1 / 3, 2 / 3]];
  for (const [x, y] of ellipsePoints([0, 0, 0], r, 16)) close(x * (inv[0][0] * x + inv[0][1] * y) + y * (inv[1][0] * x + inv[1][1] * y), 4, 1e-9);
  const line = ellipseFromCovariance([[1, 1], [1, 1]], 2);
  close(line.b, 0, 1e-12);
  assert.equal(ellipseFromCovariance([[NaN, 0], [0, 1]]), null);
  assert.equal(ellipseFromCovariance([[-1, 0], [0, 1]]), null);
  assert.equal(ellipseFromCovariance(null), null);
});

test('niceLength picks 1, 2 or 5 × 10ⁿ not above the limit', () => {
  assert.equal(niceLength(120), 100);
  assert.equal(niceLength(99), 50);
  assert.equal(niceLength(49.9), 20);
  assert.equal(niceLength(19.9), 10);
  assert.equal(niceLength(5), 5);
  close(niceLength(0.3), 0.2, 1e-15);
  close(niceLength(0.0071), 0.005, 1e-15);
  assert.equal(niceLength(0), 0);
  assert.equal(niceLength(-3), 0);
  assert.equal(niceLength(Infinity), 0);
  assert.equal(formatLength(2000), '2 km');
  assert.equal(formatLength(12.345), '12.3 m');
  assert.equal(formatLength(0.5), '50 cm');
  assert.equal(formatLength(0.002), '2 mm');
});

test('metresPerPixel: a 90° view 10 m away spans 20 m over the height', () => {
  close(metresPerPixel(10, Math.PI / 2, 400), 20 / 400, 1e-12);
});

test('camera centre C = −Rᵀt and pixel rays of a pinhole camera', () => {
  // A camera at C = (1, 2, 3) looking north (+y), image x = east, image y = down.
  const R = [[1, 0, 0], [0, 0, -1], [0, 1, 0]];
  const C = [1, 2, 3];
  const t = R.map((row) => -vec3.dot(row, C));
  const camera = { intrinsics: { fx: 500, fy: 500, cx: 319.5, cy: 239.5, distortion: [0, 0, 0, 0, 0] }, extrinsics: { rotation: R, translation: t } };
  closeVec(cameraCentre(camera.extrinsics), C, 1e-12);
  // The principal point looks straight ahead; 5 m deep is 5 m north of C.
  closeVec(pixelToSite(camera, 319.5, 239.5, 5), [1, 7, 3], 1e-12);
  // 500 px right of the principal point at depth 5 is 5 m east; 500 px down is 5 m lower.
  closeVec(pixelToSite(camera, 819.5, 739.5, 5), [6, 7, -2], 1e-12);
  closeVec(pixelRayDirection(camera, 819.5, 239.5), vec3.normalize([1, 1, 0]), 1e-12);
});

test('undistortPixel inverts the OpenCV distortion model', () => {
  const intrinsics = { fx: 800, fy: 780, cx: 640, cy: 360, distortion: [-0.28, 0.09, 0.001, -0.0005, -0.01] };
  const [k1, k2, p1, p2, k3] = intrinsics.distortion;
  for (const [x, y] of [[0.3, -0.2], [-0.5, 0.35], [0.05, 0.6]]) {
    const r2 = x * x + y * y;
    const radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
    const xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    const yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    closeVec(undistortPixel(intrinsics, intrinsics.fx * xd + intrinsics.cx, intrinsics.fy * yd + intrinsics.cy), [x, y], 1e-9);
  }
});

test('rayBoxRange and distanceToSegment2d', () => {
  closeVec(rayBoxRange([-5, 0.5, 0.5], [1, 0, 0], [0, 0, 0], [1, 1, 1]), [5, 6], 1e-12);
  assert.equal(rayBoxRange([-5, 2, 0.5], [1, 0, 0], [0, 0, 0], [1, 1, 1]), null);
  closeVec(rayBoxRange([0.5, 0.5, 0.5], [0, 0, 1], [0, 0, 0], [1, 1, 1]), [0, 0.5], 1e-12);
  close(distanceToSegment2d([5, 3], [0, 0], [10, 0]), 3);
  close(distanceToSegment2d([13, 4], [0, 0], [10, 0]), 5);
});
