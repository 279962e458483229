// Animation viewer (WebGL2): the server deforms, the page draws. The layers'
// topology comes once as binary arrays; each frame is a binary record (joints,
// then each moving layer's vertices, float32) fetched in chunks ahead of the
// playhead. Playback follows the clock at the clip's rate × speed: when frames
// arrive slower than that, frames are skipped (step > 1), never slowed down.
"use strict";

const state = {
  ready: false, scene: null, clip: null, frame: 0, shown: -1, playing: true, time: 0, speed: 1,
  step: 1, drawnFrames: 0, firstMeshAt: null, displayFps: 0, serverFps: 0, errors: [], colorings: {},
};
window.LA_STATE = state;

const cache = new Map(); // frame → { joints: Float32Array, layers: { name: Float32Array } }
const inflight = new Map(); // first frame → { frames: Set, ctrl }
let gl, canvas, cam, progs, layers = {}, skel = null, dirty = true, capacity = 64;

const $ = (id) => document.getElementById(id);
const on = (id) => { const b = $(id); return b && b.checked && b.offsetParent !== null; };
const fmtFps = (x) => String(Math.round(x));

// ------------------------------------------------------------------ shaders

const SURFACE_VS = `#version 300 es
in uint a_src; in vec2 a_uv; in vec3 a_color;
uniform highp sampler2D u_pos; uniform highp sampler2D u_nrm;
uniform mat4 u_mvp; uniform mat4 u_view; uniform mat3 u_nmat; uniform int u_w;
out vec3 v_n; out vec2 v_uv; out vec3 v_color; out vec3 v_vp;
void main() {
  ivec2 t = ivec2(int(a_src) % u_w, int(a_src) / u_w);
  vec3 p = texelFetch(u_pos, t, 0).xyz;
  v_n = u_nmat * texelFetch(u_nrm, t, 0).xyz;
  v_vp = (u_view * vec4(p, 1.0)).xyz;
  v_uv = a_uv; v_color = a_color;
  gl_Position = u_mvp * vec4(p, 1.0);
}`;

const SURFACE_FS = `#version 300 es
precision highp float;
in vec3 v_n; in vec2 v_uv; in vec3 v_color; in vec3 v_vp;
uniform sampler2D u_tex; uniform int u_mode; uniform int u_flat; uniform vec3 u_base; uniform float u_alpha;
out vec4 o;
void main() {
  // headlight from above the eye; two-sided (scans have flipped faces)
  vec3 n = u_flat == 1 ? normalize(cross(dFdx(v_vp), dFdy(v_vp))) : normalize(v_n);
  vec3 l = normalize(vec3(0.35, 0.6, 1.0));
  float d = abs(dot(n, l));
  vec3 h = normalize(l + vec3(0.0, 0.0, 1.0));
  float s = pow(abs(dot(n, h)), 40.0) * 0.18;
  vec3 c = u_mode == 1 ? texture(u_tex, v_uv).rgb : (u_mode == 2 ? v_color : u_base);
  // diagnostic colours stay readable: less shading
  float k = u_mode == 2 ? 0.55 + 0.45 * d : 0.28 + 0.72 * d;
  o = vec4(c * k + (u_mode == 2 ? 0.0 : s), u_alpha);
}`;

const LINE_VS = `#version 300 es
in uint a_src; in vec3 a_pos;
uniform highp sampler2D u_pos; uniform mat4 u_mvp; uniform int u_w; uniform int u_direct; uniform float u_size;
void main() {
  vec3 p = a_pos;
  if (u_direct == 0) p = texelFetch(u_pos, ivec2(int(a_src) % u_w, int(a_src) / u_w), 0).xyz;
  gl_Position = u_mvp * vec4(p, 1.0);
  gl_PointSize = u_size;
}`;

const LINE_FS = `#version 300 es
precision highp float;
uniform vec4 u_color; uniform int u_round;
out vec4 o;
void main() {
  if (u_round == 1 && length(gl_PointCoord - 0.5) > 0.5) discard;
  o = u_color;
}`;

// ------------------------------------------------------------------ data

async function bin(path, Type) {
  const r = await fetch(LA.base + path);
  if (!r.ok) throw new Error(path + ": HTTP " + r.status);
  return new Type(await r.arrayBuffer());
}

