// Skeleton fitting in two orthogonal views (SPEC §9): drag joints in the front or
// side view (the drag moves the joint in that view's plane), pick joints from the
// list in hierarchy order, Save posts the skeleton back to the server.
"use strict";

const state = { ready: false, scene: null, skeleton: null, images: {}, selected: 0, drag: null, dirty: false };
window.LA_STATE = state;

function layerOn(name) {
  const box = document.getElementById("show-" + name);
  return box ? box.checked : true;
}

function draw(view) {
  const cam = state.scene.views[view];
  const canvas = document.getElementById("view-" + view);
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const both = layerOn("high-res") && layerOn("control") && state.images["control/" + view];
  for (const layer of state.scene.layers) {
    const img = state.images[layer.name + "/" + view];
    if (!img || !layerOn(layer.name)) continue;
    ctx.globalAlpha = layer.name === "control" && both ? 0.35 : 1.0;
    ctx.drawImage(img, 0, 0);
  }
  ctx.globalAlpha = 1.0;
  const sk = state.skeleton;
  LA.drawSkeleton(ctx, cam, sk.parents, sk.positions, state.selected);
}

function drawAll() {
  for (const v of Object.keys(state.scene.views)) draw(v);
  listJoints();
}

function fmt(x) { return (x >= 0 ? " " : "") + x.toFixed(3); }

function listJoints() {
  const ol = document.getElementById("joint-list");
  const sk = state.skeleton;
  const depth = LA.depths(sk.parents);
  ol.textContent = "";
  LA.hierarchyOrder(sk.parents).forEach((i) => {
    const name = sk.names[i];
    const li = document.createElement("li");
    li.dataset.index = String(i);
    if (i === state.selected) li.className = "sel";
    li.textContent = "  ".repeat(depth[i]) + name + "  ";
    const xyz = document.createElement("span");
    xyz.className = "xyz";
    xyz.textContent = sk.positions[i].map(fmt).join(" ");
    li.appendChild(xyz);
    li.addEventListener("click", () => { state.selected = i; drawAll(); });
    ol.appendChild(li);
  });
}

function nearestJoint(view, px) {
  const cam = state.scene.views[view];
  let best = -1, bestD = 12 * 12;
  state.skeleton.positions.forEach((p, i) => {
    const q = LA.project(cam, p);
    const d = (q[0] - px[0]) ** 2 + (q[1] - px[1]) ** 2;
    if (d < bestD || (d === bestD && i === state.selected)) { best = i; bestD = d; }
  });
  return best;
}

function attach(view) {
  const canvas = document.getElementById("view-" + view);
  canvas.addEventListener("mousedown", (ev) => {
    const px = LA.eventPixel(canvas, ev);
    const j = nearestJoint(view, px);
    if (j < 0) return;
    ev.preventDefault();
    state.selected = j;
    state.drag = { view, joint: j, start: px, from: state.skeleton.positions[j].slice() };
    drawAll();
  });
  window.addEventListener("mousemove", (ev) => {
    const d = state.drag;
    if (!d || d.view !== view) return;
    const px = LA.eventPixel(canvas, ev);
    const delta = LA.dragDelta(state.scene.views[view], px[0] - d.start[0], px[1] - d.start[1]);
    state.skeleton.positions[d.joint] = d.from.map((x, k) => x + delta[k]);
    state.dirty = true;
    LA.status("moved " + state.skeleton.names[d.joint] + " (unsaved)");
    drawAll();
  });
  window.addEventListener("mouseup", () => {
    if (state.drag && state.drag.view === view) state.drag = null;
  });
}

async function save() {
  LA.status("saving…");
  const r = await fetch(LA.base + "api/skeleton", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(state.skeleton),
  });
  const text = await r.text();
  if (!r.ok) { LA.status("save failed: " + text); return; }
  state.dirty = false;
  state.saves = (state.saves || 0) + 1;
  LA.status("saved to " + JSON.parse(text).saved);
}

async function main() {
  state.scene = await LA.getJSON("api/scene");
  state.skeleton = await LA.getJSON("api/skeleton");
  const [w, h] = state.scene.size;
  const loads = [];
  for (const view of Object.keys(state.scene.views)) {
    const c = document.getElementById("view-" + view);
    c.width = w; c.height = h;
    c.style.width = w + "px"; c.style.height = h + "px";
    for (const layer of state.scene.layers) {
      loads.push(LA.loadImage("api/image/" + layer.name + "/" + view + ".png")
        .then((img) => { state.images[layer.name + "/" + view] = img; }));
    }
    attach(view);
  }
  for (const layer of ["high-res", "control"]) {
    const box = document.getElementById("show-" + layer);
    const present = state.scene.layers.some((l) => l.name === layer);
    if (!present) box.parentElement.style.display = "none";
    box.addEventListener("change", drawAll);
  }
  document.getElementById("save").addEventListener("click", save);
  await Promise.all(loads);
  drawAll();
  state.ready = true;
  LA.status(state.skeleton.names.length + " joints — drag to move, Save to write " + (state.scene.save_to || ""));
}

main().catch((e) => LA.status("error: " + e.message));
