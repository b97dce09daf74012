//! The viewer's geometry as pure functions, so it can be checked with plain `node --test` without a
//! browser (tests/web/viewer_math.test.mjs).
//!
//! Matrices are 4×4, column-major in a Float64Array (WebGL's layout; copied into a Float32Array only
//! when handed to a shader), so site coordinates in metres keep their precision until the last step.
//! Vectors are plain 3-element arrays. Everything is in the site frame: x east, y north, z up.

export const vec3 = {
  add: (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]],
  sub: (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]],
  scale: (a, s) => [a[0] * s, a[1] * s, a[2] * s],
  dot: (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2],
  cross: (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
  length: (a) => Math.hypot(a[0], a[1], a[2]),
  distance: (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]),
  normalize(a) {
    const l = Math.hypot(a[0], a[1], a[2]);
    return l > 0 ? [a[0] / l, a[1] / l, a[2] / l] : [0, 0, 0];
  },
  lerp: (a, b, t) => [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t],
};

export const mat4 = {
  identity() {
    const m = new Float64Array(16);
    m[0] = m[5] = m[10] = m[15] = 1;
    return m;
  },

  /** a · b (apply b first). */
  multiply(a, b) {
    const out = new Float64Array(16);
    for (let c = 0; c < 4; c++) {
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        out[c * 4 + r] = s;
      }
    }
    return out;
  },

  /** The inverse, or null when the matrix is singular. Cofactor expansion (exact for the small
   *  integers the tests use, and well-conditioned for view/projection matrices). */
  invert(m) {
    const [a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33] = m;
    const b00 = a00 * a11 - a01 * a10, b01 = a00 * a12 - a02 * a10, b02 = a00 * a13 - a03 * a10;
    const b03 = a01 * a12 - a02 * a11, b04 = a01 * a13 - a03 * a11, b05 = a02 * a13 - a03 * a12;
    const b06 = a20 * a31 - a21 * a30, b07 = a20 * a32 - a22 * a30, b08 = a20 * a33 - a23 * a30;
    const b09 = a21 * a32 - a22 * a31, b10 = a21 * a33 - a23 * a31, b11 = a22 * a33 - a23 * a32;
    const det = b00 * b11 - b01 * b10 + b02 * b09 + b03 * b08 - b04 * b07 + b05 * b06;
    if (!Number.isFinite(det) || Math.abs(det) < 1e-300) return null;
    const d = 1 / det;
    return Float64Array.from([
      (a11 * b11 - a12 * b10 + a13 * b09) * d, (a02 * b10 - a01 * b11 - a03 * b09) * d,
      (a31 * b05 - a32 * b04 + a33 * b03) * d, (a22 * b04 - a21 * b05 - a23 * b03) * d,
      (a12 * b08 - a10 * b11 - a13 * b07) * d, (a00 * b11 - a02 * b08 + a03 * b07) * d,
      (a32 * b02 - a30 * b05 - a33 * b01) * d, (a20 * b05 - a22 * b02 + a23 * b01) * d,
      (a10 * b10 - a11 * b08 + a13 * b06) * d, (a01 * b08 - a00 * b10 - a03 * b06) * d,
      (a30 * b04 - a31 * b02 + a33 * b00) * d, (a21 * b02 - a20 * b04 - a23 * b00) * d,
      (a11 * b07 - a10 * b09 - a12 * b06) * d, (a00 * b09 - a01 * b07 + a02 * b06) * d,
      (a31 * b01 - a30 * b03 - a32 * b00) * d, (a20 * b03 - a21 * b01 + a22 * b00) * d,
    ]);
  },

  /** OpenGL perspective projection; `fovy` in radians, depth mapped to clip z in [-w, w]. */
  perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2);
    const m = new Float64Array(16);
    m[0] = f / aspect;
    m[5] = f;
    m[10] = (far + near) / (near - far);
    m[11] = -1;
    m[14] = (2 * far * near) / (near - far);
    return m;
  },

  /** World → view (camera looks down its −z, `up` roughly its +y). */
  lookAt(eye, target, up) {
    const f = vec3.normalize(vec3.sub(target, eye));
    let s = vec3.normalize(vec3.cross(f, up));
    if (vec3.length(s) === 0) s = vec3.normalize(vec3.cross(f, [0, 1, 0])); // looking along `up`
    const u = vec3.cross(s, f);
    const m = mat4.identity();
    m[0] = s[0]; m[4] = s[1]; m[8] = s[2];
    m[1] = u[0]; m[5] = u[1]; m[9] = u[2];
    m[2] = -f[0]; m[6] = -f[1]; m[10] = -f[2];
    m[12] = -vec3.dot(s, eye);
    m[13] = -vec3.dot(u, eye);
    m[14] = vec3.dot(f, eye);
    return m;
  },

  /** m · [p, 1] as homogeneous [x, y, z, w]. */
  transform4(m, p) {
    const [x, y, z] = p;
    return [
      m[0] * x + m[4] * y + m[8] * z + m[12],
      m[1] * x + m[5] * y + m[9] * z + m[13],
      m[2] * x + m[6] * y + m[10] * z + m[14],
      m[3] * x + m[7] * y + m[11] * z + m[15],
    ];
  },
};