function buffer(data, target) {
  const b = gl.createBuffer();
  gl.bindBuffer(target || gl.ARRAY_BUFFER, b);
  gl.bufferData(target || gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
  return b;
}

async function loadLayer(info) {
  const faces = await bin("api/layer/" + info.name + "/faces.bin", Uint32Array);
  const L = { info, faces, m: faces.length / 3, n: info.vertices, colors: {} };
  L.pos = GL.pointTexture(gl, L.n);
  L.nrm = GL.pointTexture(gl, L.n);
  L.normals = new Float32Array(3 * L.n);
  L.vao = gl.createVertexArray();
  gl.bindVertexArray(L.vao);
  L.src = buffer(faces);
  gl.enableVertexAttribArray(0);
  gl.vertexAttribIPointer(0, 1, gl.UNSIGNED_INT, 0, 0);
  gl.bindVertexArray(null);
  // plain shading needs no per-corner data: welded, indexed drawing shades each
  // vertex once instead of once per corner
  L.ivao = gl.createVertexArray();
  gl.bindVertexArray(L.ivao);
  buffer(Uint32Array.from({ length: L.n }, (_, i) => i));
  gl.enableVertexAttribArray(0);
  gl.vertexAttribIPointer(0, 1, gl.UNSIGNED_INT, 0, 0);
  gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buffer(faces, gl.ELEMENT_ARRAY_BUFFER));
  gl.bindVertexArray(null);
  if (!info.animated) setPositions(L, await bin("api/layer/" + info.name + "/rest.bin", Float32Array));
  if (info.name === "control") {
    L.edges = GL.edges(faces);
    L.evao = gl.createVertexArray();
    gl.bindVertexArray(L.evao);
    buffer(L.edges);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribIPointer(0, 1, gl.UNSIGNED_INT, 0, 0);
    gl.bindVertexArray(null);
  }
  if (info.textured) {
    const uv = await bin("api/layer/" + info.name + "/uv.bin", Float32Array);
    gl.bindVertexArray(L.vao);
    buffer(uv);
    gl.enableVertexAttribArray(1);
    gl.vertexAttribPointer(1, 2, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    L.texture = await loadTexture("api/texture.png");
  }
  layers[info.name] = L;
  return L;
}

function loadTexture(path) {
  return LA.loadImage(path).then((img) => {
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, true); // image rows top-down, v up
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, img);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.generateMipmap(gl.TEXTURE_2D);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR_MIPMAP_LINEAR);
    return t;
  });
}

// per-face RGB (uint8, 3 per face) → per-corner colour attribute
async function useColoring(L, kind) {
  if (!(kind in L.colors)) {
    const face = await bin("api/layer/" + L.info.name + "/colors/" + kind + ".bin", Uint8Array);
    const corner = new Uint8Array(9 * L.m);
    for (let i = 0; i < L.m; i++) {
      for (let k = 0; k < 3; k++) corner.set(face.subarray(3 * i, 3 * i + 3), 9 * i + 3 * k);
    }
    L.colors[kind] = corner;
  }
  if (L.colorKind === kind) return;
  gl.bindVertexArray(L.vao);
  if (!L.colorBuf) L.colorBuf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, L.colorBuf);
  gl.bufferData(gl.ARRAY_BUFFER, L.colors[kind], gl.STATIC_DRAW);
  gl.enableVertexAttribArray(2);
  gl.vertexAttribPointer(2, 3, gl.UNSIGNED_BYTE, true, 0, 0);
  gl.bindVertexArray(null);
  L.colorKind = kind;
  state.colorings[L.info.name] = kind;
}

function setPositions(L, p) {
  GL.uploadPoints(gl, L.pos, p);
  GL.uploadPoints(gl, L.nrm, GL.vertexNormals(p, L.faces, L.normals));
}

// ------------------------------------------------------------------ frames

function frameCount() { return state.clip.frames; }

// frames of the chunk starting at `from` by `step`, as views into one buffer
function unpack(buf, from, step, count) {
  const lay = state.clip.layout, F = lay.floats_per_frame;
  for (let k = 0; k < count; k++) {
    const base = k * F;
    const rec = { joints: buf.subarray(base, base + 3 * lay.joints), layers: {} };
    let o = base + 3 * lay.joints;
    for (const m of lay.moving) { rec.layers[m.name] = buf.subarray(o, o + 3 * m.vertices); o += 3 * m.vertices; }
    cache.set(from + k * step, rec);
  }
}

