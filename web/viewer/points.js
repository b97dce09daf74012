//! The map as a point layer: one level of detail at a time, uploaded as the server sends it.
//!
//! The server's 16-byte records (f32 x, y, z, u8 r, g, b, u8 source) go into a WebGL buffer
//! untouched and are read by interleaved attributes, so a 3 M-point level costs one `bufferData` and
//! no JavaScript loop. Levels are complete decimations on their own, so a finer level *replaces* the
//! coarser one instead of adding to it. The bytes are kept on the CPU side too: picking, the height
//! grid and a context restore all read them.
//!
//! Colour modes are a uniform, so switching costs one redraw: `rgb` (the records' colour), `height`
//! (a ramp over the map's z range), `source` (one colour per source cloud, UAV in greens, TLS in
//! magentas/oranges, so the two kinds are told apart at a glance).

import { MeshLayer, parseColor } from './gl.js';

export const RECORD_BYTES = 16;
/** Floats per record in a Float32Array over the records: x, y, z and the packed colour/source. */
export const FLOATS_PER_RECORD = RECORD_BYTES / 4;
const MAX_SOURCE_COLORS = 16;
const COLOR_MODES = { rgb: 0, height: 1, source: 2 };
export const COLOR_MODE_NAMES = Object.keys(COLOR_MODES);
const SOURCE_PALETTES = {
  uav: ['#43a047', '#9ccc65', '#26a69a', '#c0ca33'],
  tls: ['#e040fb', '#ff7043', '#f06292', '#ffb300'],
  other: ['#42a5f5', '#b0bec5', '#7e57c2', '#8d6e63'],
};

const VERTEX = `#version 300 es
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_color;
layout(location = 2) in float a_source;
uniform mat4 u_viewProj;
uniform float u_pointSize;
uniform int u_mode;
uniform vec2 u_zRange;
uniform vec3 u_sourceColors[${MAX_SOURCE_COLORS}];
out vec3 v_color;

// A perceptually even-ish ramp: deep blue, cyan, green, yellow, red.
vec3 ramp(float t) {
  t = clamp(t, 0.0, 1.0);
  vec3 c0 = vec3(0.19, 0.23, 0.72), c1 = vec3(0.10, 0.66, 0.85), c2 = vec3(0.36, 0.78, 0.33);
  vec3 c3 = vec3(0.98, 0.85, 0.22), c4 = vec3(0.86, 0.20, 0.15);
  float s = t * 4.0;
  if (s < 1.0) return mix(c0, c1, s);
  if (s < 2.0) return mix(c1, c2, s - 1.0);
  if (s < 3.0) return mix(c2, c3, s - 2.0);
  return mix(c3, c4, s - 3.0);
}

void main() {
  gl_Position = u_viewProj * vec4(a_position, 1.0);
  gl_PointSize = u_pointSize;
  if (u_mode == 1) v_color = ramp((a_position.z - u_zRange.x) / max(u_zRange.y - u_zRange.x, 1e-3));
  else if (u_mode == 2) v_color = u_sourceColors[int(a_source) % ${MAX_SOURCE_COLORS}];
  else v_color = a_color;
}`;

const FRAGMENT = `#version 300 es
precision mediump float;
in vec3 v_color;
uniform bool u_round;
out vec4 o_color;
void main() {
  if (u_round) {
    vec2 c = gl_PointCoord - 0.5;
    if (dot(c, c) > 0.25) discard;
  }
  o_color = vec4(v_color, 1.0);
}`;

/** The bounding box `{min, max}` of `count` records viewed as a Float32Array (zeros for none). */
export function recordBounds(positions, count) {
  // Plain locals in the hot loop: this runs over millions of points.
  let x0 = Infinity, y0 = Infinity, z0 = Infinity, x1 = -Infinity, y1 = -Infinity, z1 = -Infinity;
  for (let o = 0, end = count * FLOATS_PER_RECORD; o < end; o += FLOATS_PER_RECORD) {
    const x = positions[o], y = positions[o + 1], z = positions[o + 2];
    if (x < x0) x0 = x;
    if (x > x1) x1 = x;
    if (y < y0) y0 = y;
    if (y > y1) y1 = y;
    if (z < z0) z0 = z;
    if (z > z1) z1 = z;
  }
  return count === 0 ? { min: [0, 0, 0], max: [0, 0, 0] } : { min: [x0, y0, z0], max: [x1, y1, z1] };
}