/** The CSS-pixel position of site point `p` in a `width`×`height` view, with its clip w (the
 *  distance in front of the eye), or null when the point is not in front of the eye. */
export function projectToScreen(viewProj, p, width, height) {
  const [x, y, , w] = mat4.transform4(viewProj, p);
  if (!(w > 1e-9)) return null;
  return [((x / w) * 0.5 + 0.5) * width, (0.5 - (y / w) * 0.5) * height, w];
}

/** The ray through CSS pixel (`px`, `py`): `{origin, dir}` with `dir` a unit vector, from the inverse
 *  view-projection. The origin is on the near plane. */
export function unprojectRay(invViewProj, px, py, width, height) {
  const nx = (px / width) * 2 - 1;
  const ny = 1 - (py / height) * 2;
  const near = mat4.transform4(invViewProj, [nx, ny, -1]);
  const far = mat4.transform4(invViewProj, [nx, ny, 1]);
  const a = [near[0] / near[3], near[1] / near[3], near[2] / near[3]];
  const b = [far[0] / far[3], far[1] / far[3], far[2] / far[3]];
  return { origin: a, dir: vec3.normalize(vec3.sub(b, a)) };
}

/** The ellipse of `sigmas` standard deviations of a 2×2 covariance `[[sxx, sxy], [sxy, syy]]`:
 *  semi-axes `a ≥ b` (same unit as a standard deviation) and `angle`, the major axis' direction in
 *  radians from +x towards +y. Null when the input is not a finite symmetric covariance. */
export function ellipseFromCovariance(cov, sigmas = 2) {
  const sxx = cov?.[0]?.[0], sxy = cov?.[0]?.[1], syy = cov?.[1]?.[1];
  if (![sxx, sxy, syy].every(Number.isFinite) || sxx < 0 || syy < 0) return null;
  const mean = (sxx + syy) / 2;
  const r = Math.hypot((sxx - syy) / 2, sxy);
  const l1 = mean + r, l2 = Math.max(mean - r, 0);
  return { a: sigmas * Math.sqrt(l1), b: sigmas * Math.sqrt(l2), angle: 0.5 * Math.atan2(2 * sxy, sxx - syy) };
}

/** `n` points of an ellipse around `centre` (xy plane at the centre's z). */
export function ellipsePoints(centre, ellipse, n = 48) {
  const { a, b, angle } = ellipse;
  const c = Math.cos(angle), s = Math.sin(angle);
  const out = [];
  for (let i = 0; i < n; i++) {
    const t = (i / n) * 2 * Math.PI;
    const u = a * Math.cos(t), v = b * Math.sin(t);
    out.push([centre[0] + u * c - v * s, centre[1] + u * s + v * c, centre[2]]);
  }
  return out;
}

/** The longest "nice" length (1, 2 or 5 × 10ⁿ) not above `maxLength`; 0 for a non-positive input. */
export function niceLength(maxLength) {
  if (!(maxLength > 0) || !Number.isFinite(maxLength)) return 0;
  const base = 10 ** Math.floor(Math.log10(maxLength));
  for (const m of [5, 2, 1]) {
    // A small tolerance so 0.3 / 0.1 = 2.9999… still counts as 3 ≥ 2 in floating point.
    if (m * base <= maxLength * (1 + 1e-12)) return m * base;
  }
  return base;
}