function request(from, count, step) {
  const frames = new Set();
  for (let k = 0; k < count && from + k * step < frameCount(); k++) frames.add(from + k * step);
  const ctrl = new AbortController();
  const entry = { frames, ctrl, t0: performance.now() };
  inflight.set(from, entry);
  fetch(LA.base + "api/frames?from=" + from + "&count=" + frames.size + "&step=" + step, { signal: ctrl.signal })
    .then((r) => {
      if (!r.ok) return r.text().then((t) => { throw new Error(t.trim()); });
      return r.arrayBuffer();
    })
    .then((ab) => {
      const n = ab.byteLength / 4 / state.clip.layout.floats_per_frame;
      unpack(new Float32Array(ab), from, step, n);
      const dt = (performance.now() - entry.t0) / 1000;
      const rate = n / Math.max(dt, 1e-3);
      state.serverFps = state.serverFps ? 0.7 * state.serverFps + 0.3 * rate : rate;
      evict();
      dirty = true;
    })
    .catch((e) => { if (e.name !== "AbortError") { state.errors.push(String(e.message)); LA.status("error: " + e.message); } })
    .finally(() => { inflight.delete(from); prefetch(); });
}

function pending(f) {
  for (const e of inflight.values()) if (e.frames.has(f)) return true;
  return false;
}

// distance of f ahead of the playhead, around the loop
function ahead(f) { const n = frameCount(); return (f - state.frame + n) % n; }

function evict() {
  if (cache.size <= capacity) return;
  const keys = [...cache.keys()].sort((a, b) => ahead(b) - ahead(a)); // just-shown frames first
  for (const k of keys.slice(0, cache.size - capacity)) cache.delete(k);
}

// the frames to show next are the playhead's, aligned to the step, for about a
// second of playback (or what the cache holds); one chunk at a time, two in flight
function prefetch() {
  if (!state.clip) return;
  const n = frameCount(), step = state.playing ? state.step : 1;
  const horizon = state.playing
    ? Math.min(Math.max(1, capacity - Math.max(2, capacity >> 3)),
      Math.max(8, Math.ceil(state.clip.fps * state.speed / step)))
    : 1;
  for (const e of inflight.values()) { // requests far from the playhead are stale
    const first = Math.min(...e.frames);
    if (ahead(first) > horizon * step + 2 * step && !e.frames.has(state.frame)) e.ctrl.abort();
  }
  if (inflight.size >= 2) return;
  let f = state.frame - (state.frame % step);
  for (let i = 0; i < horizon; i++, f += step) {
    if (f >= n) f = 0;
    if (cache.has(f) || pending(f)) continue;
    const chunkMax = state.clip.layout.max_chunk_frames;
    // small first chunks: the first frame is drawn as soon as possible
    const want = state.shown < 0 ? 2 : Math.min(chunkMax, Math.max(4, Math.ceil(horizon / 3)));
    let count = 0;
    for (let g = f; count < want && g < n && !cache.has(g) && !pending(g); g += step) count++;
    request(f, count, step);
    if (inflight.size >= 2) return;
    f += (count - 1) * step;
    i += count - 1;
  }
}

// the cached frame to show for the playhead: its own, else the latest earlier one
// within two steps, else the one already on screen
function pick() {
  if (cache.has(state.frame)) return state.frame;
  for (let k = 1; k <= 2 * state.step; k++) {
    const f = state.frame - k;
    if (f >= 0 && cache.has(f)) return f;
  }
  return cache.has(state.shown) ? state.shown : -1;
}

// ------------------------------------------------------------------ drawing

