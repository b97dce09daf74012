//! Overlays drawn over the map: coloured line segments and translucent triangles (frustums, FOV
//! footprints, trails, uncertainty ellipses, measurements).
//!
//! Each owner (cameras, live objects, the measure tool…) keeps its own `OverlayLayer` and rebuilds
//! it with a `GeometryBuilder` when its data changes, which is rare next to redraws. Overlays are
//! drawn without the depth test, after the points: they are annotations that must stay visible over
//! a dense cloud (an ellipse on the ground would otherwise fight with the ground points).

import { createMesh, createProgram, deleteMesh } from './gl.js';

const FLOATS_PER_VERTEX = 7; // x, y, z, r, g, b, a

const VERTEX = `#version 300 es
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec4 a_color;
uniform mat4 u_viewProj;
out vec4 v_color;
void main() {
  gl_Position = u_viewProj * vec4(a_position, 1.0);
  v_color = a_color;
}`;

const FRAGMENT = `#version 300 es
precision mediump float;
in vec4 v_color;
out vec4 o_color;
void main() { o_color = v_color; }`;

/** Collects segments and triangles as flat vertex arrays. Colours are `[r, g, b, a]` in 0..1. */
export class GeometryBuilder {
  constructor() {
    this.lines = [];
    this.triangles = [];
  }

  static push(out, p, c) {
    out.push(p[0], p[1], p[2], c[0], c[1], c[2], c[3] ?? 1);
  }

  line(a, b, color, colorB = color) {
    GeometryBuilder.push(this.lines, a, color);
    GeometryBuilder.push(this.lines, b, colorB);
    return this;
  }

  /** A polyline through `points`; `closed` joins the last to the first; `dashed` draws every other
   *  segment (used to flag predicted objects). */
  polyline(points, color, { closed = false, dashed = false } = {}) {
    const n = points.length;
    const segments = closed ? n : n - 1;
    for (let i = 0; i < segments; i++) {
      if (dashed && i % 2 === 1) continue;
      this.line(points[i], points[(i + 1) % n], color);
    }
    return this;
  }

  triangle(a, b, c, color) {
    for (const p of [a, b, c]) GeometryBuilder.push(this.triangles, p, color);
    return this;
  }

  build() {
    return { lines: new Float32Array(this.lines), triangles: new Float32Array(this.triangles) };
  }
}

export class OverlayLayer {
  constructor(gl) {
    this.geometry = { lines: new Float32Array(0), triangles: new Float32Array(0) };
    this.restore(gl);
  }

  restore(gl) {
    this.gl = gl;
    this.program = createProgram(gl, VERTEX, FRAGMENT, 'overlay');
    this.parts = {};
    if (this.program) this.upload();
  }

  /** Replaces everything drawn by this layer (the output of `GeometryBuilder.build()`). */
  set(geometry) {
    this.geometry = geometry;
    this.upload();
  }

  clear() {
    this.set(new GeometryBuilder().build());
  }

  release() {
    for (const part of Object.values(this.parts)) deleteMesh(this.gl, part);
    this.parts = {};
  }

  upload() {
    const gl = this.gl;
    this.release();
    if (!this.program || gl.isContextLost()) return;
    for (const [name, data] of Object.entries(this.geometry)) {
      if (data.length === 0) continue;
      const mesh = createMesh(gl, data, FLOATS_PER_VERTEX * 4, [
        { location: 0, size: 3, type: gl.FLOAT, offset: 0 },
        { location: 1, size: 4, type: gl.FLOAT, offset: 12 },
      ]);
      this.parts[name] = { ...mesh, count: data.length / FLOATS_PER_VERTEX };
    }
  }

  draw(frame) {
    if (!this.program || (!this.parts.lines && !this.parts.triangles)) return;
    const gl = this.gl;
    gl.useProgram(this.program.program);
    gl.uniformMatrix4fv(this.program.uniforms.u_viewProj, false, frame.viewProj32);
    for (const [name, mode] of [['triangles', gl.TRIANGLES], ['lines', gl.LINES]]) {
      const part = this.parts[name];
      if (!part) continue;
      gl.bindVertexArray(part.vao);
      gl.drawArrays(mode, 0, part.count);
    }
    gl.bindVertexArray(null);
  }

  dispose() {
    this.release();
    if (this.program) this.gl.deleteProgram(this.program.program);
    this.program = null;
  }
}