/** The CSS colour of source `index` of kind `kind`: the kind's palette, cycling through its shades
 *  by the index among sources of the same kind. */
function sourceColors(sources) {
  const seen = { uav: 0, tls: 0, other: 0 };
  const out = new Float32Array(MAX_SOURCE_COLORS * 3);
  for (let i = 0; i < MAX_SOURCE_COLORS; i++) {
    const s = sources.find((x) => x?.index === i) ?? sources[i];
    const kind = s && (s.kind === 'uav' || s.kind === 'tls') ? s.kind : 'other';
    const palette = SOURCE_PALETTES[kind];
    out.set(parseColor(palette[seen[kind]++ % palette.length]).slice(0, 3), i * 3);
  }
  return out;
}

export class PointLayer extends MeshLayer {
  constructor(gl) {
    super(VERTEX, FRAGMENT, 'points');
    this.mode = 'rgb';
    this.pointSize = 2;
    this.zRange = [0, 1];
    this.sourcePalette = sourceColors([]);
    this.level = null; // {level, count, bytes: ArrayBuffer, positions: Float32Array (stride 4)}
    this.restore(gl);
  }

  /** Describes the map the levels belong to: its z range and source list (the index's `sources`). */
  setMap(index) {
    this.zRange = [index.min[2], index.max[2]];
    this.sourcePalette = sourceColors(Array.isArray(index.sources) ? index.sources : []);
  }

  /** Replaces the drawn level by `bytes` (records of level number `level`). Throws on a byte count
   *  that is not a whole number of records. */
  setLevel(level, bytes) {
    if (!(bytes instanceof ArrayBuffer)) throw new Error(`map level ${level}: expected an ArrayBuffer`);
    if (bytes.byteLength % RECORD_BYTES !== 0) {
      throw new Error(`map level ${level}: ${bytes.byteLength} bytes is not a whole number of ${RECORD_BYTES}-byte records`);
    }
    this.level = { level, count: bytes.byteLength / RECORD_BYTES, bytes, positions: new Float32Array(bytes) };
    this.upload();
  }

  clear() {
    this.level = null;
    this.release();
  }

  vertexData() {
    const gl = this.gl;
    if (!this.level) return null;
    return {
      data: this.level.bytes,
      stride: RECORD_BYTES,
      attributes: [
        { location: 0, size: 3, type: gl.FLOAT, offset: 0 },
        { location: 1, size: 3, type: gl.UNSIGNED_BYTE, normalized: true, offset: 12 },
        { location: 2, size: 1, type: gl.UNSIGNED_BYTE, normalized: false, offset: 15 },
      ],
    };
  }

  /** One of `COLOR_MODE_NAMES` (checked by the caller, which owns the error message). */
  setColorMode(mode) {
    this.mode = mode;
  }

  draw(frame) {
    if (!this.level || !this.mesh || !this.program) return;
    const gl = this.gl;
    const { program, uniforms: u } = this.program;
    gl.useProgram(program);
    gl.uniformMatrix4fv(u.u_viewProj, false, frame.viewProj32);
    const size = Math.min(this.pointSize * frame.dpr, frame.maxPointSize);
    gl.uniform1f(u.u_pointSize, size);
    gl.uniform1i(u.u_round, size >= 3);
    gl.uniform1i(u.u_mode, COLOR_MODES[this.mode]);
    gl.uniform2f(u.u_zRange, this.zRange[0], this.zRange[1]);
    gl.uniform3fv(u.u_sourceColors, this.sourcePalette);
    gl.bindVertexArray(this.mesh.vao);
    gl.drawArrays(gl.POINTS, 0, this.level.count);
    gl.bindVertexArray(null);
  }

  dispose() {
    super.dispose();
    this.level = null;
  }
}
