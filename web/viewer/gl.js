//! The little WebGL2 plumbing every layer needs: compile a program, look up its uniforms, bind
//! interleaved attributes to a vertex array. A compile or link failure is a bug in our shaders, so it
//! throws with the driver's log; while the context is lost nothing is compiled and `null` comes back
//! (the layer is rebuilt on `webglcontextrestored`).

/** Compiles and links `vertex` + `fragment`; returns `{program, uniforms}` (uniform locations by
 *  name) or null when the context is lost. */
export function createProgram(gl, vertex, fragment, label) {
  if (gl.isContextLost()) return null;
  const compile = (type, source) => {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS) && !gl.isContextLost()) {
      const log = gl.getShaderInfoLog(shader);
      gl.deleteShader(shader);
      throw new Error(`${label}: shader does not compile: ${log}`);
    }
    return shader;
  };
  const vs = compile(gl.VERTEX_SHADER, vertex);
  const fs = compile(gl.FRAGMENT_SHADER, fragment);
  const program = gl.createProgram();
  gl.attachShader(program, vs);
  gl.attachShader(program, fs);
  gl.linkProgram(program);
  gl.deleteShader(vs);
  gl.deleteShader(fs);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS) && !gl.isContextLost()) {
    throw new Error(`${label}: program does not link: ${gl.getProgramInfoLog(program)}`);
  }
  const uniforms = {};
  const count = gl.getProgramParameter(program, gl.ACTIVE_UNIFORMS) ?? 0;
  for (let i = 0; i < count; i++) {
    const info = gl.getActiveUniform(program, i);
    const name = info.name.replace(/\[0\]$/, '');
    uniforms[name] = gl.getUniformLocation(program, info.name);
  }
  return { program, uniforms };
}

/** A vertex array over `buffer` with interleaved `attributes`:
 *  `[{location, size, type, normalized, offset, integer}]`, all sharing `stride` bytes. */
export function createVertexArray(gl, buffer, stride, attributes) {
  const vao = gl.createVertexArray();
  gl.bindVertexArray(vao);
  gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
  for (const a of attributes) {
    gl.enableVertexAttribArray(a.location);
    if (a.integer) gl.vertexAttribIPointer(a.location, a.size, a.type, stride, a.offset);
    else gl.vertexAttribPointer(a.location, a.size, a.type, a.normalized ?? false, stride, a.offset);
  }
  gl.bindVertexArray(null);
  gl.bindBuffer(gl.ARRAY_BUFFER, null);
  return vao;
}

/** A vertex buffer holding `data` with its vertex array (see `createVertexArray`): what every layer
 *  uploads and draws. Free it with `deleteMesh`. */
export function createMesh(gl, data, stride, attributes) {
  const buffer = createBuffer(gl, data);
  return { buffer, vao: createVertexArray(gl, buffer, stride, attributes) };
}

/** Frees a mesh from `createMesh` (or nothing for null); returns null to clear the holder. */
export function deleteMesh(gl, mesh) {
  if (mesh) {
    gl.deleteBuffer(mesh.buffer);
    gl.deleteVertexArray(mesh.vao);
  }
  return null;
}

/** The life cycle the single-mesh layers share: a program, one mesh rebuilt from the layer's
 *  CPU-side data whenever it changes, and a rebuild of both after a context restore. A subclass
 *  implements `vertexData()` → `{data, stride, attributes}` or null (nothing to draw), and calls
 *  `this.restore(gl)` at the end of its constructor once its own fields exist. */
export class MeshLayer {
  constructor(vertex, fragment, label) {
    this.shaders = { vertex, fragment, label };
    this.mesh = null;
  }

  /** (Re)creates the GL objects, after construction or a context restore. */
  restore(gl) {
    this.gl = gl;
    this.program = createProgram(gl, this.shaders.vertex, this.shaders.fragment, this.shaders.label);
    this.mesh = null;
    if (this.program) this.upload();
  }

  upload() {
    this.release();
    if (!this.program || this.gl.isContextLost()) return;
    const v = this.vertexData();
    if (v) this.mesh = createMesh(this.gl, v.data, v.stride, v.attributes);
  }

  release() {
    this.mesh = deleteMesh(this.gl, this.mesh);
  }

  dispose() {
    this.release();
    if (this.program) this.gl.deleteProgram(this.program.program);
    this.program = null;
  }
}

/** A new ARRAY_BUFFER holding `data` (a typed array or ArrayBuffer). */
export function createBuffer(gl, data, usage = gl.STATIC_DRAW) {
  const buffer = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buffer);
  gl.bufferData(gl.ARRAY_BUFFER, data, usage);
  gl.bindBuffer(gl.ARRAY_BUFFER, null);
  return buffer;
}

/** A CSS colour (`#rgb`, `#rrggbb`) or `[r, g, b]` / `[r, g, b, a]` in 0..1, as `[r, g, b, a]` in 0..1;
 *  `fallback` for anything else. */
export function parseColor(color, fallback = [1, 1, 1, 1]) {
  if (Array.isArray(color) && color.length >= 3 && color.every(Number.isFinite)) {
    return [color[0], color[1], color[2], color[3] ?? 1];
  }
  if (typeof color === 'string') {
    const m = /^#([0-9a-f]{3}|[0-9a-f]{6})$/i.exec(color.trim());
    if (m) {
      const h = m[1].length === 3 ? [...m[1]].map((c) => c + c).join('') : m[1];
      return [0, 2, 4].map((i) => parseInt(h.slice(i, i + 2), 16) / 255).concat(1);
    }
  }
  return fallback;
}

/** `[r, g, b, a]` in 0..1 as a CSS `rgb()` string, for HUD text in the same colour as its marker. */
export function cssColor(rgba) {
  return `rgb(${Math.round(rgba[0] * 255)} ${Math.round(rgba[1] * 255)} ${Math.round(rgba[2] * 255)})`;
}