function resize() {
  const r = canvas.getBoundingClientRect();
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const w = Math.max(64, Math.round(r.width * dpr));
  const h = Math.max(64, Math.round((window.innerHeight - canvas.offsetTop - 70) * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w; canvas.height = h;
    canvas.style.height = h / dpr + "px";
    dirty = true;
  }
}

function followOffset(rec) {
  if (!on("follow") || !rec || !state.clip.rest_root) return null;
  const root = state.clip.parents.indexOf(-1);
  const p = [rec.joints[3 * root], rec.joints[3 * root + 1], rec.joints[3 * root + 2]];
  const d = GL.sub(p, state.clip.rest_root);
  const u = cam.up;
  return GL.sub(d, GL.scale(u, GL.dot(d, u))); // across the floor only
}

function drawSurface(L, m, opts) {
  const P = progs.surface;
  gl.useProgram(P.p);
  gl.uniformMatrix4fv(P.u.u_mvp, false, m.mvp);
  gl.uniformMatrix4fv(P.u.u_view, false, m.view);
  gl.uniformMatrix3fv(P.u.u_nmat, false, GL.mat3(m.view));
  gl.uniform1i(P.u.u_w, GL.TEX_W);
  gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, L.pos.tex); gl.uniform1i(P.u.u_pos, 0);
  gl.activeTexture(gl.TEXTURE1); gl.bindTexture(gl.TEXTURE_2D, L.nrm.tex); gl.uniform1i(P.u.u_nrm, 1);
  gl.activeTexture(gl.TEXTURE2); gl.bindTexture(gl.TEXTURE_2D, L.texture || null); gl.uniform1i(P.u.u_tex, 2);
  gl.uniform1i(P.u.u_mode, opts.mode);
  gl.uniform1i(P.u.u_flat, opts.flat ? 1 : 0);
  gl.uniform3fv(P.u.u_base, opts.base);
  gl.uniform1f(P.u.u_alpha, opts.alpha);
  if (opts.mode === 0) {
    gl.bindVertexArray(L.ivao);
    gl.vertexAttrib2f(1, 0, 0);
    gl.vertexAttrib3f(2, 0, 0, 0);
    gl.drawElements(gl.TRIANGLES, 3 * L.m, gl.UNSIGNED_INT, 0);
  } else {
    gl.bindVertexArray(L.vao);
    if (opts.mode !== 2) gl.disableVertexAttribArray(2), gl.vertexAttrib3f(2, 0, 0, 0);
    else gl.enableVertexAttribArray(2);
    if (!L.info.textured) gl.vertexAttrib2f(1, 0, 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3 * L.m);
  }
  gl.bindVertexArray(null);
}

function drawLines(m, opts) {
  const P = progs.line;
  gl.useProgram(P.p);
  gl.uniformMatrix4fv(P.u.u_mvp, false, m.mvp);
  gl.uniform1i(P.u.u_w, GL.TEX_W);
  gl.uniform4fv(P.u.u_color, opts.color);
  gl.uniform1i(P.u.u_direct, opts.direct ? 1 : 0);
  gl.uniform1f(P.u.u_size, opts.size || 1);
  gl.uniform1i(P.u.u_round, opts.mode === gl.POINTS ? 1 : 0);
  if (opts.tex) { gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, opts.tex); gl.uniform1i(P.u.u_pos, 0); }
  gl.bindVertexArray(opts.vao);
  // the unused index attribute still needs a value of its own (integer) type
  if (opts.direct) gl.vertexAttribI4ui(0, 0, 0, 0, 0);
  if (opts.elements) gl.drawElements(opts.mode, opts.count, gl.UNSIGNED_INT, 0);
  else gl.drawArrays(opts.mode, 0, opts.count);
  gl.bindVertexArray(null);
}

function updateSkeleton(joints) {
  if (!skel) {
    const parents = state.clip.parents;
    const idx = [];
    parents.forEach((p, i) => { if (p >= 0) idx.push(p, i); });
    skel = { vao: gl.createVertexArray(), buf: gl.createBuffer(), lines: gl.createVertexArray(), n: parents.length, idx: new Uint32Array(idx) };
    for (const [vao, withIdx] of [[skel.vao, false], [skel.lines, true]]) {
      gl.bindVertexArray(vao);
      gl.bindBuffer(gl.ARRAY_BUFFER, skel.buf);
      gl.enableVertexAttribArray(1);
      gl.vertexAttribPointer(1, 3, gl.FLOAT, false, 0, 0);
      if (withIdx) gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buffer(skel.idx, gl.ELEMENT_ARRAY_BUFFER));
      gl.bindVertexArray(null);
    }
  }
  gl.bindBuffer(gl.ARRAY_BUFFER, skel.buf);
  gl.bufferData(gl.ARRAY_BUFFER, joints, gl.DYNAMIC_DRAW);
}

