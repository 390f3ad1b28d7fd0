// The interactive view of robot.html: a hand-written canvas-2D renderer with no dependencies, so the page opens
// offline. Perspective projection, the painter's algorithm over polygons, segments and markers sorted together by
// depth, back faces culled on opaque solids, a headlight so the lit side is always the one seen. It reads the scene
// (modsyn/picture/scene.py) from the page's JSON element and does no kinematics: every pose and mesh comes from
// Python. modsyn/picture/html.py inlines this file into the page.
// One file over 400 lines: a single renderer inlined whole into the page, with no module loader to join parts.
"use strict";
(function () {
  const S = JSON.parse(document.getElementById("modsyn-scene").textContent);
  const cv = document.getElementById("view"), ctx = cv.getContext("2d");
  const $ = id => document.getElementById(id);

  // -- small vector kit ----------------------------------------------------------------------------------------
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = a => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; };
  const xf = (P, v) => [P[0] * v[0] + P[1] * v[1] + P[2] * v[2] + P[3],
                        P[4] * v[0] + P[5] * v[1] + P[6] * v[2] + P[7],
                        P[8] * v[0] + P[9] * v[1] + P[10] * v[2] + P[11]];
  const rot = (P, v) => [P[0] * v[0] + P[1] * v[1] + P[2] * v[2],
                         P[4] * v[0] + P[5] * v[1] + P[6] * v[2],
                         P[8] * v[0] + P[9] * v[1] + P[10] * v[2]];
  const rgb = h => [parseInt(h.slice(1, 3), 16), parseInt(h.slice(3, 5), 16), parseInt(h.slice(5, 7), 16)];
  const rgba = (c, k, a) => `rgba(${Math.min(255, c[0] * k) | 0},${Math.min(255, c[1] * k) | 0},` +
                            `${Math.min(255, c[2] * k) | 0},${a})`;
  // Every mesh (arm shapes, obstacles, base plate) comes with the scene, built and tiled in Python for both pictures.
  const STEP = S.sort_step;
  const targetRGB = S.targets.map(t => rgb(t.color));
  const shapeRGB = S.shape_colors.map(cs => cs.map(rgb));
  const neutralRGB = S.neutral_colors.map(rgb);
  const obstacleRGB = rgb(S.obstacle_color);

  // -- camera --------------------------------------------------------------------------------------------------
  const lo = S.bounds[0], hi = S.bounds[1];
  const mid = mul(add(lo, hi), 0.5), radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  const FOV = 40 * Math.PI / 180;
  const cam = {};
  const deg = Math.PI / 180, PITCH_MAX = Math.PI / 2 - 1e-3;   // short of the pole, where "up" is undefined
  // Named views (yaw, pitch): the first is the PNG's oblique view (azimuth -58, elevation 24), so both pictures
  // start alike; "top" puts x right and y up, "front" looks along +y, "side" along -x.
  const VIEWS = {oblique: [-58, 24], top: [-90, 90], front: [-90, 0], side: [0, 0]};
  function resetView(name) {
    const v = VIEWS[name || "oblique"];
    cam.yaw = v[0] * deg; cam.pitch = Math.max(-PITCH_MAX, Math.min(PITCH_MAX, v[1] * deg));
    cam.center = mid.slice();
    cam.dist = 0.8 * radius / Math.sin(FOV / 2);
  }
  resetView();
  let H = 0, CX = 0, B = null, focal = 1;
  function basis() {
    const cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    const back = [cp * Math.cos(cam.yaw), cp * Math.sin(cam.yaw), sp];
    const f = mul(back, -1), r = unit(cross(f, [0, 0, 1])), u = cross(r, f);
    const eye = add(cam.center, mul(back, cam.dist));
    // Headlight from above-left of the viewer: the faces turned to the camera are always the lit ones.
    const light = unit(add(add(mul(f, -1), mul(u, 0.7)), mul(r, -0.45)));
    return {eye, f, r, u, light};
  }
  function project(p) {
    const d = sub(p, B.eye), z = dot(d, B.f);
    return [CX + focal * dot(d, B.r) / z, H / 2 - focal * dot(d, B.u) / z, z];
  }
  const NEAR = 0.02;

  // -- drawable items ------------------------------------------------------------------------------------------
  let items = [];
  function poly(world, normal, color, alpha, opts) {
    opts = opts || {};
    let c = [0, 0, 0];
    for (const p of world) c = add(c, p);
    c = mul(c, 1 / world.length);
    const toEye = sub(B.eye, c);
    if (!opts.twoSided && dot(normal, toEye) <= 0) return;          // back face of a closed solid
    const pts = world.map(project);
    let depth = 0;
    for (const p of pts) { if (p[2] < NEAR) return; depth += p[2]; }
    const k = 0.42 + 0.58 * Math.abs(dot(normal, B.light));
    items.push({t: 0, pts, depth: depth / pts.length + (opts.bias || 0), fill: rgba(color, k, alpha),
                stroke: opts.stroke || rgba(color, k, Math.min(1, alpha + 0.05)), lw: opts.lw || 0.6});
  }
  function mesh(m, P, color, alpha, opts) {
    const V = m.vertices.map(v => xf(P, v));
    m.faces.forEach((f, i) => poly(f.map(j => V[j]), rot(P, m.normals[i]), color, alpha, opts));
  }
  function seg(a, b, color, lw, opts) {
    opts = opts || {};
    // Long segments are cut into pieces for the same reason faces are tiled; dashed ones are not, since each
    // piece would restart its dash pattern.
    const d = sub(b, a), n = opts.dash || opts.top ? 1 : Math.max(1, Math.ceil(Math.hypot(...d) / STEP));
    for (let k = 0; k < n; k++) {
      const pa = project(add(a, mul(d, k / n))), pb = project(add(a, mul(d, (k + 1) / n)));
      if (pa[2] < NEAR || pb[2] < NEAR) continue;
      items.push({t: 1, a: pa, b: pb, depth: opts.top ? -1e9 : 0.5 * (pa[2] + pb[2]) - 0.002, color, lw,
                  dash: opts.dash || null});
    }
  }
  function dotMark(p, color, r, opts) {
    opts = opts || {};
    const q = project(p);
    if (q[2] < NEAR) return;
    items.push({t: 2, p: q, depth: opts.top ? -1e9 : q[2] - 0.02, color, r, edge: opts.edge || "#000",
                shape: opts.shape || "o", label: opts.label || null, labelColor: opts.labelColor});
  }
  function arrow(p, n, len, color) {
    const e = add(p, mul(n, len));
    seg(p, e, color, 2.4);
    const pe = project(e), pb = project(add(p, mul(n, 0.72 * len)));
    if (pe[2] < NEAR || pb[2] < NEAR) return;
    // The head is drawn in screen space, pointing along the projected axis: always readable, never edge-on.
    let dx = pe[0] - pb[0], dy = pe[1] - pb[1];
    const l = Math.hypot(dx, dy);
    if (l < 1e-6) return;
    dx /= l; dy /= l;
    const s = Math.max(6, Math.min(14, l));
    items.push({t: 3, pts: [[pe[0], pe[1]], [pe[0] - s * dx + 0.5 * s * dy, pe[1] - s * dy - 0.5 * s * dx],
                            [pe[0] - s * dx - 0.5 * s * dy, pe[1] - s * dy + 0.5 * s * dx]],
                depth: pe[2] - 0.01, fill: color});
  }

  // -- state ---------------------------------------------------------------------------------------------------
  const frames = [];     // every animation frame over all paths, in order
  S.paths.forEach((p, k) => p.frames.forEach((fr, i) => frames.push({path: k, i, n: p.frames.length, fr})));
  let selected = "all";  // "all" | target index | "anim"
  let frameIndex = 0, playing = false, lastT = 0;
  const show = {shapes: true, skeleton: true, xray: false, obstacles: true};

  function darker(c, k) { return `rgb(${c[0] * k | 0},${c[1] * k | 0},${c[2] * k | 0})`; }

  function drawArm(posed, colors, accent, faded) {
    const alpha = faded ? 0.3 : 1.0;
    if (show.shapes)
      S.shapes.forEach((s, i) => mesh(s, posed.shapes[i], colors[i], alpha, {}));
    if (show.skeleton) {
      const col = darker(accent, 0.55), top = show.xray || !show.shapes;
      for (let i = 0; i + 1 < posed.skeleton.length; i++)
        seg(posed.skeleton[i], posed.skeleton[i + 1], col, faded ? 1.3 : 2.0, {dash: faded ? [6, 4] : null, top});
      const ax = 0.06 * radius;
      for (const j of posed.joints) {
        const o = j.slice(0, 3), z = j.slice(3, 6);
        seg(sub(o, mul(z, 0.5 * ax)), add(o, mul(z, ax)), "#222", 1.3, {top});   // joint axis through its origin
        dotMark(o, "#fff", 3.2, {edge: col, top});
      }
    }
  }

  function build() {
    items = [];
    B = basis();
    // Floor grid under the scene, drawn first and unsorted: it is a backdrop, not an object.
    const z0 = lo[2], step = radius > 1.5 ? 0.5 : 0.25;
    const gx0 = Math.floor(lo[0] / step) * step, gx1 = Math.ceil(hi[0] / step) * step;
    const gy0 = Math.floor(lo[1] / step) * step, gy1 = Math.ceil(hi[1] / step) * step;
    const grid = [];
    for (let x = gx0; x <= gx1 + 1e-9; x += step) grid.push([[x, gy0, z0], [x, gy1, z0]]);
    for (let y = gy0; y <= gy1 + 1e-9; y += step) grid.push([[gx0, y, z0], [gx1, y, z0]]);
    const under = items; items = [];
    for (const [a, b] of grid) seg(a, b, "rgba(120,125,135,0.35)", 1);
    const floor = items; items = under;

    if (show.obstacles)
      for (const o of S.obstacles) {
        mesh(o, o.pose, obstacleRGB, 0.2, {twoSided: true, stroke: "none"});
        for (const [a, b] of o.edges) seg(xf(o.pose, a), xf(o.pose, b), "rgba(60,75,95,0.6)", 1);
      }
    mesh(S.base, S.base.pose, rgb(S.base_color), 1.0, {});
    const L = Math.max(0.09 * radius, 0.12);   // world triad, clear of the first actuator on the origin
    seg([0, 0, 0], [L, 0, 0], "#d62728", 2.5); seg([0, 0, 0], [0, L, 0], "#2ca02c", 2.5);
    seg([0, 0, 0], [0, 0, L], "#1f77b4", 2.5);

    if (selected === "anim" && frames.length) {
      drawArm(frames[frameIndex].fr, neutralRGB, rgb(S.neutral_color), false);
    } else {
      S.configs.forEach((c, i) => {
        if (selected !== "all" && selected !== i) return;
        const t = S.targets[i];
        drawArm(c, shapeRGB[i], targetRGB[i], !t.reached);
        if (!t.reached) seg([c.tip[0][3], c.tip[1][3], c.tip[2][3]], t.position, t.color, 1.5, {dash: [2, 4]});
      });
    }
    const aLen = 0.13 * radius;
    S.targets.forEach((t, i) => {
      const dim = selected !== "all" && selected !== "anim" && selected !== i;
      const col = dim ? "rgba(150,150,150,0.8)" : t.color;
      arrow(t.position, t.axis, aLen, col);
      // A full pose: its x and y axes too, red and green like the world triad (the tool axis is z).
      if (t.frame)
        t.frame.slice(0, 2).forEach((a, k) => seg(t.position, add(t.position, mul(a, 0.7 * aLen)),
                                                  dim ? col : ["#d62728", "#2ca02c"][k], 2));
      // Targets on top of everything: the tool ends on its target and would otherwise hide the marker it meets.
      dotMark(t.position, col, 5.5, {shape: t.reached ? "o" : "x", label: t.label, top: true,
                                      labelColor: dim ? "#999" : darker(targetRGB[i], 0.7)});
    });
    return floor;
  }

  function render() {
    const dpr = window.devicePixelRatio || 1;
    const w = cv.clientWidth, h = cv.clientHeight;
    if (cv.width !== Math.round(w * dpr) || cv.height !== Math.round(h * dpr)) {
      cv.width = Math.round(w * dpr); cv.height = Math.round(h * dpr);
    }
    // On a wide window the scene is centred in the space right of the panel, which would otherwise hide part of it.
    const pr = $("panel").getBoundingClientRect().right;
    const free = w - pr > 0.4 * w ? w - pr : w;
    H = h; CX = w - free / 2; focal = 0.5 * Math.min(free, h) / Math.tan(FOV / 2);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const floor = build();
    ctx.lineJoin = "round"; ctx.lineCap = "round";
    for (const s of floor) line(s);
    items.sort((a, b) => b.depth - a.depth);              // far to near
    for (const it of items) {
      if (it.t === 0) {
        ctx.beginPath();
        ctx.moveTo(it.pts[0][0], it.pts[0][1]);
        for (let i = 1; i < it.pts.length; i++) ctx.lineTo(it.pts[i][0], it.pts[i][1]);
        ctx.closePath();
        ctx.fillStyle = it.fill; ctx.fill();
        if (it.stroke !== "none") { ctx.strokeStyle = it.stroke; ctx.lineWidth = it.lw; ctx.stroke(); }
      } else if (it.t === 1) {
        line(it);
      } else if (it.t === 2) {
        ctx.lineWidth = 1.4; ctx.strokeStyle = it.edge; ctx.fillStyle = it.color;
        const [x, y] = it.p, r = it.r;
        ctx.beginPath();
        if (it.shape === "x") {
          ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r);
          ctx.strokeStyle = it.color; ctx.lineWidth = 3; ctx.stroke();
        } else {
          ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
        }
        if (it.label) {
          // A white halo keeps the label legible over a module of its own colour.
          ctx.font = "bold 12px system-ui, sans-serif"; ctx.fillStyle = it.labelColor || "#222";
          ctx.strokeStyle = "rgba(255,255,255,0.9)"; ctx.lineWidth = 3;
          ctx.strokeText(it.label, x + r + 3, y - r - 2); ctx.fillText(it.label, x + r + 3, y - r - 2);
        }
      } else {
        ctx.beginPath(); ctx.moveTo(it.pts[0][0], it.pts[0][1]);
        ctx.lineTo(it.pts[1][0], it.pts[1][1]); ctx.lineTo(it.pts[2][0], it.pts[2][1]); ctx.closePath();
        ctx.fillStyle = it.fill; ctx.fill();
      }
    }
    // What was painted, kept on the canvas element: a page test (or a puzzled user, in the inspector) can see that
    // the viewer ran to the end and what it drew, which pixels alone do not say.
    const count = t => items.filter(it => it.t === t).length;
    cv.dataset.drawn = JSON.stringify({polygons: count(0), segments: count(1) + floor.length, markers: count(2),
                                       arrowheads: count(3), selected, view: [cam.yaw / deg, cam.pitch / deg]});
  }
  function line(s) {
    ctx.beginPath(); ctx.moveTo(s.a[0], s.a[1]); ctx.lineTo(s.b[0], s.b[1]);
    ctx.strokeStyle = s.color; ctx.lineWidth = s.lw; ctx.setLineDash(s.dash || []); ctx.stroke(); ctx.setLineDash([]);
  }
  let pending = false;
  function redraw() { if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; render(); }); } }

  // -- panel ---------------------------------------------------------------------------------------------------
  $("title").textContent = S.title;
  $("arr").textContent = S.arrangement;
  const st = $("stats");
  const span = (text, cls) => {
    const e = document.createElement("span");
    e.textContent = text;
    if (cls) e.className = cls;
    return e;
  };
  st.append(span(`cost ${S.cost.toFixed(3)} (${S.n_joints} joint${S.n_joints === 1 ? "" : "s"}, ` +
                 `${S.mass.toFixed(2)} kg) \u00b7 `),
            span(S.feasible ? "feasible" : "not feasible", S.feasible ? "good" : "bad"),
            span(` \u00b7 targets reached ${S.n_reached}/${S.n_targets}` +
                 (S.evaluators.length ? ` \u00b7 ${S.evaluators.join(" + ")}` : "")));
  const buttons = [];
  function button(text, value, color) {
    const b = document.createElement("button");
    b.textContent = text;
    if (color) b.style.borderLeft = `5px solid ${color}`;
    b.onclick = () => select(value);
    $("select").append(b);
    buttons.push([b, value]);
  }
  button("all", "all");
  S.targets.forEach((t, i) => button(t.label, i, t.color));
  function select(v) {
    selected = v;
    if (v !== "anim") stop();
    for (const [b, val] of buttons) b.classList.toggle("on", val === v);
    redraw();
  }
  const table = $("targets");
  S.targets.forEach((t, i) => {
    const tr = document.createElement("tr");
    tr.className = "t";
    tr.onclick = () => select(i);
    const cells = [null, t.label, t.reached ? "reached" : `not reached: ${t.failure}`,
                   `${(1000 * t.position_error).toFixed(1)} mm`, `${t.angle_error_deg.toFixed(1)}\u00b0`,
                   t.penetration > 0 ? `pen. ${(1000 * t.penetration).toFixed(1)} mm` : ""];
    cells.forEach((c, k) => {
      const td = document.createElement("td");
      if (k === 0) { const sw = span(""); sw.className = "sw"; sw.style.background = t.color; td.append(sw); }
      else td.textContent = c;
      if (k === 2) td.className = t.reached ? "good" : "bad";
      tr.append(td);
    });
    table.append(tr);
  });
  for (const name of Object.keys(VIEWS)) {
    const b = document.createElement("button");
    b.textContent = name;
    b.onclick = () => { resetView(name); redraw(); };
    $("views").append(b);
  }
  for (const key of ["shapes", "skeleton", "xray", "obstacles"])
    $("cb-" + key).onchange = e => { show[key] = e.target.checked; redraw(); };

  // -- animation -----------------------------------------------------------------------------------------------
  const slider = $("frame");
  function showFrame(k) {
    frameIndex = Math.max(0, Math.min(frames.length - 1, k));
    slider.value = frameIndex;
    const f = frames[frameIndex];
    $("framelabel").textContent = `${S.paths[f.path].label}  ${f.i + 1}/${f.n}`;
    redraw();
  }
  function stop() { playing = false; $("play").innerHTML = "&#9654; play"; }
  function tick(t) {
    if (!playing) return;
    if (t - lastT > 1000 / 30) {                // 30 frames/s: a path of 60 frames takes two seconds
      lastT = t;
      if (frameIndex + 1 >= frames.length) { stop(); return; }
      showFrame(frameIndex + 1);
    }
    requestAnimationFrame(tick);
  }
  function play() {
    if (!frames.length) return;
    if (playing) { stop(); return; }
    if (selected !== "anim") select("anim");
    if (frameIndex + 1 >= frames.length) frameIndex = 0;
    playing = true; $("play").innerHTML = "&#10073;&#10073; pause";
    showFrame(frameIndex);
    requestAnimationFrame(tick);
  }
  if (frames.length) {
    $("anim").style.display = "";
    slider.max = frames.length - 1;
    slider.oninput = () => { stop(); if (selected !== "anim") select("anim"); showFrame(+slider.value); };
    $("play").onclick = play;
    showFrame(0);
  }

  // -- mouse -----------------------------------------------------------------------------------------------------
  let drag = null;
  cv.addEventListener("contextmenu", e => e.preventDefault());
  cv.addEventListener("pointerdown", e => {
    drag = {x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey};
    cv.setPointerCapture(e.pointerId); cv.classList.add("drag");
  });
  cv.addEventListener("pointermove", e => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = cam.dist / focal, b = basis();
      cam.center = add(cam.center, add(mul(b.r, -dx * s), mul(b.u, dy * s)));
    } else {
      cam.yaw -= dx * 0.008;
      cam.pitch = Math.max(-PITCH_MAX, Math.min(PITCH_MAX, cam.pitch + dy * 0.008));
    }
    redraw();
  });
  const release = e => { drag = null; cv.classList.remove("drag"); };
  cv.addEventListener("pointerup", release);
  cv.addEventListener("pointercancel", release);
  cv.addEventListener("wheel", e => {
    e.preventDefault();
    const d = Math.max(0.05 * radius, Math.min(20 * radius, cam.dist * Math.exp(e.deltaY * 0.0012)));
    // Zoom about the point under the cursor (in the plane through the orbit centre), as CAD viewers do.
    const rect = cv.getBoundingClientRect(), b = basis(), s = cam.dist / focal;
    const off = add(mul(b.r, (e.clientX - rect.left - CX) * s), mul(b.u, -(e.clientY - rect.top - H / 2) * s));
    cam.center = add(cam.center, mul(off, 1 - d / cam.dist));
    cam.dist = d;
    redraw();
  }, {passive: false});
  cv.addEventListener("dblclick", () => { resetView(); redraw(); });
  window.addEventListener("keydown", e => {
    if (e.target.tagName === "INPUT") return;
    if (e.key === "a") select("all");
    else if (e.key >= "1" && e.key <= "9" && +e.key <= S.targets.length) select(+e.key - 1);
    else if (e.key === " " && frames.length) { e.preventDefault(); play(); }
  });
  window.addEventListener("resize", redraw);
  // A URL fragment picks the starting state, e.g. robot.html#T2, #frame=30 or #all&view=top: links that open on
  // the configuration under discussion, and headless screenshots of any of them (also &zoom=2&center=x,y,z).
  select("all");
  for (const part of location.hash.slice(1).split("&")) {
    const [k, v] = part.split("=");
    const m = /^T(\d+)$/.exec(k);
    if (m && +m[1] >= 1 && +m[1] <= S.targets.length) select(+m[1] - 1);
    else if (k === "frame" && frames.length) { select("anim"); showFrame(+v || 0); }
    else if (k === "view" && VIEWS[v]) resetView(v);
    else if (k === "zoom" && +v > 0) cam.dist /= +v;
    else if (k === "center" && v && v.split(",").length === 3) cam.center = v.split(",").map(Number);
  }
  // the first frame now, not on the next animation frame: headless dumps may come before any frame is scheduled
  render();
})();
