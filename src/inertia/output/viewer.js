// inertia's trajectory viewer: draws one frame of a run on a 2-D canvas (3-D runs through a perspective
// camera, farthest first), with play / pause, a frame slider and view.html#frame=K. Written for inertia;
// no library. inertiaViewer(root, data, followHash): data as inertia.output.viewer.page_data makes it.
function inertiaViewer(root, data, followHash) {
  "use strict";
  function bytes(s) {
    var b = atob(s), u = new Uint8Array(b.length);
    for (var i = 0; i < b.length; i++) { u[i] = b.charCodeAt(i); }
    return u.buffer;
  }
  function f32(s) { return new Float32Array(bytes(s)); }
  function i32(s) { return new Int32Array(bytes(s)); }
  function meshes(list) {
    return list.map(function (m) {
      return {v: f32(m.v), f: m.f === undefined ? null : i32(m.f), closed: !!m.closed};
    });
  }
  var W = data.width, H = data.height, M = data.margin, dim = data.dim, n = data.n;
  var X = f32(data.x), quads = i32(data.quads), segs = i32(data.segments), dots = i32(data.dots);
  var sizes = f32(data.sizes), still = meshes(data.still), moving = data.moving.map(meshes);
  var F = data.t.length, lo = data.lo, hi = data.hi;
  var CLOTH = [217, 83, 79], COLLIDER = [154, 164, 173], SPRING = "#2c3e50", DOT = "#1f77b4";

  var canvas = document.createElement("canvas"), dpr = window.devicePixelRatio || 1;
  canvas.width = W * dpr; canvas.height = H * dpr;
  canvas.style.cssText = "position:absolute;left:0;top:0;width:" + W + "px;height:" + H + "px";
  root.insertBefore(canvas, root.firstChild);
  var ctx = canvas.getContext("2d");
  var bar = document.createElement("div");
  bar.style.cssText = "position:absolute;left:20px;right:20px;top:" + (H - 62) + "px;display:flex;" +
    "align-items:center;gap:12px;font-size:14px";
  var play = document.createElement("button"), slider = document.createElement("input");
  var clock = document.createElement("span");
  play.textContent = "play";
  slider.type = "range"; slider.min = 0; slider.max = F - 1; slider.value = 0; slider.style.flex = "1";
  clock.style.minWidth = "9em";
  bar.appendChild(play); bar.appendChild(slider); bar.appendChild(clock);
  root.appendChild(bar);

  function point(k, i, out) {  // particle i of kept frame k
    var o = (k * n + i) * dim;
    out[0] = X[o]; out[1] = X[o + 1]; out[2] = dim === 3 ? X[o + 2] : 0;
    return out;
  }
  function rgb(c, s, a) {
    return "rgba(" + Math.round(c[0] * s) + "," + Math.round(c[1] * s) + "," + Math.round(c[2] * s) + "," + a + ")";
  }
  function niceStep(span, count) {
    var raw = span / count, p = Math.pow(10, Math.floor(Math.log10(raw))), r = raw / p;
    return p * (r < 1.5 ? 1 : r < 3.5 ? 2 : r < 7.5 ? 5 : 10);
  }
  function label(v, step) { return v.toFixed(Math.max(0, -Math.floor(Math.log10(step) + 1e-9))); }

  // ---- 2-D: fixed equal-scale axes -------------------------------------------------------------------
  var xr = data.xrange, yr = data.yrange, PW = W - M.l - M.r, PH = H - M.t - M.b;
  function px(x) { return M.l + (x - xr[0]) / (xr[1] - xr[0]) * PW; }
  function py(y) { return M.t + (yr[1] - y) / (yr[1] - yr[0]) * PH; }
  function axes2d() {
    ctx.font = "12px sans-serif"; ctx.fillStyle = "#444"; ctx.strokeStyle = "#e5e5e5"; ctx.lineWidth = 1;
    [[xr, true], [yr, false]].forEach(function (a) {
      var r = a[0], horizontal = a[1], step = niceStep(r[1] - r[0], horizontal ? 8 : 6);
      for (var v = Math.ceil(r[0] / step) * step; v <= r[1] + 1e-9 * step; v += step) {
        var s = horizontal ? px(v) : py(v);
        ctx.beginPath();
        if (horizontal) { ctx.moveTo(s, M.t); ctx.lineTo(s, M.t + PH); }
        else { ctx.moveTo(M.l, s); ctx.lineTo(M.l + PW, s); }
        ctx.stroke();
        ctx.textAlign = horizontal ? "center" : "right";
        var text = label(Math.abs(v) < 1e-12 * step ? 0 : v, step);
        if (horizontal) { ctx.fillText(text, s, M.t + PH + 16); } else { ctx.fillText(text, M.l - 6, s + 4); }
      }
    });
    ctx.textAlign = "center"; ctx.font = "14px sans-serif";
    ctx.fillText("x", M.l + PW / 2, M.t + PH + 36);
    ctx.save(); ctx.translate(M.l - 44, M.t + PH / 2); ctx.rotate(-Math.PI / 2); ctx.fillText("y", 0, 0); ctx.restore();
  }
  function draw2d(k) {
    axes2d();
    ctx.save(); ctx.beginPath(); ctx.rect(M.l, M.t, PW, PH); ctx.clip();
    still.concat(moving.length ? moving[k] : []).forEach(function (c) {
      ctx.beginPath();
      for (var j = 0; j < c.v.length / 2; j++) { ctx[j ? "lineTo" : "moveTo"](px(c.v[2 * j]), py(c.v[2 * j + 1])); }
      if (c.closed) { ctx.closePath(); ctx.fillStyle = "rgba(154,164,173,0.35)"; ctx.fill(); }
      ctx.strokeStyle = "#59636b"; ctx.lineWidth = 2; ctx.stroke();
    });
    var a = [0, 0, 0], b = [0, 0, 0];
    ctx.strokeStyle = SPRING; ctx.lineWidth = 1.5; ctx.beginPath();
    for (var s = 0; s < segs.length; s += 2) {
      point(k, segs[s], a); point(k, segs[s + 1], b);
      if (isFinite(a[0] + a[1] + b[0] + b[1])) { ctx.moveTo(px(a[0]), py(a[1])); ctx.lineTo(px(b[0]), py(b[1])); }
    }
    ctx.stroke();
    ctx.fillStyle = DOT;
    for (var d = 0; d < dots.length; d++) {
      point(k, dots[d], a);
      if (!isFinite(a[0] + a[1])) { continue; }
      ctx.beginPath(); ctx.arc(px(a[0]), py(a[1]), sizes[d] / 2, 0, 2 * Math.PI); ctx.fill();
    }
    ctx.restore();
  }

  // ---- 3-D: an orbiting perspective camera, painter's order -------------------------------------------
  var center = [0, 1, 2].map(function (i) { return 0.5 * (lo[i] + hi[i]); });
  var radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  var cam = {elev: data.view[0], azim: data.view[1], zoom: 1};
  var eye, right, up, fwd, dist, scale, cx = W / 2, cy = (M.t + H - 70) / 2;
  function setCamera() {  // the movie's (elevation, azimuth): y up, azimuth from +x towards +z
    var e = cam.elev * Math.PI / 180, a = cam.azim * Math.PI / 180;
    var dir = [Math.cos(e) * Math.cos(a), Math.sin(e), Math.cos(e) * Math.sin(a)];
    dist = 3 * radius;
    eye = [0, 1, 2].map(function (i) { return center[i] + dist * dir[i]; });
    fwd = dir.map(function (v) { return -v; });
    // x, y, z drawn as the movie's matplotlib axes draw them (x, z, y with z up), so both show one picture
    right = norm(cross([0, 1, 0], fwd));
    up = cross(fwd, right);
    scale = cam.zoom * 0.75 * Math.min(W, H - M.t - 70) / radius * (dist - radius) / dist;
  }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { var l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }
  function project(p) {  // screen column, row and depth along the view
    var d0 = p[0] - eye[0], d1 = p[1] - eye[1], d2 = p[2] - eye[2];
    var z = d0 * fwd[0] + d1 * fwd[1] + d2 * fwd[2], f = dist / Math.max(z, 1e-9 * dist);
    return [cx + scale * f * (d0 * right[0] + d1 * right[1] + d2 * right[2]),
            cy - scale * f * (d0 * up[0] + d1 * up[1] + d2 * up[2]), z];
  }
  function shade(P) {  // Lambert shading of the polygon P (world points) under a light beside the camera
    var nrm = norm(cross([P[2][0] - P[0][0], P[2][1] - P[0][1], P[2][2] - P[0][2]],
                         [P[P.length - 1][0] - P[1][0], P[P.length - 1][1] - P[1][1], P[P.length - 1][2] - P[1][2]]));
    var L = norm([up[0] - fwd[0] + 0.3 * right[0], up[1] - fwd[1] + 0.3 * right[1], up[2] - fwd[2] + 0.3 * right[2]]);
    return Math.min(1, 0.55 + 0.5 * Math.abs(nrm[0] * L[0] + nrm[1] * L[1] + nrm[2] * L[2]));
  }
  function box() {
    ctx.strokeStyle = "#cfd4d8"; ctx.lineWidth = 1; ctx.beginPath();
    for (var e = 0; e < 12; e++) {  // the 12 edges of the bounds: along axis e / 4
      var axis = e >> 2, c = [lo.slice(), lo.slice()];
      var others = [0, 1, 2].filter(function (i) { return i !== axis; });
      others.forEach(function (i, j) { c[0][i] = c[1][i] = (e & (1 << j)) ? hi[i] : lo[i]; });
      c[1][axis] = hi[axis];
      var a = project(c[0]), b = project(c[1]);
      ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]);
    }
    ctx.stroke();
    ctx.fillStyle = "#59636b"; ctx.font = "12px sans-serif"; ctx.textAlign = "center";
    "xyz".split("").forEach(function (name, axis) {
      var p = lo.slice(), q = lo.slice();
      q[axis] = hi[axis]; p[axis] = 0.5 * (lo[axis] + hi[axis]);
      var s = project(p), step = niceStep(hi[axis] - lo[axis], 4);
      ctx.fillText(name + "  " + label(lo[axis], step) + " .. " + label(hi[axis], step), s[0], s[1] + 16);
    });
  }
  function draw3d(k) {
    setCamera(); box();
    var prims = [], a = [0, 0, 0], b = [0, 0, 0];
    still.concat(moving.length ? moving[k] : []).forEach(function (c) {
      for (var f = 0; f < c.f.length; f += 3) {
        var P = [0, 1, 2].map(function (j) { var o = 3 * c.f[f + j]; return [c.v[o], c.v[o + 1], c.v[o + 2]]; });
        var S = P.map(project);
        prims.push({z: (S[0][2] + S[1][2] + S[2][2]) / 3, kind: 0, S: S, fill: rgb(COLLIDER, shade(P), 0.35)});
      }
    });
    for (var q = 0; q < quads.length; q += 4) {
      var P = [0, 1, 2, 3].map(function (j) { return point(k, quads[q + j], [0, 0, 0]); });
      if (!P.every(function (p) { return isFinite(p[0] + p[1] + p[2]); })) { continue; }
      var S = P.map(project);
      prims.push({z: (S[0][2] + S[1][2] + S[2][2] + S[3][2]) / 4, kind: 1, S: S, fill: rgb(CLOTH, shade(P), 0.95)});
    }
    for (var s = 0; s < segs.length; s += 2) {
      point(k, segs[s], a); point(k, segs[s + 1], b);
      if (!isFinite(a[0] + a[1] + a[2] + b[0] + b[1] + b[2])) { continue; }
      var A = project(a), B = project(b);
      prims.push({z: 0.5 * (A[2] + B[2]), kind: 2, S: [A, B]});
    }
    for (var d = 0; d < dots.length; d++) {
      point(k, dots[d], a);
      if (!isFinite(a[0] + a[1] + a[2])) { continue; }
      var D = project(a);
      prims.push({z: D[2], kind: 3, S: [D], r: 0.5 * sizes[d] * Math.max(0.5, Math.min(2, dist / D[2]))});
    }
    prims.sort(function (u, v) { return v.z - u.z; });
    prims.forEach(function (p) {
      ctx.beginPath();
      if (p.kind === 3) {
        ctx.arc(p.S[0][0], p.S[0][1], p.r, 0, 2 * Math.PI); ctx.fillStyle = DOT; ctx.fill();
        return;
      }
      p.S.forEach(function (v, j) { ctx[j ? "lineTo" : "moveTo"](v[0], v[1]); });
      if (p.kind === 2) { ctx.strokeStyle = SPRING; ctx.lineWidth = 1.2; ctx.stroke(); return; }
      ctx.closePath(); ctx.fillStyle = p.fill; ctx.fill();
      if (p.kind === 1) { ctx.strokeStyle = "rgba(139,30,27,0.6)"; ctx.lineWidth = 0.4; ctx.stroke(); }
    });
  }

  // ---- frames, playback, the slider and the page address ------------------------------------------------
  var current = 0, playing = false, started = 0;
  function show(k) {
    current = Math.max(0, Math.min(F - 1, k | 0));
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "white"; ctx.fillRect(0, 0, W, H);
    if (dim === 3) { draw3d(current); } else { draw2d(current); }
    slider.value = current;
    clock.textContent = "t = " + data.t[current].toFixed(3) + " s  (" + (current + 1) + " / " + F + ")";
  }
  function tick(now) {
    if (!playing) { return; }
    var k = Math.floor((now - started) / data.dt_ms);
    if (k >= F - 1) { show(F - 1); stop(); return; }
    if (k !== current) { show(k); }
    window.requestAnimationFrame(tick);
  }
  function stop() { playing = false; play.textContent = "play"; }
  play.onclick = function () {
    if (playing) { stop(); return; }
    if (current >= F - 1) { show(0); }
    playing = true; play.textContent = "pause";
    started = performance.now() - current * data.dt_ms;
    window.requestAnimationFrame(tick);
  };
  slider.oninput = function () { stop(); show(parseInt(slider.value, 10)); };
  if (dim === 3) {  // drag: orbit; wheel: zoom; double-click: the first camera
    var drag = null;
    canvas.onmousedown = function (e) { drag = [e.clientX, e.clientY]; };
    window.addEventListener("mouseup", function () { drag = null; });
    window.addEventListener("mousemove", function (e) {
      if (!drag) { return; }
      cam.azim -= 0.4 * (e.clientX - drag[0]);
      cam.elev = Math.max(-89, Math.min(89, cam.elev + 0.4 * (e.clientY - drag[1])));
      drag = [e.clientX, e.clientY]; show(current);
    });
    canvas.addEventListener("wheel", function (e) {
      e.preventDefault(); cam.zoom *= Math.exp(-0.001 * e.deltaY); show(current);
    }, {passive: false});
    canvas.ondblclick = function () { cam = {elev: data.view[0], azim: data.view[1], zoom: 1}; show(current); };
  }
  function fromHash() {
    var m = /frame=(\d+)/.exec(window.location.hash);
    if (m) { stop(); show(parseInt(m[1], 10)); }
  }
  show(0);
  if (followHash) { window.addEventListener("hashchange", fromHash); fromHash(); }
}