/** A length in metres as short text: `250 m`, `2 km`, `50 cm`, `3.5 mm`. */
export function formatLength(m) {
  const a = Math.abs(m);
  const trim = (v) => String(Number(v.toPrecision(3)));
  if (a >= 1000) return `${trim(m / 1000)} km`;
  if (a >= 1) return `${trim(m)} m`;
  if (a >= 0.01) return `${trim(m * 100)} cm`;
  return `${trim(m * 1000)} mm`;
}

/** Metres covered by one CSS pixel at view depth `depth`, for a vertical field of view `fovy`
 *  (radians) spread over `heightPx` CSS pixels. */
export function metresPerPixel(depth, fovy, heightPx) {
  return (2 * depth * Math.tan(fovy / 2)) / heightPx;
}

/** Rᵀ · v for a row-major 3×3 `R` (rows as arrays). */
export function transposeTimes(R, v) {
  return [
    R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2],
    R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2],
    R[0][2] * v[0] + R[1][2] * v[1] + R[2][2] * v[2],
  ];
}

/** A camera's centre in the site frame, C = −Rᵀt, for `x_cam = R · X_site + t`. */
export function cameraCentre(extrinsics) {
  return vec3.scale(transposeTimes(extrinsics.rotation, extrinsics.translation), -1);
}

/** Normalised undistorted image coordinates of pixel (`u`, `v`): the inverse of OpenCV's
 *  `[k1, k2, p1, p2, k3]` model by fixed-point iteration (the usual way; it converges for the
 *  moderate distortion of CCTV lenses, and stops after a few rounds otherwise). */
export function undistortPixel(intrinsics, u, v) {
  const { fx, fy, cx, cy } = intrinsics;
  const [k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0] = intrinsics.distortion ?? [];
  const xd = (u - cx) / fx, yd = (v - cy) / fy;
  let x = xd, y = yd;
  if (k1 === 0 && k2 === 0 && p1 === 0 && p2 === 0 && k3 === 0) return [x, y];
  for (let i = 0; i < 20; i++) {
    const r2 = x * x + y * y;
    const radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    if (!(radial > 0.05)) break; // past the lens' fold: keep the last sensible estimate
    const dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    const dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    const nx = (xd - dx) / radial, ny = (yd - dy) / radial;
    const moved = Math.abs(nx - x) + Math.abs(ny - y);
    x = nx;
    y = ny;
    if (moved < 1e-12) break;
  }
  return [x, y];
}

/** The site-frame point at depth `depth` (along the optical axis) seen at pixel (`u`, `v`). */
export function pixelToSite(camera, u, v, depth) {
  const [x, y] = undistortPixel(camera.intrinsics, u, v);
  const t = camera.extrinsics.translation;
  return transposeTimes(camera.extrinsics.rotation, [x * depth - t[0], y * depth - t[1], depth - t[2]]);
}

/** The unit site-frame direction of the ray through pixel (`u`, `v`). */
export function pixelRayDirection(camera, u, v) {
  const [x, y] = undistortPixel(camera.intrinsics, u, v);
  return vec3.normalize(transposeTimes(camera.extrinsics.rotation, [x, y, 1]));
}

/** Distance in CSS pixels from point `p` to the segment `a`–`b` (all 2D). */
export function distanceToSegment2d(p, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1];
  const len2 = dx * dx + dy * dy;
  const t = len2 > 0 ? Math.min(1, Math.max(0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2)) : 0;
  return Math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
}

/** The parameter range [t0, t1] (t0 ≥ 0) where the ray `origin + t·dir` is inside the box, or null. */
export function rayBoxRange(origin, dir, min, max) {
  let t0 = 0, t1 = Infinity;
  for (let i = 0; i < 3; i++) {
    if (Math.abs(dir[i]) < 1e-12) {
      if (origin[i] < min[i] || origin[i] > max[i]) return null;
      continue;
    }
    let a = (min[i] - origin[i]) / dir[i], b = (max[i] - origin[i]) / dir[i];
    if (a > b) [a, b] = [b, a];
    t0 = Math.max(t0, a);
    t1 = Math.min(t1, b);
    if (t0 > t1) return null;
  }
  return [t0, t1];
}
