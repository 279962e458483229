// WebGL2 helpers of the viewer (hand-written, no library): column-major 4×4
// matrices, shader programs with readable compile errors, vertex positions kept in
// float textures (one texel per vertex, fetched by index in the vertex shader, so a
// frame uploads n·12 bytes whatever the number of corners), per-vertex normals, and
// an orbit/pan/zoom camera around a target.
"use strict";

const GL = {
  // ------------------------------------------------------------ matrices
  perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
    return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1,
      0, 0, 2 * far * near * nf, 0]);
  },

  lookAt(eye, target, up) {
    const z = GL.normalize(GL.sub(eye, target));
    const x = GL.normalize(GL.cross(up, z));
    const y = GL.cross(z, x);
    return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
      -GL.dot(x, eye), -GL.dot(y, eye), -GL.dot(z, eye), 1]);
  },

  mul(a, b) { // a·b
    const o = new Float32Array(16);
    for (let c = 0; c < 4; c++) {
      for (let r = 0; r < 4; r++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = s;
      }
    }
    return o;
  },

  // the upper 3×3 of a rigid view matrix (its own inverse-transpose)
  mat3(m) { return new Float32Array([m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]]); },

  sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; },
  add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; },
  scale(a, s) { return [a[0] * s, a[1] * s, a[2] * s]; },
  dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; },
  cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; },
  normalize(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; },

  // ------------------------------------------------------------ programs
  // attribs: name → location, bound before linking so every VAO uses fixed slots
  program(gl, vsrc, fsrc, attribs) {
    const compile = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, compile(gl.VERTEX_SHADER, vsrc));
    gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fsrc));
    for (const [name, loc] of Object.entries(attribs || {})) gl.bindAttribLocation(p, loc, name);
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(p));
    const u = {};
    const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
    for (let i = 0; i < n; i++) {
      const name = gl.getActiveUniform(p, i).name;
      u[name] = gl.getUniformLocation(p, name);
    }
    return { p, u };
  },

  // ------------------------------------------------------------ vertex textures
  TEX_W: 4096, // × up to 4096 rows (WebGL2 guarantees 2048; GPUs and SwiftShader give 8192+)

  // an RGB32F texture holding n points, one texel each, row-major TEX_W wide
  pointTexture(gl, n) {
    const t = gl.createTexture();
    const h = Math.max(1, Math.ceil(n / GL.TEX_W));
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGB32F, GL.TEX_W, h);
    for (const k of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_2D, k, gl.NEAREST);
    return { tex: t, n };
  },

  // upload n points (Float32Array of 3n) without padding: full rows, then the rest
  uploadPoints(gl, pt, data) {
    const W = GL.TEX_W, full = Math.floor(pt.n / W), rest = pt.n - full * W;
    gl.bindTexture(gl.TEXTURE_2D, pt.tex);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    if (full > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, W, full, gl.RGB, gl.FLOAT, data, 0);
    if (rest > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, full, rest, 1, gl.RGB, gl.FLOAT, data, full * W * 3);
  },

  // area-weighted vertex normals of positions p (3n) and faces f (3m) into out (3n)
  vertexNormals(p, f, out) {
    out.fill(0);
    for (let i = 0; i < f.length; i += 3) {
      const a = 3 * f[i], b = 3 * f[i + 1], c = 3 * f[i + 2];
      const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
      const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      out[a] += nx; out[a + 1] += ny; out[a + 2] += nz;
      out[b] += nx; out[b + 1] += ny; out[b + 2] += nz;
      out[c] += nx; out[c + 1] += ny; out[c + 2] += nz;
    }
    for (let i = 0; i < out.length; i += 3) {
      const l = Math.hypot(out[i], out[i + 1], out[i + 2]) || 1;
      out[i] /= l; out[i + 1] /= l; out[i + 2] /= l;
    }
    return out;
  },

  // unique undirected edges of faces (3m) as a Uint32Array of vertex pairs
  edges(f) {
    const seen = new Set(), out = [];
    for (let i = 0; i < f.length; i += 3) {
      for (let k = 0; k < 3; k++) {
        let a = f[i + k], b = f[i + (k + 1) % 3];
        if (a > b) [a, b] = [b, a];
        const key = a * 4294967296 + b;
        if (!seen.has(key)) { seen.add(key); out.push(a, b); }
      }
    }
    return new Uint32Array(out);
  },
};

// Orbit camera: yaw and pitch about the world's up axis around `target`, at
// `dist`; drag orbits, shift/right/middle-drag pans, the wheel zooms, double-click
// resets. `changed` is called after every move.
class OrbitCamera {
  constructor(canvas, up, changed) {
    this.canvas = canvas;
    const k = { x: 0, y: 1, z: 2 }[up] ?? 1;
    this.up = [0, 0, 0]; this.up[k] = 1;
    // the horizontal axes: at yaw 0 the eye is on +forward (+z for y up: the front
    // view of the pictures, x to the right)
    this.forward = [0, 0, 0]; this.forward[(k + 1) % 3] = 1;
    this.right = GL.cross(this.up, this.forward);
    this.changed = changed;
    this.home = null;
    this.attach();
  }

  frame(center, radius) {
    this.home = { center: center.slice(), radius };
    this.reset();
  }

  reset() {
    this.target = this.home.center.slice();
    this.dist = this.home.radius / Math.sin((this.fovy = 0.6) / 2) * 0.9;
    this.yaw = 0.5;
    this.pitch = 0.18;
    this.pan = [0, 0, 0];
    this.changed();
  }

  eye(follow) {
    const t = GL.add(GL.add(this.target, this.pan), follow || [0, 0, 0]);
    const cp = Math.cos(this.pitch);
    const dir = GL.add(GL.add(GL.scale(this.forward, cp * Math.cos(this.yaw)),
      GL.scale(this.right, cp * Math.sin(this.yaw))), GL.scale(this.up, Math.sin(this.pitch)));
    return { eye: GL.add(t, GL.scale(dir, this.dist)), target: t };
  }

  matrices(aspect, follow) {
    const { eye, target } = this.eye(follow);
    const view = GL.lookAt(eye, target, this.up);
    const r = this.home.radius;
    const proj = GL.perspective(this.fovy, aspect, Math.max(this.dist - 4 * r, this.dist * 0.01, 1e-4),
      this.dist + 4 * r);
    return { view, proj, mvp: GL.mul(proj, view), eye };
  }

  attach() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener("contextmenu", (e) => e.preventDefault());
    c.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button !== 0 };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener("pointermove", (e) => {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.pan) {
        // move the target in the view plane by the dragged amount at the target's depth
        const s = 2 * this.dist * Math.tan(this.fovy / 2) / c.clientHeight;
        const { eye, target } = this.eye();
        const z = GL.normalize(GL.sub(eye, target));
        const x = GL.normalize(GL.cross(this.up, z)), y = GL.cross(z, x);
        this.pan = GL.add(this.pan, GL.add(GL.scale(x, -dx * s), GL.scale(y, dy * s)));
      } else {
        this.yaw -= dx * 0.008;
        this.pitch = Math.max(-1.55, Math.min(1.55, this.pitch + dy * 0.008));
      }
      this.changed();
    });
    const end = () => { drag = null; };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
    c.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.dist *= Math.exp(Math.max(-300, Math.min(300, e.deltaY)) * 0.0015);
      this.changed();
    }, { passive: false });
    c.addEventListener("dblclick", () => this.reset());
  }
}