function draw() {
  resize();
  const f = pick();
  const rec = f >= 0 ? cache.get(f) : null;
  const hr = layers["high-res"], ctl = layers.control;
  if (rec && f !== state.shown) {
    const t0 = performance.now();
    for (const L of Object.values(layers)) if (L.info.animated) setPositions(L, rec.layers[L.info.name]);
    state.uploadMs = performance.now() - t0;
    updateSkeleton(rec.joints);
    state.shown = f;
    state.drawnFrames++;
    dirty = true;
  }
  if (!dirty) return;
  dirty = false;
  const tDraw = performance.now();
  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(0.914, 0.922, 0.937, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  if (state.shown < 0) return; // nothing to draw until the first frame is here
  const m = cam.matrices(canvas.width / canvas.height, followOffset(cache.get(state.shown)));
  gl.enable(gl.DEPTH_TEST);
  gl.disable(gl.BLEND);
  gl.depthMask(true);
  let meshDrawn = false;
  if (hr && on("show-high-res")) {
    const fig = on("fig-fig9") ? "fig9" : on("fig-fallback") ? "fallback" : null;
    const mode = fig && hr.colorKind === fig ? 2 : hr.texture && on("show-texture") ? 1 : 0;
    drawSurface(hr, m, { mode, base: [0.78, 0.79, 0.82], alpha: 1 });
    meshDrawn = true;
  }
  if (ctl && on("show-control")) {
    const seg = on("fig-segments") && ctl.colorKind === "segments";
    const translucent = $("control-style").value === "translucent";
    const alone = !(hr && on("show-high-res"));
    if (translucent || seg || alone) {
      const alpha = alone ? 1 : 0.42;
      if (alpha < 1) { gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false); }
      drawSurface(ctl, m, { mode: seg ? 2 : 0, flat: true, base: [0.43, 0.59, 0.88], alpha });
      gl.depthMask(true);
      gl.disable(gl.BLEND);
    }
    if (!translucent) {
      gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      drawLines(m, { vao: ctl.evao, tex: ctl.pos.tex, count: ctl.edges.length, mode: gl.LINES, color: [0.12, 0.3, 0.75, 0.85] });
      gl.disable(gl.BLEND);
    }
    meshDrawn = true;
  }
  if (skel && on("show-skeleton")) { // on top of the meshes, as in the pictures
    gl.disable(gl.DEPTH_TEST);
    drawLines(m, { vao: skel.lines, direct: true, elements: true, count: skel.idx.length, mode: gl.LINES, color: [0.1, 0.1, 0.12, 1] });
    drawLines(m, { vao: skel.vao, direct: true, count: skel.n, mode: gl.POINTS, size: 7 * Math.min(devicePixelRatio || 1, 2), color: [1, 0.67, 0, 1] });
    gl.enable(gl.DEPTH_TEST);
  }
  state.drawMs = performance.now() - tDraw;
  if (meshDrawn && state.firstMeshAt === null) state.firstMeshAt = performance.now();
  label();
}

function label() {
  const c = state.clip, f = state.shown >= 0 ? state.shown : state.frame;
  $("frame-label").textContent = "frame " + f + " / " + (c.frames - 1) + "  t=" + (f / c.fps).toFixed(2) + " s";
  $("rate").textContent = state.playing
    ? "showing " + fmtFps(state.displayFps) + " fps" + (state.step > 1 ? " (every " + state.step + ")" : "")
    : "";
  if (document.activeElement !== $("slider")) $("slider").value = String(f);
}

// ------------------------------------------------------------------ clock

let last = null, rateWindow = { t: 0, n: 0 };
function tick(now) {
  const dt = last === null ? 0 : Math.min(0.25, (now - last) / 1000);
  last = now;
  const c = state.clip, n = c.frames;
  if (state.playing && state.shown >= 0) {
    state.time = (state.time + dt * state.speed) % (n / c.fps);
    // skip frames when the server (or the display) cannot keep up with the clip
    const need = c.fps * state.speed;
    const can = Math.min(60, state.serverFps ? 0.85 * state.serverFps : need);
    state.step = Math.max(1, Math.ceil(need / Math.max(can, 1)));
    state.frame = Math.min(n - 1, Math.floor(state.time * c.fps));
  }
  const before = state.drawnFrames;
  prefetch();
  draw();
  rateWindow.n += state.drawnFrames - before;
  rateWindow.t += dt;
  if (rateWindow.t >= 1) { state.displayFps = rateWindow.n / rateWindow.t; rateWindow = { t: 0, n: 0 }; label(); }
  requestAnimationFrame(tick);
}

