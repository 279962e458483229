// Animation viewer: plays the motion's joint positions over the meshes at the
// clip's frame rate; scrub with the slider; toggle skeleton / control / high-res.
"use strict";

const state = { ready: false, scene: null, motion: null, images: {}, frame: 0, playing: true, view: "front", t0: 0, f0: 0 };
window.LA_STATE = state;

function on(name) { return document.getElementById("show-" + name).checked; }

function imageFor(layer, view, frame) {
  const key = layer.animated ? layer.name + "/" + view + "/" + frame : layer.name + "/" + view;
  if (!(key in state.images)) {
    state.images[key] = null;
    const q = layer.animated ? "?frame=" + frame : "";
    LA.loadImage("api/image/" + layer.name + "/" + view + ".png" + q)
      .then((img) => { state.images[key] = img; draw(); })
      .catch((e) => LA.status("error: " + e.message));
  }
  return state.images[key];
}

function draw() {
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const cam = state.scene.views[state.view];
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const both = on("high-res") && on("control");
  for (const layer of state.scene.layers) {
    if (!on(layer.name)) continue;
    const img = imageFor(layer, state.view, state.frame);
    if (!img) continue;
    ctx.globalAlpha = layer.name === "control" && both ? 0.35 : 1.0;
    ctx.drawImage(img, 0, 0);
  }
  ctx.globalAlpha = 1.0;
  if (on("skeleton")) {
    LA.drawSkeleton(ctx, cam, state.motion.parents, state.motion.frames[state.frame], -1);
  }
  document.getElementById("slider").value = String(state.frame);
  const t = state.frame / state.motion.fps;
  document.getElementById("frame-label").textContent =
    "frame " + state.frame + " / " + (state.motion.frames.length - 1) + "  t=" + t.toFixed(2) + " s";
}

function setFrame(f) {
  const n = state.motion.frames.length;
  state.frame = ((f % n) + n) % n;
  draw();
}

function tick(now) {
  if (state.playing) {
    const f = state.f0 + Math.floor(((now - state.t0) / 1000) * state.motion.fps);
    if (f !== state.frame) setFrame(f);
  }
  requestAnimationFrame(tick);
}

function play(yes) {
  state.playing = yes;
  state.t0 = performance.now();
  state.f0 = state.frame;
  document.getElementById("play").textContent = yes ? "Pause" : "Play";
}

async function main() {
  state.scene = await LA.getJSON("api/scene");
  state.motion = await LA.getJSON("api/motion");
  const [w, h] = state.scene.size;
  const canvas = document.getElementById("view");
  canvas.width = w; canvas.height = h;
  canvas.style.width = w + "px"; canvas.style.height = h + "px";
  const slider = document.getElementById("slider");
  slider.max = String(state.motion.frames.length - 1);
  slider.addEventListener("input", () => { play(false); setFrame(parseInt(slider.value, 10)); });
  document.getElementById("play").addEventListener("click", () => play(!state.playing));
  document.getElementById("view-select").addEventListener("change", (ev) => { state.view = ev.target.value; draw(); });
  for (const name of ["skeleton", "control", "high-res"]) {
    const box = document.getElementById("show-" + name);
    const present = name === "skeleton" || state.scene.layers.some((l) => l.name === name);
    if (!present) box.parentElement.style.display = "none";
    box.addEventListener("change", draw);
  }
  // the static layers first, so the first frames are complete
  await Promise.all(state.scene.layers.filter((l) => !l.animated).map((l) =>
    LA.loadImage("api/image/" + l.name + "/" + state.view + ".png")
      .then((img) => { state.images[l.name + "/" + state.view] = img; })));
  draw();
  play(true);
  state.ready = true;
  LA.status(state.motion.frames.length + " frames at " + state.motion.fps + " fps");
  requestAnimationFrame(tick);
}

main().catch((e) => LA.status("error: " + e.message));
