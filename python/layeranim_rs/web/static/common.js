// Shared helpers of the fit and view pages: data loading and the orthographic
// camera of the server's pictures (x = w/2 + f·right·(P−eye), y = h/2 − f·up·(P−eye)).
"use strict";

const LA = {
  base: location.pathname.replace(/[^/]*$/, ""), // "/t/<token>/"

  async getJSON(path) {
    const r = await fetch(LA.base + path);
    if (!r.ok) throw new Error(path + ": HTTP " + r.status);
    return r.json();
  },

  loadImage(path) {
    return new Promise((resolve, reject) => {
      const img = new Image();
      img.onload = () => resolve(img);
      img.onerror = () => reject(new Error("cannot load " + path));
      img.src = LA.base + path;
    });
  },

  dot(a, b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  },

  // world point → canvas pixel
  project(cam, p) {
    const q = [p[0] - cam.eye[0], p[1] - cam.eye[1], p[2] - cam.eye[2]];
    return [cam.width / 2 + cam.focal * LA.dot(q, cam.right),
            cam.height / 2 - cam.focal * LA.dot(q, cam.up)];
  },

  // a drag of (dx, dy) canvas pixels → world displacement in the view's plane
  dragDelta(cam, dx, dy) {
    const a = dx / cam.focal, b = -dy / cam.focal;
    return [0, 1, 2].map((k) => cam.right[k] * a + cam.up[k] * b);
  },

  depths(parents) {
    const d = [];
    parents.forEach((p, i) => { d[i] = p < 0 ? 0 : d[p] + 1; });
    return d;
  },

  // joints depth-first from the roots, children in index order
  hierarchyOrder(parents) {
    const kids = parents.map(() => []);
    const roots = [];
    parents.forEach((p, i) => (p < 0 ? roots : kids[p]).push(i));
    const out = [];
    const visit = (i) => { out.push(i); kids[i].forEach(visit); };
    roots.forEach(visit);
    return out;
  },

  drawSkeleton(ctx, cam, parents, positions, selected) {
    const px = positions.map((p) => LA.project(cam, p));
    ctx.lineWidth = 3;
    ctx.strokeStyle = "rgba(25, 25, 30, 0.9)";
    parents.forEach((p, i) => {
      if (p < 0) return;
      ctx.beginPath();
      ctx.moveTo(px[p][0], px[p][1]);
      ctx.lineTo(px[i][0], px[i][1]);
      ctx.stroke();
    });
    px.forEach((q, i) => {
      ctx.beginPath();
      ctx.arc(q[0], q[1], i === selected ? 7 : 5, 0, 2 * Math.PI);
      ctx.fillStyle = i === selected ? "#ff3b30" : "#ffaa00";
      ctx.fill();
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "#3a2a00";
      ctx.stroke();
    });
  },

  // canvas-pixel position of a mouse event (robust to CSS scaling)
  eventPixel(canvas, ev) {
    const r = canvas.getBoundingClientRect();
    return [(ev.clientX - r.left) * canvas.width / r.width,
            (ev.clientY - r.top) * canvas.height / r.height];
  },

  status(text) {
    const el = document.getElementById("status");
    if (el) el.textContent = text;
  },
};
