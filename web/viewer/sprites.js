//! Screen-sized symbols at 3D positions (live objects, user markers, measurement ends), drawn as
//! GL points shaped in the fragment shader: they keep their size in pixels at any zoom, which is
//! what a marker on a site map should do, and a few hundred of them cost one draw call.
//!
//! Shapes: `disc` (filled), `ring` (hollow, for predicted/degraded objects), `diamond` (user
//! markers). Every shape gets a dark rim so it reads on bright and dark points alike.

import { MeshLayer } from './gl.js';

export const SHAPES = { disc: 0, ring: 1, diamond: 2 };
const FLOATS_PER_SPRITE = 9; // x, y, z, r, g, b, a, size (CSS px), shape

const VERTEX = `#version 300 es
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec4 a_color;
layout(location = 2) in float a_size;
layout(location = 3) in float a_shape;
uniform mat4 u_viewProj;
uniform float u_dpr;
uniform float u_maxSize;
out vec4 v_color;
flat out int v_shape;
void main() {
  gl_Position = u_viewProj * vec4(a_position, 1.0);
  gl_PointSize = min(a_size * u_dpr, u_maxSize);
  v_color = a_color;
  v_shape = int(a_shape + 0.5);
}`;

const FRAGMENT = `#version 300 es
precision mediump float;
in vec4 v_color;
flat in int v_shape;
out vec4 o_color;
void main() {
  vec2 c = gl_PointCoord - 0.5;
  // d: 0 at the centre, 1 on the outline of the shape.
  float d = v_shape == 2 ? (abs(c.x) + abs(c.y)) * 2.0 : length(c) * 2.0;
  if (d > 1.0) discard;
  if (v_shape == 1 && d < 0.55) discard;
  float rim = v_shape == 1 ? (d > 0.85 || d < 0.7 ? 1.0 : 0.0) : (d > 0.78 ? 1.0 : 0.0);
  o_color = mix(v_color, vec4(0.08, 0.09, 0.1, 1.0), rim * 0.85);
}`;

export class SpriteLayer extends MeshLayer {
  constructor(gl) {
    super(VERTEX, FRAGMENT, 'sprites');
    this.data = new Float32Array(0);
    this.restore(gl);
  }

  /** Replaces the sprites: `[{position, color: [r, g, b, a], size, shape}]`. */
  set(sprites) {
    const data = new Float32Array(sprites.length * FLOATS_PER_SPRITE);
    sprites.forEach((s, i) => {
      data.set([...s.position, ...s.color, s.size, SHAPES[s.shape] ?? 0], i * FLOATS_PER_SPRITE);
    });
    this.data = data;
    this.upload();
  }

  vertexData() {
    const gl = this.gl;
    if (this.data.length === 0) return null;
    return {
      data: this.data,
      stride: FLOATS_PER_SPRITE * 4,
      attributes: [
        { location: 0, size: 3, type: gl.FLOAT, offset: 0 },
        { location: 1, size: 4, type: gl.FLOAT, offset: 12 },
        { location: 2, size: 1, type: gl.FLOAT, offset: 28 },
        { location: 3, size: 1, type: gl.FLOAT, offset: 32 },
      ],
    };
  }

  draw(frame) {
    if (!this.mesh || !this.program) return;
    const gl = this.gl;
    const { program, uniforms: u } = this.program;
    gl.useProgram(program);
    gl.uniformMatrix4fv(u.u_viewProj, false, frame.viewProj32);
    gl.uniform1f(u.u_dpr, frame.dpr);
    gl.uniform1f(u.u_maxSize, frame.maxPointSize);
    gl.bindVertexArray(this.mesh.vao);
    gl.drawArrays(gl.POINTS, 0, this.data.length / FLOATS_PER_SPRITE);
    gl.bindVertexArray(null);
  }
}
