/* stereodist page: two linked canvas views, point and ruler measurements, a list with
 * CSV/JSON export, a camera panel, opening other pairs and a depth overlay. Plain
 * JavaScript, no build step, no framework, nothing from the network but this server.
 *
 * Coordinates. The API speaks left-picture pixels with pixel centres at whole numbers
 * (the top-left pixel is (0, 0) and covers [-0.5, 0.5]²). On a canvas the picture is
 * drawn with its left/top EDGE at (ox, oy) and `s` canvas (CSS) pixels per picture
 * pixel, so a picture position u measured from the picture's left edge (u = x + 0.5)
 * lies at canvas position ox + s·u. A click at canvas position px therefore hits
 * u = (px − ox)/s, and the pixel whose centre is nearest is x = Math.round(u − 0.5).
 * Both views (same-sized pictures) share one transform: zoom and pan are linked.
 */
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);

  // ---------- state ----------
  const S = {
    pair: null,               // the pair object of GET /api/pairs/{id}
    pairs: new Map(),         // id -> pair object, every pair opened in this session
    lists: new Map(),         // id -> entries (measurements of that pair)
    overrides: new Map(),     // id -> camera fields the user changed
    ranges: new Map(),        // id -> {min_disp_px, max_disp_px}: the disparities searched, px
    imgL: null, imgR: null, loaded: false,
    view: { s: 1, ox: 0, oy: 0 }, fitScale: 1, userMoved: false,
    mode: "point", rulerA: null,
    selected: null,           // id of the selected entry
    nextId: 1,
    depth: null, depthOn: false, depthOpacity: 0.6,
    busy: 0,
    generation: 0,            // bumped on every pair switch; stale answers are dropped
    remeasures: 0,            // bumped on every re-measure; an older one's answers are dropped
  };
  const CLICK_SLOP_PX = 4;    // a press that moves less than this is a click, else a drag

  // ---------- formatting: units on every number ----------
  function digitsFor(v) {
    const a = Math.abs(v);
    return a < 1 ? 4 : a < 10 ? 3 : a < 1000 ? 2 : 1;
  }
  function fmtLen(v, sigma) {
    if (v == null || !isFinite(v)) return "—";
    const d = digitsFor(v);
    let t = `${v.toFixed(d)} m`;
    if (sigma != null && isFinite(sigma)) {
      let ds = d;
      while (ds < 6 && sigma > 0 && Number(sigma.toFixed(ds)) === 0) ds++;
      t += ` ± ${sigma.toFixed(ds)} m`;
    }
    return t;
  }
  const fmtPx = (v, d = 2) => (v == null || !isFinite(v) ? "—" : `${v.toFixed(d)} px`);
  const fmtNum = (v, d) => (v == null || !isFinite(v) ? "—" : v.toFixed(d));
  function statusClass(st) {
    if (st === "ok") return "";
    if (st === "inconsistent" || st === "infinite") return "bad";
    return "warn";
  }
  const STATUS_COLOR = { "": "#22b14c", warn: "#f0a000", bad: "#ff3b3b" };

  // ---------- errors and busy ----------
  function showError(msg) {
    $("error-text").textContent = msg;
    $("error-banner").hidden = false;
  }
  function clearError() { $("error-banner").hidden = true; }
  $("error-close").addEventListener("click", clearError);

  function setBusy(delta, text) {
    S.busy += delta;
    if (text && delta > 0) $("busy-text").textContent = text;
    $("busy").hidden = S.busy <= 0;
    document.body.dataset.busy = S.busy > 0 ? "1" : "0";
  }

  async function api(method, url, body, text) {
    const opts = { method, headers: {} };
    if (body instanceof FormData) opts.body = body;
    else if (body !== undefined) {
      opts.body = JSON.stringify(body);
      opts.headers["Content-Type"] = "application/json";
    }
    setBusy(+1, text || "working…");
    try {
      let r;
      try { r = await fetch(url, opts); } catch (e) { throw new Error(`the server does not answer (${e.message})`); }
      const raw = await r.text();
      let j = null;
      try { j = raw ? JSON.parse(raw) : null; } catch (_) { j = null; }
      if (!r.ok) {
        const msg = j && typeof j.error === "string" ? j.error : `${r.status} ${r.statusText}${raw && !j ? ": " + raw.slice(0, 200) : ""}`;
        const e = new Error(msg);
        e.status = r.status;
        throw e;
      }
      if (j === null) throw new Error(`${url}: the answer is not JSON`);
      return j;
    } finally {
      setBusy(-1);
    }
  }

  // ---------- views ----------
  const canvases = { left: $("canvas-left"), right: $("canvas-right") };
  const dpr = () => window.devicePixelRatio || 1;

  function canvasSize() {
    const r = canvases.left.getBoundingClientRect();
    return { w: r.width, h: r.height };
  }
  function resizeCanvases() {
    for (const c of Object.values(canvases)) {
      const r = c.getBoundingClientRect();
      const w = Math.max(1, Math.round(r.width * dpr()));
      const h = Math.max(1, Math.round(r.height * dpr()));
      if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    }
  }
  function fitView() {
    if (!S.pair) return;
    const { w, h } = canvasSize();
    const s = Math.min(w / S.pair.width, h / S.pair.height);
    S.fitScale = s;
    S.view = { s, ox: (w - S.pair.width * s) / 2, oy: (h - S.pair.height * s) / 2 };
    S.userMoved = false;
    draw();
  }
  // picture pixel (centres at integers) -> canvas-local CSS px
  function imageToLocal(x, y) {
    const v = S.view;
    return { x: v.ox + v.s * (x + 0.5), y: v.oy + v.s * (y + 0.5) };
  }
  // canvas-local CSS px -> continuous picture coordinates (centres at integers)
  function localToImage(px, py) {
    const v = S.view;
    return { x: (px - v.ox) / v.s - 0.5, y: (py - v.oy) / v.s - 0.5 };
  }
  // the pixel whose centre is nearest: Math.round(u − 0.5) with u from the left edge
  function localToPixel(px, py) {
    const v = S.view;
    return { x: Math.round((px - v.ox) / v.s - 0.5), y: Math.round((py - v.oy) / v.s - 0.5) };
  }
  function zoomAbout(px, py, k) {
    const v = S.view;
    const s = Math.min(64, Math.max(S.fitScale / 4, v.s * k));
    const kk = s / v.s;
    S.view = { s, ox: px - (px - v.ox) * kk, oy: py - (py - v.oy) * kk };
    S.userMoved = true;
    draw();
  }

  function drawCross(ctx, p, color, num, opts = {}) {
    const r = opts.r || 11, gap = 3;
    ctx.save();
    ctx.lineCap = "round";
    for (const [w, c] of [[opts.selected ? 5 : 4, "rgba(0,0,0,0.8)"], [opts.selected ? 2.5 : 1.6, color]]) {
      ctx.strokeStyle = c;
      ctx.lineWidth = w;
      if (opts.dashed) ctx.setLineDash([3, 3]);
      ctx.beginPath();
      ctx.moveTo(p.x - r, p.y); ctx.lineTo(p.x - gap, p.y);
      ctx.moveTo(p.x + gap, p.y); ctx.lineTo(p.x + r, p.y);
      ctx.moveTo(p.x, p.y - r); ctx.lineTo(p.x, p.y - gap);
      ctx.moveTo(p.x, p.y + gap); ctx.lineTo(p.x, p.y + r);
      ctx.stroke();
    }
    if (num != null) {
      ctx.font = "bold 12px system-ui, sans-serif";
      ctx.lineWidth = 3;
      ctx.strokeStyle = "rgba(0,0,0,0.85)";
      ctx.strokeText(String(num), p.x + 6, p.y - 6);
      ctx.fillStyle = color;
      ctx.fillText(String(num), p.x + 6, p.y - 6);
    }
    ctx.restore();
  }
  function drawLine(ctx, a, b, color) {
    ctx.save();
    for (const [w, c] of [[4, "rgba(0,0,0,0.7)"], [1.6, color]]) {
      ctx.strokeStyle = c; ctx.lineWidth = w;
      ctx.beginPath(); ctx.moveTo(a.x, a.y); ctx.lineTo(b.x, b.y); ctx.stroke();
    }
    ctx.restore();
  }
  const entryStatus = (e) => e.kind === "point" ? e.m.status
    : (e.a.status === "ok" && e.b.status === "ok" ? "ok" : (statusClass(e.a.status) === "bad" || statusClass(e.b.status) === "bad" ? "inconsistent" : "ambiguous"));
  const rightPt = (m) => (m.x_right != null && m.y_right != null ? imageToLocal(m.x_right, m.y_right) : null);

  function draw() {
    resizeCanvases();
    const entries = currentList();
    for (const side of ["left", "right"]) {
      const c = canvases[side];
      const ctx = c.getContext("2d");
      ctx.setTransform(dpr(), 0, 0, dpr(), 0, 0);
      ctx.fillStyle = "#15191d";
      ctx.fillRect(0, 0, c.width, c.height);
      const img = side === "left" ? S.imgL : S.imgR;
      if (!S.loaded || !img || !S.pair) continue;
      const v = S.view, W = S.pair.width, H = S.pair.height;
      ctx.imageSmoothingEnabled = v.s < 2;
      ctx.drawImage(img, v.ox, v.oy, W * v.s, H * v.s);
      if (side === "left" && S.depthOn && S.depth && S.depth.pairId === S.pair.id) {
        ctx.globalAlpha = S.depthOpacity;
        ctx.drawImage(S.depth.canvas, v.ox, v.oy, W * v.s, H * v.s);
        ctx.globalAlpha = 1;
      }
      entries.forEach((e, i) => {
        const col = STATUS_COLOR[statusClass(entryStatus(e))];
        const sel = e.id === S.selected;
        if (e.kind === "point") {
          const p = side === "left" ? imageToLocal(e.m.x, e.m.y) : rightPt(e.m);
          if (p) drawCross(ctx, p, col, i + 1, { selected: sel });
        } else {
          const pa = side === "left" ? imageToLocal(e.a.x, e.a.y) : rightPt(e.a);
          const pb = side === "left" ? imageToLocal(e.b.x, e.b.y) : rightPt(e.b);
          if (pa && pb) drawLine(ctx, pa, pb, col);
          if (pa) drawCross(ctx, pa, col, `${i + 1}a`, { selected: sel, r: 8 });
          if (pb) drawCross(ctx, pb, col, `${i + 1}b`, { selected: sel, r: 8 });
        }
      });
      if (side === "left" && S.rulerA) drawCross(ctx, imageToLocal(S.rulerA.x, S.rulerA.y), "#4fc3ff", "1st", { dashed: true });
    }
    $("zoom").textContent = `${Math.round(S.view.s * 100)} %`;
    placeCallout();
  }

  // ---------- callout beside the selected point ----------
  function placeCallout() {
    const box = $("callout");
    const e = currentList().find((x) => x.id === S.selected);
    if (!e || !S.loaded) { box.hidden = true; return; }
    const m = e.kind === "point" ? e.m : e.b;
    const p = imageToLocal(m.x, m.y);
    const { w, h } = canvasSize();
    if (p.x < 0 || p.y < 0 || p.x > w || p.y > h) { box.hidden = true; return; }
    box.hidden = false;
    const bw = box.offsetWidth, bh = box.offsetHeight;
    let left = p.x + 16, top = p.y + 14;
    if (left + bw > w - 4) left = p.x - 16 - bw;
    if (top + bh > h - 4) top = p.y - 14 - bh;
    box.style.left = `${Math.max(4, left)}px`;
    box.style.top = `${Math.max(4, top)}px`;
  }
  function fillCallout(e) {
    const box = $("callout");
    box.textContent = "";
    if (!e) { box.hidden = true; return; }
    const add = (cls, text, testid) => {
      const d = document.createElement("div");
      d.className = cls;
      d.textContent = text;
      if (testid) d.dataset.testid = testid;
      box.appendChild(d);
      return d;
    };
    const st = entryStatus(e);
    box.className = `callout ${statusClass(st)}`;
    if (e.kind === "point") {
      const m = e.m;
      add("c-dist", m.distance_m != null ? fmtLen(m.distance_m, m.uncertainty_m) : "no distance", "callout-distance");
      add("c-range", `range ${fmtLen(m.range_m)}`, "callout-range");
      add("c-disp", `disparity ${fmtPx(m.disparity_px)}${m.disparity_sigma_px != null ? ` ± ${m.disparity_sigma_px.toFixed(3)} px` : ""}`, "callout-disparity");
      add("c-status", e.text || m.status, "callout-status");
    } else {
      add("c-dist", e.between ? `between ${fmtLen(e.between.between_m, e.between.between_sigma_m)}` : "between: —", "callout-between");
      add("c-range", `ends at ${fmtLen(e.a.distance_m)} and ${fmtLen(e.b.distance_m)}`, "callout-ends");
      const texts = [...new Set([e.ta, e.tb].filter(Boolean))];
      add("c-status", texts.join(" / "), "callout-status");
    }
    placeCallout();
  }

  // ---------- pointer handling: click vs drag, wheel zoom about the cursor ----------
  for (const side of ["left", "right"]) {
    const c = canvases[side];
    let press = null;
    const local = (ev) => { const r = c.getBoundingClientRect(); return { x: ev.clientX - r.left, y: ev.clientY - r.top }; };
    c.addEventListener("pointerdown", (ev) => {
      if (ev.button !== 0 || !S.loaded) return;
      c.setPointerCapture(ev.pointerId);
      press = { x: ev.clientX, y: ev.clientY, ox: S.view.ox, oy: S.view.oy, drag: false };
    });
    c.addEventListener("pointermove", (ev) => {
      if (press) {
        const dx = ev.clientX - press.x, dy = ev.clientY - press.y;
        if (!press.drag && Math.hypot(dx, dy) > CLICK_SLOP_PX) { press.drag = true; c.classList.add("panning"); }
        if (press.drag) {
          S.view.ox = press.ox + dx; S.view.oy = press.oy + dy; S.userMoved = true;
          draw();
        }
      }
      hover(side, local(ev));
    });
    const end = (ev, cancelled) => {
      if (!press) return;
      const wasDrag = press.drag;
      press = null;
      c.classList.remove("panning");
      if (!cancelled && !wasDrag) onClick(side, local(ev));
    };
    c.addEventListener("pointerup", (ev) => end(ev, false));
    c.addEventListener("pointercancel", (ev) => end(ev, true));
    c.addEventListener("pointerleave", () => { if (!press) $("hover").innerHTML = "&nbsp;"; });
    c.addEventListener("wheel", (ev) => {
      if (!S.loaded) return;
      ev.preventDefault();
      const unit = ev.deltaMode === 1 ? 16 : ev.deltaMode === 2 ? 400 : 1;
      const p = local(ev);
      zoomAbout(p.x, p.y, Math.exp(-ev.deltaY * unit * 0.0015));
    }, { passive: false });
    c.addEventListener("dblclick", (ev) => ev.preventDefault());
  }

  function hover(side, p) {
    if (!S.loaded) return;
    const q = localToPixel(p.x, p.y);
    const inside = q.x >= 0 && q.y >= 0 && q.x < S.pair.width && q.y < S.pair.height;
    if (!inside) { $("hover").innerHTML = "&nbsp;"; return; }
    let t = `${side} x ${q.x} px, y ${q.y} px`;
    if (side === "left" && S.depthOn && S.depth && S.depth.pairId === S.pair.id) {
      const z = S.depth.data[q.y * S.depth.w + q.x];
      t += isFinite(z) ? ` — depth ${fmtLen(z)}` : " — no depth here";
    }
    $("hover").textContent = t;
  }

  function onClick(side, p) {
    if (!S.loaded) return;
    if (side === "right") { setHint("clicks measure on the LEFT picture; the match is marked here on the right"); return; }
    const q = localToPixel(p.x, p.y);
    if (q.x < 0 || q.y < 0 || q.x >= S.pair.width || q.y >= S.pair.height) {
      setHint("that click was outside the picture"); return;
    }
    if (S.mode === "point") measurePoint(q);
    else if (!S.rulerA) { S.rulerA = q; setHint(`first end at (${q.x}, ${q.y}) px — click the second end (Esc: start again)`); draw(); }
    else { const a = S.rulerA; S.rulerA = null; measureRuler(a, q); }
  }
  function setHint(t) { $("mode-hint").textContent = t; }
  function defaultHint() {
    setHint(S.mode === "point" ? "click the left picture to measure a point"
      : "ruler: click the two ends of an object on the left picture");
  }

  // ---------- measuring ----------
  const currentList = () => (S.pair ? S.lists.get(S.pair.id) || [] : []);
  function cameraOverride() {
    const o = S.pair && S.overrides.get(S.pair.id);
    return o && Object.keys(o).length ? { ...o } : undefined;
  }
  // the search range of the pair shown, sent with every measure request
  const currentRange = () => S.ranges.get(S.pair.id);
  function measureBody(points, between) {
    const b = { points, between, curve: true, ...currentRange() };
    const cam = cameraOverride();
    if (cam) b.camera = cam;
    return b;
  }

  async function measurePoint(q) {
    clearError();
    const pair = S.pair, gen = S.generation;
    const id = S.nextId++;
    const label = `P${id}`;
    try {
      const r = await api("POST", `/api/pairs/${encodeURIComponent(pair.id)}/measure`, measureBody([{ x: q.x, y: q.y, label }], false), "measuring…");
      if (gen !== S.generation) return;
      const e = { id, kind: "point", label, m: r.measurements[0], text: r.status_text && r.status_text[0], curve: r.curves && r.curves[0] };
      S.lists.get(pair.id).push(e);
      if (r.camera) fillCamera(r.camera);
      select(id);
    } catch (err) {
      showError(err.message);
    }
  }

  async function measureRuler(a, b) {
    clearError();
    const pair = S.pair, gen = S.generation;
    const id = S.nextId++;
    const label = `R${id}`;
    defaultHint();
    try {
      const r = await api("POST", `/api/pairs/${encodeURIComponent(pair.id)}/measure`,
        measureBody([{ x: a.x, y: a.y, label: `${label} a` }, { x: b.x, y: b.y, label: `${label} b` }], true), "measuring…");
      if (gen !== S.generation) return;
      const e = {
        id, kind: "ruler", label, a: r.measurements[0], b: r.measurements[1],
        ta: r.status_text && r.status_text[0], tb: r.status_text && r.status_text[1],
        between: r.between, curve: r.curves && r.curves[1],
      };
      S.lists.get(pair.id).push(e);
      if (r.camera) fillCamera(r.camera);
      select(id);
    } catch (err) {
      showError(err.message);
      draw();
    }
  }

  // A camera or search-range change re-measures the whole list with the new values.
  async function remeasureAll() {
    const pair = S.pair, gen = S.generation, seq = ++S.remeasures;
    const current = () => gen === S.generation && seq === S.remeasures;
    const list = currentList();
    const points = list.filter((e) => e.kind === "point");
    const rulers = list.filter((e) => e.kind === "ruler");
    const jobs = [];
    if (points.length) {
      jobs.push(api("POST", `/api/pairs/${encodeURIComponent(pair.id)}/measure`,
        measureBody(points.map((e) => ({ x: e.m.x, y: e.m.y, label: e.label })), false), "re-measuring…").then((r) => {
        if (!current()) return;
        points.forEach((e, i) => { e.m = r.measurements[i]; e.text = r.status_text && r.status_text[i]; e.curve = r.curves && r.curves[i]; });
        if (r.camera) fillCamera(r.camera);
      }));
    }
    for (const e of rulers) {
      jobs.push(api("POST", `/api/pairs/${encodeURIComponent(pair.id)}/measure`,
        measureBody([{ x: e.a.x, y: e.a.y, label: `${e.label} a` }, { x: e.b.x, y: e.b.y, label: `${e.label} b` }], true), "re-measuring…").then((r) => {
        if (!current()) return;
        e.a = r.measurements[0]; e.b = r.measurements[1];
        e.ta = r.status_text && r.status_text[0]; e.tb = r.status_text && r.status_text[1];
        e.between = r.between; e.curve = r.curves && r.curves[1];
        if (r.camera) fillCamera(r.camera);
      }));
    }
    const results = await Promise.allSettled(jobs);
    const bad = results.find((x) => x.status === "rejected");
    if (bad && seq === S.remeasures) showError(bad.reason.message);
    if (current()) { renderList(); renderResult(); draw(); }
  }

  // ---------- the list ----------
  function select(id) {
    S.selected = id;
    renderList();
    renderResult();
    draw();
  }
  function setLabel(e, label) {
    e.label = label;
    if (e.kind === "point") e.m.label = label === "" ? null : label;
    else {
      e.a.label = label === "" ? null : `${label} a`;
      e.b.label = label === "" ? null : `${label} b`;
    }
  }
  function renderList() {
    const body = $("list-body");
    body.textContent = "";
    const list = currentList();
    $("list-count").textContent = String(list.length);
    list.forEach((e, i) => {
      const tr = document.createElement("tr");
      tr.dataset.testid = "measurement-row";
      tr.dataset.entryId = String(e.id);
      if (e.id === S.selected) tr.className = "selected";
      const td = () => tr.appendChild(document.createElement("td"));
      td().textContent = e.kind === "point" ? String(i + 1) : `${i + 1} ⟷`;
      const inp = document.createElement("input");
      inp.className = "label";
      inp.value = e.label;
      inp.dataset.testid = "row-label";
      inp.title = "label (editable)";
      inp.addEventListener("input", () => { setLabel(e, inp.value); });
      td().appendChild(inp);
      td().textContent = e.kind === "point" ? `(${e.m.x}, ${e.m.y}) px` : `(${e.a.x}, ${e.a.y}) – (${e.b.x}, ${e.b.y}) px`;
      const dist = td();
      dist.dataset.testid = "row-distance";
      if (e.kind === "point") dist.textContent = e.m.distance_m != null ? fmtLen(e.m.distance_m, e.m.uncertainty_m) : "—";
      else dist.textContent = e.between ? `size ${fmtLen(e.between.between_m, e.between.between_sigma_m)}` : "—";
      td().textContent = e.kind === "point" ? fmtLen(e.m.range_m) : `${fmtLen(e.a.range_m)} / ${fmtLen(e.b.range_m)}`;
      const st = entryStatus(e);
      const stc = td();
      const dot = document.createElement("span");
      dot.className = `dot ${statusClass(st)}`;
      stc.appendChild(dot);
      stc.appendChild(document.createTextNode(e.kind === "point" ? e.m.status : `${e.a.status} / ${e.b.status}`));
      stc.title = e.kind === "point" ? (e.text || "") : [e.ta, e.tb].join(" / ");
      const del = document.createElement("button");
      del.type = "button";
      del.className = "del";
      del.textContent = "×";
      del.title = "delete this measurement";
      del.dataset.testid = "row-delete";
      del.addEventListener("click", (ev) => {
        ev.stopPropagation();
        const l = currentList();
        l.splice(l.indexOf(e), 1);
        if (S.selected === e.id) S.selected = l.length ? l[l.length - 1].id : null;
        renderList(); renderResult(); draw();
      });
      td().appendChild(del);
      tr.addEventListener("click", (ev) => { if (ev.target.tagName !== "INPUT" && ev.target.tagName !== "BUTTON") select(e.id); });
      body.appendChild(tr);
    });
  }
  $("clear-list").addEventListener("click", () => {
    if (!S.pair) return;
    S.lists.set(S.pair.id, []);
    S.selected = null;
    renderList(); renderResult(); draw();
  });

  // ---------- the result panel ----------
  function renderResult() {
    const e = currentList().find((x) => x.id === S.selected);
    $("result-empty").hidden = !!e;
    $("result").hidden = !e;
    fillCallout(e);
    if (!e) return;
    const m = e.kind === "point" ? e.m : e.b;
    const st = entryStatus(e);
    const rs = $("result-status");
    rs.className = `result-status ${statusClass(st)}`;
    rs.textContent = e.kind === "point" ? (e.text || m.status) : [...new Set([e.ta, e.tb].filter(Boolean))].join(" / ");
    $("result-ruler").hidden = e.kind !== "ruler";
    if (e.kind === "ruler") {
      $("result-between").textContent = e.between ? `size ${fmtLen(e.between.between_m, e.between.between_sigma_m)}` : "size —";
      $("result-ends").textContent = `3-D distance between (${e.a.x}, ${e.a.y}) px at ${fmtLen(e.a.distance_m, e.a.uncertainty_m)} and (${e.b.x}, ${e.b.y}) px at ${fmtLen(e.b.distance_m, e.b.uncertainty_m)}`;
    }
    $("result-distance").hidden = e.kind === "ruler";
    $("result-distance").textContent = m.distance_m != null ? `${fmtLen(m.distance_m, m.uncertainty_m)}` : "no distance";
    $("result-distance").title = "depth along the left camera's optical axis, ± one standard deviation";
    $("result-range").textContent = fmtLen(m.range_m);
    $("result-disparity").textContent = `${fmtPx(m.disparity_px)}${m.disparity_sigma_px != null ? ` ± ${m.disparity_sigma_px.toFixed(3)} px` : ""}`;
    $("result-left").textContent = `(${m.x}, ${m.y}) px`;
    $("result-right").textContent = m.x_right != null ? `(${fmtNum(m.x_right, 2)}, ${fmtNum(m.y_right, 2)}) px` : "—";
    $("result-voff").textContent = fmtPx(m.vertical_offset_px, 1);
    $("result-xyz").textContent = m.point_m ? `${m.point_m.map((v) => v.toFixed(3)).join(", ")} m` : "—";
    $("result-conf").textContent = `${fmtNum(m.confidence, 2)} (0 to 1)`;
    $("result-window").textContent = `${m.window} × ${m.window} px`;
    $("result-method").textContent = m.method + (m.note ? ` — ${m.note}` : "");
    drawPatch($("patch-left"), S.imgL, m.x, m.y, m.window);
    drawPatch($("patch-right"), S.imgR, m.x_right, m.y_right, m.window);
    drawChart($("cost-chart"), e.curve, m.disparity_px);
  }

  function drawPatch(c, img, x, y, win) {
    const ctx = c.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#000";
    ctx.fillRect(0, 0, c.width, c.height);
    if (!img || x == null || y == null) {
      ctx.fillStyle = "#aaa"; ctx.font = "12px sans-serif"; ctx.fillText("no match", 10, 20); return;
    }
    const w = Math.max(3, win || 15);
    const R = Math.max(15, Math.round(w * 1.8));     // picture pixels shown
    const k = c.width / R;
    ctx.imageSmoothingEnabled = false;
    // source rect in edge coordinates: the pixel centre x is at x + 0.5
    ctx.drawImage(img, x + 0.5 - R / 2, y + 0.5 - R / 2, R, R, 0, 0, c.width, c.height);
    const half = (w * k) / 2, cx = c.width / 2, cy = c.height / 2;
    ctx.strokeStyle = "#ffd23f"; ctx.lineWidth = 1.5;
    ctx.strokeRect(cx - half, cy - half, 2 * half, 2 * half);
    ctx.strokeStyle = "#ff3b3b"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(cx - 6, cy); ctx.lineTo(cx + 6, cy); ctx.moveTo(cx, cy - 6); ctx.lineTo(cx, cy + 6); ctx.stroke();
  }

  function drawChart(c, curve, chosen) {
    const ctx = c.getContext("2d");
    const W = c.width, H = c.height, L = 38, R = 8, T = 8, B = 24;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, W, H);
    ctx.font = "10px system-ui, sans-serif"; ctx.fillStyle = "#66707a";
    if (!curve || !curve.cost || !curve.cost.length) { ctx.fillText("no cost curve for this point", L, H / 2); return; }
    const cost = curve.cost, d0 = curve.min_disp_px, n = cost.length;
    const fin = cost.filter((v) => v != null && isFinite(v));
    if (!fin.length) { ctx.fillText("no finite cost", L, H / 2); return; }
    let lo = Math.min(...fin), hi = Math.max(...fin);
    if (hi - lo < 1e-9) { hi = lo + 1; }
    const X = (d) => L + ((d - d0) / Math.max(1, n - 1)) * (W - L - R);
    const Y = (v) => T + (1 - (v - lo) / (hi - lo)) * (H - T - B);
    ctx.strokeStyle = "#d5dbe0"; ctx.strokeRect(L, T, W - L - R, H - T - B);
    ctx.strokeStyle = "#1f5fbf"; ctx.lineWidth = 1.3; ctx.beginPath();
    let pen = false;
    cost.forEach((v, i) => {
      if (v == null || !isFinite(v)) { pen = false; return; }
      if (pen) ctx.lineTo(X(d0 + i), Y(v)); else ctx.moveTo(X(d0 + i), Y(v));
      pen = true;
    });
    ctx.stroke();
    // the chosen minimum
    let imin = 0;
    cost.forEach((v, i) => { if (isFinite(v) && v < cost[imin]) imin = i; });
    const dsel = chosen != null && isFinite(chosen) ? chosen : d0 + imin;
    ctx.strokeStyle = "#c0262d"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(X(dsel), T); ctx.lineTo(X(dsel), H - B); ctx.stroke();
    ctx.fillStyle = "#c0262d";
    ctx.beginPath(); ctx.arc(X(d0 + imin), Y(cost[imin]), 3, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = "#66707a";
    const xs = X(dsel);
    if (xs - L > 60) ctx.fillText(`${d0} px`, L - 4, H - B + 12);
    ctx.textAlign = "right";
    if (W - R - xs > 60) ctx.fillText(`${d0 + n - 1} px`, W - R, H - B + 12);
    ctx.textAlign = "center";
    ctx.fillText("disparity", (L + W - R) / 2, H - 3);
    ctx.fillStyle = "#c0262d";
    ctx.fillText(`${dsel.toFixed(2)} px`, Math.min(W - R - 24, Math.max(L + 24, X(dsel))), H - B + 12);
    ctx.textAlign = "right"; ctx.fillStyle = "#66707a";
    ctx.fillText(hi.toPrecision(2), L - 3, T + 8);
    ctx.fillText(lo.toPrecision(2), L - 3, H - B);
    ctx.save(); ctx.translate(10, (T + H - B) / 2); ctx.rotate(-Math.PI / 2); ctx.textAlign = "center"; ctx.fillText("cost", 0, 0); ctx.restore();
    ctx.textAlign = "left";
  }

  // ---------- export: the CLI's CSV columns, the API's JSON objects ----------
  const CSV_HEADER = "x,y,label,status,x_right,y_right,vertical_offset_px,disparity_px,disparity_sigma_px,distance_m,uncertainty_m,range_m,X_m,Y_m,Z_m,confidence,window,method,camera_source,note";
  const csvText = (s) => (s == null ? "" : /[",\n]/.test(s) ? `"${String(s).replace(/"/g, '""')}"` : String(s));
  const csvNum = (v) => (v == null ? "" : String(v));
  function csvRow(m) {
    const p = m.point_m;
    return [csvNum(m.x), csvNum(m.y), csvText(m.label), m.status, csvNum(m.x_right), csvNum(m.y_right),
      csvNum(m.vertical_offset_px), csvNum(m.disparity_px), csvNum(m.disparity_sigma_px), csvNum(m.distance_m),
      csvNum(m.uncertainty_m), csvNum(m.range_m), csvNum(p && p[0]), csvNum(p && p[1]), csvNum(p && p[2]),
      m.confidence.toFixed(3), csvNum(m.window), m.method, csvText(m.camera_source), csvText(m.note)].join(",");
  }
  // A ruler gives its two points' rows followed by the CLI's `# between_m,…` line.
  function exportCSV() {
    const lines = [CSV_HEADER];
    for (const e of currentList()) {
      if (e.kind === "point") lines.push(csvRow(e.m));
      else {
        lines.push(csvRow(e.a), csvRow(e.b));
        if (e.between) lines.push(`# between_m,${e.between.between_m},between_sigma_m,${e.between.between_sigma_m}`);
      }
    }
    return lines.join("\n") + "\n";
  }
  // The measurement objects as the API returned them (with edited labels); a ruler's two
  // points are followed by its {between_m, between_sigma_m} object, as `measure --between`.
  function exportJSONValue() {
    const out = [];
    for (const e of currentList()) {
      if (e.kind === "point") out.push(e.m);
      else { out.push(e.a, e.b); if (e.between) out.push(e.between); }
    }
    return out;
  }
  const exportJSON = () => JSON.stringify(exportJSONValue(), null, 2) + "\n";
  function download(name, text, type) {
    const url = URL.createObjectURL(new Blob([text], { type }));
    const a = document.createElement("a");
    a.href = url; a.download = name;
    document.body.appendChild(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 5000);
  }
  const baseName = () => `stereodist-${(S.pair ? S.pair.name : "pair").replace(/[^A-Za-z0-9._-]+/g, "_").replace(/^_+|_+$/g, "") || "pair"}`;
  $("export-csv").addEventListener("click", () => download(`${baseName()}.csv`, exportCSV(), "text/csv"));
  $("export-json").addEventListener("click", () => download(`${baseName()}.json`, exportJSON(), "application/json"));

  // ---------- camera panel ----------
  const CAM_FIELDS = ["baseline_m", "hfov_deg", "focal_px", "cx_left_px", "cx_right_px", "cy_px"];
  const camInput = (k) => $(`cam-${k}`);
  const focalFromHfov = (deg) => S.pair.width / (2 * Math.tan((deg * Math.PI) / 360));
  const hfovFromFocal = (f) => (360 / Math.PI) * Math.atan(S.pair.width / (2 * f));
  const show = (v) => (v == null || !isFinite(v) ? "" : String(Number(v.toPrecision(8))));
  function fillCamera(cam) {
    for (const k of CAM_FIELDS) {
      const el = camInput(k);
      if (document.activeElement !== el && cam[k] != null) el.value = show(cam[k]);
    }
    $("camera-source").textContent = cam.source ? `from: ${cam.source}` : "";
    markEdited();
  }
  function markEdited() {
    const o = (S.pair && S.overrides.get(S.pair.id)) || {};
    for (const k of CAM_FIELDS) camInput(k).classList.toggle("edited", k in o);
    const changed = [...Object.keys(o), ...rangeChanged()];
    for (const k of RANGE_FIELDS) camInput(k).classList.toggle("edited", changed.includes(k));
    $("camera-edited").textContent = changed.length ? `changed here: ${changed.join(", ")}` : "the pair's own values";
  }
  for (const k of CAM_FIELDS) {
    camInput(k).addEventListener("change", () => {
      if (!S.pair) return;
      const el = camInput(k);
      const v = Number(el.value);
      const o = S.overrides.get(S.pair.id);
      const bad = el.value.trim() === "" || !isFinite(v)
        || ((k === "baseline_m" || k === "focal_px") && v <= 0) || (k === "hfov_deg" && (v <= 0 || v >= 180));
      if (bad) {
        showError(`camera: ${k} must be ${k === "hfov_deg" ? "between 0° and 180°" : k === "baseline_m" || k === "focal_px" ? "a positive number" : "a number"} (got '${el.value}')`);
        el.value = show(o[k] != null ? o[k] : S.pair.camera[k]);
        return;
      }
      clearError();
      o[k] = v;
      // the field of view and the focal length are one constant: keep the other in step
      if (k === "hfov_deg") { delete o.focal_px; camInput("focal_px").value = show(focalFromHfov(v)); }
      if (k === "focal_px") { delete o.hfov_deg; camInput("hfov_deg").value = show(hfovFromFocal(v)); }
      if (Math.abs(v - S.pair.camera[k]) <= 1e-9 * Math.max(1, Math.abs(v))) delete o[k];
      markEdited();
      remeasureAll();
    });
  }
  $("camera-reset").addEventListener("click", () => {
    if (!S.pair) return;
    clearError();
    S.overrides.set(S.pair.id, {});
    S.ranges.set(S.pair.id, pairRange(S.pair));
    fillRange();
    fillCamera(S.pair.camera);
    remeasureAll();
  });

  // ---------- the disparity search range (whole pixels; the server checks min < max) ----------
  const RANGE_FIELDS = ["min_disp_px", "max_disp_px"];
  const pairRange = (p) => ({ min_disp_px: p.min_disp_px, max_disp_px: p.max_disp_px });
  const rangeChanged = () => (S.pair && S.ranges.has(S.pair.id)
    ? RANGE_FIELDS.filter((k) => currentRange()[k] !== S.pair[k]) : []);
  function fillRange() {
    const r = currentRange();
    for (const k of RANGE_FIELDS) camInput(k).value = r[k] == null ? "" : String(r[k]);
    markEdited();
  }
  for (const k of RANGE_FIELDS) {
    camInput(k).addEventListener("change", () => {
      if (!S.pair) return;
      const el = camInput(k);
      const v = Number(el.value);
      const r = currentRange();
      if (el.value.trim() === "" || !Number.isInteger(v)) {
        showError(`disparity search: ${k} must be a whole number of px (got '${el.value}')`);
        el.value = String(r[k]);
        return;
      }
      clearError();
      // a range the server refuses (min ≥ max, beyond the picture) stays shown with its error
      r[k] = v;
      markEdited();
      remeasureAll();
    });
  }

  // ---------- opening pairs ----------
  function loadImage(url, what) {
    return new Promise((resolve, reject) => {
      const img = new Image();
      img.onload = () => resolve(img);
      img.onerror = () => reject(new Error(`could not load the ${what} picture (${url})`));
      img.src = url;
    });
  }
  async function openPair(pair) {
    const gen = ++S.generation;
    S.pair = pair;
    S.pairs.set(pair.id, pair);
    if (!S.lists.has(pair.id)) S.lists.set(pair.id, []);
    if (!S.overrides.has(pair.id)) S.overrides.set(pair.id, {});
    S.loaded = false; S.rulerA = null;
    const l = currentList();
    S.selected = l.length ? l[l.length - 1].id : null;
    $("pair-name").textContent = `${pair.name} — ${pair.width} × ${pair.height} px`;
    const sel = $("pair-select");
    sel.textContent = "";
    for (const p of S.pairs.values()) {
      const o = document.createElement("option");
      o.value = p.id; o.textContent = `${p.id}: ${p.name}`;
      sel.appendChild(o);
    }
    sel.value = pair.id;
    const notes = pair.notes || [];
    $("notes").hidden = !notes.length;
    $("notes").textContent = notes.join(" · ");
    if (!S.ranges.has(pair.id)) S.ranges.set(pair.id, pairRange(pair));
    fillRange();
    fillCamera(pair.camera);
    const ov = S.overrides.get(pair.id);
    for (const k of Object.keys(ov)) camInput(k).value = show(ov[k]);
    if (S.depthOn) { S.depthOn = false; $("depth-toggle").checked = false; $("colorbar").hidden = true; }
    defaultHint();
    renderList(); renderResult(); draw();
    setBusy(+1, "loading pictures…");
    try {
      const [a, b] = await Promise.all([loadImage(pair.left_url, "left"), loadImage(pair.right_url, "right")]);
      if (gen !== S.generation) return;
      S.imgL = a; S.imgR = b; S.loaded = true;
      sizeViews();
      fitView();
      renderResult();
      document.body.dataset.pair = pair.id;
    } catch (err) {
      showError(err.message);
    } finally {
      setBusy(-1);
    }
  }
  // back to a pair opened before: ask the server again (it keeps only a few uploads)
  $("pair-select").addEventListener("change", async () => {
    const id = $("pair-select").value;
    if (S.pair && id === S.pair.id) return;
    clearError();
    try {
      const p = await api("GET", `/api/pairs/${encodeURIComponent(id)}`, undefined, "opening…");
      await openPair(p);
    } catch (err) {
      showError(err.message);
      if (err.status === 404) { S.pairs.delete(id); S.lists.delete(id); }
      if (S.pair) openPair(S.pair);
    }
  });

  // which of two files is the left one: by name (left/right, L/R, im0/im1), else the order given
  function orderPair(files) {
    const score = (n) => {
      n = n.toLowerCase();
      if (/(^|[^a-z])(left|links)([^a-z]|$)|_l\.|-l\.|^l[._-]|im0|view0|_0\./.test(n)) return -1;
      if (/(^|[^a-z])(right|rechts)([^a-z]|$)|_r\.|-r\.|^r[._-]|im1|view1|_1\./.test(n)) return 1;
      return 0;
    };
    const [a, b] = files;
    return score(a.name) > score(b.name) ? [b, a] : [a, b];
  }
  // text fields of the "open another pair" form, sent under these names (blank: not sent)
  const UPLOAD_FIELDS = ["baseline_m", "hfov_deg", "focal_px", "convergence_deg"];
  async function openFiles(fileList) {
    const files = Array.from(fileList || []);
    if (!files.length) return;
    clearError();
    const fd = new FormData();
    if (files.length === 1) {
      fd.append("photo", files[0], files[0].name);
      const layout = $("layout").value;
      if (layout) fd.append("layout", layout);
    } else if (files.length === 2) {
      const [l, r] = orderPair(files);
      fd.append("left", l, l.name);
      fd.append("right", r, r.name);
    } else {
      showError(`choose two pictures (left and right) or one stereo picture, not ${files.length} files`);
      return;
    }
    // the camera constants for the new pair, where given (blank: from the files)
    for (const k of UPLOAD_FIELDS) {
      const el = $(`up-${k}`);
      el.classList.remove("attention");
      if (el.value.trim() !== "") fd.append(k, el.value.trim());
    }
    if ($("up-align").checked) fd.append("align", "true");
    try {
      const pair = await api("POST", "/api/pairs", fd, "uploading…");
      await openPair(pair);
    } catch (err) {
      showError(err.message);
      // point at the field the server asks for
      for (const k of UPLOAD_FIELDS) {
        if (err.message.includes(k)) $(`up-${k}`).classList.add("attention");
      }
    }
  }
  for (const id of ["file-input", "file-input-2"]) {
    $(id).addEventListener("change", (ev) => {
      const files = ev.target.files;
      openFiles(files).finally(() => { ev.target.value = ""; });
    });
  }
  // the field of view and the focal length of a new pair: one or the other
  $("up-hfov_deg").addEventListener("input", () => { if ($("up-hfov_deg").value) $("up-focal_px").value = ""; });
  $("up-focal_px").addEventListener("input", () => { if ($("up-focal_px").value) $("up-hfov_deg").value = ""; });
  // drag and drop anywhere on the page
  let dragDepth = 0;
  const hasFiles = (ev) => ev.dataTransfer && Array.from(ev.dataTransfer.types || []).includes("Files");
  window.addEventListener("dragenter", (ev) => { if (!hasFiles(ev)) return; ev.preventDefault(); dragDepth++; $("drop-overlay").hidden = false; });
  window.addEventListener("dragover", (ev) => { if (!hasFiles(ev)) return; ev.preventDefault(); ev.dataTransfer.dropEffect = "copy"; });
  window.addEventListener("dragleave", () => { dragDepth = Math.max(0, dragDepth - 1); if (!dragDepth) $("drop-overlay").hidden = true; });
  window.addEventListener("drop", (ev) => {
    if (!hasFiles(ev)) return;
    ev.preventDefault();
    dragDepth = 0; $("drop-overlay").hidden = true;
    openFiles(ev.dataTransfer.files);
  });

  // ---------- depth overlay ----------
  function turbo(t) {
    t = Math.min(1, Math.max(0, t));
    const r = 0.13572138 + t * (4.6153926 + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    const g = 0.09140261 + t * (2.19418839 + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    const b = 0.1066733 + t * (12.64194608 + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    const c = (v) => Math.round(255 * Math.min(1, Math.max(0, v)));
    return [c(r), c(g), c(b)];
  }
  // colour by 1/Z: near red, far blue (as `depth_color.png`)
  const depthT = (z, d) => (1 / z - 1 / d.max) / (1 / d.min - 1 / d.max || 1);
  async function loadDepth() {
    const pair = S.pair, gen = S.generation;
    const info = await api("GET", `/api/pairs/${encodeURIComponent(pair.id)}/depth`, undefined, "computing the depth map…");
    setBusy(+1, "loading the depth map…");
    let buf;
    try {
      const r = await fetch(info.data_url);
      if (!r.ok) {
        let msg = `${r.status} ${r.statusText}`;
        try { const j = await r.json(); if (j && j.error) msg = j.error; } catch (_) { /* not JSON */ }
        throw new Error(msg);
      }
      buf = await r.arrayBuffer();
    } finally { setBusy(-1); }
    const n = info.width * info.height;
    if (buf.byteLength !== 4 * n) throw new Error(`depth map: expected ${4 * n} bytes, got ${buf.byteLength}`);
    const dv = new DataView(buf);
    const data = new Float32Array(n);
    for (let i = 0; i < n; i++) data[i] = dv.getFloat32(4 * i, true);
    let min = info.min_m, max = info.max_m;
    if (!(min > 0) || !(max > min)) {
      min = Infinity; max = -Infinity;
      for (const z of data) if (isFinite(z) && z > 0) { if (z < min) min = z; if (z > max) max = z; }
    }
    const d = { pairId: pair.id, w: info.width, h: info.height, min, max, data, valid: info.valid_share };
    const c = document.createElement("canvas");
    c.width = d.w; c.height = d.h;
    const ctx = c.getContext("2d");
    const im = ctx.createImageData(d.w, d.h);
    for (let i = 0; i < n; i++) {
      const z = data[i];
      if (!(isFinite(z) && z > 0)) continue;   // stays transparent
      const [r, g, b] = turbo(depthT(z, d));
      im.data[4 * i] = r; im.data[4 * i + 1] = g; im.data[4 * i + 2] = b; im.data[4 * i + 3] = 255;
    }
    ctx.putImageData(im, 0, 0);
    d.canvas = c;
    if (gen !== S.generation) return null;
    return d;
  }
  function drawColorbar(d) {
    const c = $("colorbar-canvas"), ctx = c.getContext("2d");
    for (let x = 0; x < c.width; x++) {
      const [r, g, b] = turbo(x / (c.width - 1));
      ctx.fillStyle = `rgb(${r},${g},${b})`;
      ctx.fillRect(x, 0, 1, c.height);
    }
    $("cb-far").textContent = `far ${fmtLen(d.max)}`;
    $("cb-near").textContent = `${fmtLen(d.min)} near`;
    $("colorbar").title = `depth along the optical axis, coloured by 1/Z; ${d.valid != null ? Math.round(d.valid * 100) + " % of the pixels have a depth" : ""}`;
  }
  $("depth-toggle").addEventListener("change", async (ev) => {
    const on = ev.target.checked;
    S.depthOn = on;
    $("colorbar").hidden = true;
    if (on && (!S.depth || S.depth.pairId !== S.pair.id)) {
      clearError();
      try {
        const d = await loadDepth();
        if (!d) return;
        S.depth = d;
      } catch (err) {
        showError(`depth map: ${err.message}`);
        S.depthOn = false; ev.target.checked = false;
        return;
      }
    }
    if (S.depthOn && S.depth) { drawColorbar(S.depth); $("colorbar").hidden = false; }
    draw();
  });
  $("depth-opacity").addEventListener("input", (ev) => {
    S.depthOpacity = Number(ev.target.value) / 100;
    $("depth-opacity-val").textContent = `${ev.target.value} %`;
    draw();
  });

  // ---------- toolbar ----------
  function setMode(mode) {
    S.mode = mode; S.rulerA = null;
    $("mode-point").classList.toggle("active", mode === "point");
    $("mode-ruler").classList.toggle("active", mode === "ruler");
    defaultHint();
    draw();
  }
  // Escape drops a ruler's first end (and nothing else: it is not a shortcut for anything).
  document.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape" && S.rulerA) { S.rulerA = null; defaultHint(); draw(); }
  });
  $("mode-point").addEventListener("click", () => setMode("point"));
  $("mode-ruler").addEventListener("click", () => setMode("ruler"));
  $("reset-view").addEventListener("click", fitView);
  const zoomCentre = (k) => { const { w, h } = canvasSize(); zoomAbout(w / 2, h / 2, k); };
  $("zoom-in").addEventListener("click", () => zoomCentre(1.5));
  $("zoom-out").addEventListener("click", () => zoomCentre(1 / 1.5));
  // the views' height follows the pictures' shape (within the window)
  function sizeViews() {
    const el = $("views");
    if (!S.pair) return;
    const w = el.getBoundingClientRect().width;
    const want = ((w - 6) / 2) * (S.pair.height / S.pair.width) + 2;
    const h = Math.round(Math.min(window.innerHeight - 150, Math.max(320, want)));
    if (el.style.height !== `${h}px`) el.style.height = `${h}px`;
  }
  // (deferred to the next frame: changing the height inside the observer would loop)
  let resizeQueued = false;
  new ResizeObserver(() => {
    if (resizeQueued) return;
    resizeQueued = true;
    requestAnimationFrame(() => {
      resizeQueued = false;
      sizeViews();
      if (S.loaded && !S.userMoved) fitView(); else draw();
    });
  }).observe($("views"));

  // ---------- a small hook for tests and the console ----------
  function toClient(side, x, y) {
    const r = canvases[side].getBoundingClientRect();
    const p = imageToLocal(x, y);
    return { x: r.left + p.x, y: r.top + p.y };
  }
  window.stereodist = {
    /** viewport (client) position of the centre of left-picture pixel (x, y) */
    imageToClient: (x, y) => toClient("left", x, y),
    /** the same for the right picture */
    rightImageToClient: (x, y) => toClient("right", x, y),
    /** continuous left-picture coordinates (pixel centres at integers) of a viewport position */
    clientToImage: (cx, cy) => { const r = canvases.left.getBoundingClientRect(); return localToImage(cx - r.left, cy - r.top); },
    view: () => ({ ...S.view }),
    pair: () => S.pair,
    loaded: () => S.loaded,
    busy: () => S.busy,
    entries: () => currentList(),
    exportCSV, exportJSON: exportJSONValue,
  };

  // ---------- start: the pair the server was started with ----------
  setBusy(0);
  api("GET", "/api/pairs/0", undefined, "loading…").then(openPair).catch((err) => {
    $("pair-name").textContent = "no pair";
    showError(err.message);
  });
})();