function play(yes) {
  state.playing = yes;
  state.time = state.frame / state.clip.fps;
  $("play").textContent = yes ? "Pause" : "Play";
  dirty = true;
}

function seek(f) {
  state.frame = Math.max(0, Math.min(state.clip.frames - 1, f));
  state.time = state.frame / state.clip.fps;
  prefetch();
  dirty = true;
}

// ------------------------------------------------------------------ set-up

async function toggleFigure(id, layerName, kind) {
  const box = $(id), L = layers[layerName];
  if (!L || !L.info.colorings.includes(kind)) { box.parentElement.style.display = "none"; return; }
  box.addEventListener("change", async () => {
    if (box.checked) { // the two high-res colourings exclude each other
      if (id === "fig-fig9") $("fig-fallback").checked = false;
      if (id === "fig-fallback") $("fig-fig9").checked = false;
      await useColoring(L, kind);
    }
    dirty = true;
  });
}

async function main() {
  canvas = $("view");
  gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
  if (!gl) throw new Error("this browser has no WebGL2");
  progs = {
    surface: GL.program(gl, SURFACE_VS, SURFACE_FS, { a_src: 0, a_uv: 1, a_color: 2 }),
    line: GL.program(gl, LINE_VS, LINE_FS, { a_src: 0, a_pos: 1 }),
  };
  state.scene = await LA.getJSON("api/scene");
  state.clip = state.scene.clip;
  const c = state.clip;
  capacity = Math.max(4, Math.min(1200, Math.floor((96 << 20) / (4 * c.layout.floats_per_frame))));
  request(0, Math.min(2, c.frames), 1); // the first frame is on its way while the meshes load
  await Promise.all(state.scene.layers.map(loadLayer));
  const hasLayer = (n) => n in layers;
  const [lo, hi] = (layers["high-res"] || layers.control).info.rest_bounds;
  const center = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
  const radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  cam = new OrbitCamera(canvas, state.scene.up || "y", () => { dirty = true; });
  cam.frame(center, radius);
  $("follow").checked = Object.values(layers).some((L) => L.info.animated);
  if (!c.rest_root) $("follow").parentElement.style.display = "none";
  for (const [id, name] of [["show-high-res", "high-res"], ["show-control", "control"], ["show-texture", "high-res"]]) {
    if (!hasLayer(name) || (id === "show-texture" && !layers[name].texture)) $(id).parentElement.style.display = "none";
  }
  if (!hasLayer("control")) $("control-style").style.display = "none";
  toggleFigure("fig-fig9", "high-res", "fig9");
  toggleFigure("fig-fallback", "high-res", "fallback");
  toggleFigure("fig-segments", "control", "segments");
  for (const el of document.querySelectorAll("header input, header select")) el.addEventListener("change", () => { dirty = true; });
  const slider = $("slider");
  slider.max = String(c.frames - 1);
  slider.addEventListener("input", () => { play(false); seek(parseInt(slider.value, 10)); });
  $("play").addEventListener("click", () => play(!state.playing));
  $("speed").addEventListener("change", (e) => { state.speed = parseFloat(e.target.value); dirty = true; });
  canvas.addEventListener("keydown", (e) => {
    if (e.key === " ") { e.preventDefault(); play(!state.playing); }
    else if (e.key === "ArrowRight" || e.key === "ArrowLeft") { play(false); seek(state.frame + (e.key === "ArrowRight" ? 1 : -1)); }
  });
  window.addEventListener("resize", () => { dirty = true; });
  state.ready = true;
  const fb = state.scene.layers.find((l) => l.name === "high-res");
  LA.status(c.frames + " frames at " + fmtFps(c.fps) + " fps" + (fb ? " · " + fb.faces.toLocaleString() + " faces" : ""));
  requestAnimationFrame(tick);
}

main().catch((e) => { state.errors.push(String(e.message)); LA.status("error: " + e.message); });
