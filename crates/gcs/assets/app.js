// lidarnav ground station page: plain canvas 2D, no framework, no network but its own server.
// Nothing here moves the rover by itself: only the Start/resume and Upload buttons send
// commands that do, and only when clicked.
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  let token = params.get("token") || sessionStorage.getItem("lidarnav-token") || "";
  if (token) sessionStorage.setItem("lidarnav-token", token);

  // ---- state received from the rover ----
  const S = {
    t: 0, state: "connecting", reason: null, pose: null, heading: null, speed: 0, command: 0, truePose: null,
    waypoints: [], current: 0, plan: [], sensors: [], events: [], trail: [],
    occupied: 0, points: new Float32Array(0),
    cfg: { voxel_size_m: 0.1, height_range_m: [-0.5, 2.0], area: [[-500, -500], [500, 500]], max_waypoints: 200 },
  };
  let draft = []; // the operator's mission being edited: [[x, y], ...]

  // stats for the browser test and the benchmarks
  const stats = window.gcsStats = {
    messages: 0, bytes: 0, snapshots: 0, connects: 0, t0: performance.now(),
    frames: 0, drawMs: [], rafGaps: [], voxels: 0,
  };

  // ---- the map: voxel columns drawn into tiles of one pixel per column ----
  const TILE = 128;
  const tiles = new Map(); // "ti,tj" -> {canvas, ctx, img, dirty}
  const columns = new Map(); // column key -> array of k (heights) of its occupied voxels
  const colKey = (i, j) => (i + 32768) * 65536 + (j + 32768);
  function colour(k) {
    const s = S.cfg.voxel_size_m, [lo, hi] = S.cfg.height_range_m;
    let t = ((k + 0.5) * s - lo) / (hi - lo);
    t = Math.max(0, Math.min(1, t));
    // blue -> cyan -> green -> yellow -> red
    const stops = [[40, 70, 200], [30, 190, 220], [60, 200, 80], [240, 220, 40], [230, 50, 40]];
    const x = t * (stops.length - 1), a = Math.min(stops.length - 2, Math.floor(x)), f = x - a;
    return stops[a].map((c, n) => Math.round(c + (stops[a + 1][n] - c) * f));
  }
  function tileFor(i, j, create) {
    const ti = Math.floor(i / TILE), tj = Math.floor(j / TILE), key = ti + "," + tj;
    let tl = tiles.get(key);
    if (!tl && create) {
      const canvas = document.createElement("canvas");
      canvas.width = TILE; canvas.height = TILE;
      const ctx = canvas.getContext("2d");
      tl = { ti, tj, canvas, ctx, img: ctx.createImageData(TILE, TILE), dirty: true };
      tiles.set(key, tl);
    }
    return tl;
  }
  function paintColumn(i, j, ks) {
    const tl = tileFor(i, j, ks.length > 0);
    if (!tl) return;
    const px = i - tl.ti * TILE, py = TILE - 1 - (j - tl.tj * TILE), o = 4 * (py * TILE + px);
    const d = tl.img.data;
    if (ks.length === 0) { d[o + 3] = 0; } else {
      const c = colour(Math.max.apply(null, ks));
      d[o] = c[0]; d[o + 1] = c[1]; d[o + 2] = c[2]; d[o + 3] = 255;
    }
    tl.dirty = true;
  }
  function voxelAdd(i, j, k) {
    const key = colKey(i, j);
    let ks = columns.get(key);
    if (!ks) { ks = []; columns.set(key, ks); }
    if (ks.indexOf(k) >= 0) return;
    ks.push(k); stats.voxels++;
    paintColumn(i, j, ks);
  }
  function voxelRemove(i, j, k) {
    const key = colKey(i, j), ks = columns.get(key);
    if (!ks) return;
    const n = ks.indexOf(k);
    if (n < 0) return;
    ks.splice(n, 1); stats.voxels--;
    if (ks.length === 0) columns.delete(key);
    paintColumn(i, j, ks);
  }
  function clearMap() {
    tiles.clear(); columns.clear(); stats.voxels = 0;
  }
  function onVoxels(dv) {
    const op = dv.getUint8(1), na = dv.getUint32(4, true), nr = dv.getUint32(8, true);
    if (op === 0) clearMap();
    let o = 12;
    for (let n = 0; n < na; n++, o += 6) voxelAdd(dv.getInt16(o, true), dv.getInt16(o + 2, true), dv.getInt16(o + 4, true));
    for (let n = 0; n < nr; n++, o += 6) voxelRemove(dv.getInt16(o, true), dv.getInt16(o + 2, true), dv.getInt16(o + 4, true));
  }
  function onPoints(dv) {
    const n = dv.getUint32(4, true), ox = dv.getFloat32(8, true), oy = dv.getFloat32(12, true), oz = dv.getFloat32(16, true);
    const p = new Float32Array(3 * n);
    for (let m = 0, o = 20; m < n; m++, o += 6) {
      p[3 * m] = ox + dv.getInt16(o, true) / 100;
      p[3 * m + 1] = oy + dv.getInt16(o + 2, true) / 100;
      p[3 * m + 2] = oz + dv.getInt16(o + 4, true) / 100;
    }
    S.points = p;
  }
  function onState(m) {
    if (m.type === "snapshot") {
      stats.snapshots++;
      if (m.config) S.cfg = m.config;
      S.trail = (m.trail || []).slice();
      S.events = [];
    }
    S.t = m.t; S.state = m.state; S.reason = m.reason || null; S.pose = m.pose;
    S.heading = m.heading_deg; S.speed = m.speed_mps; S.waypoints = m.waypoints;
    S.command = m.command_speed_mps; S.truePose = m.true_pose || null;
    S.current = m.current_waypoint; S.sensors = m.sensors; S.occupied = m.occupied;
    if (m.plan) S.plan = m.plan;
    for (const e of m.events || []) S.events.push(e);
    if (S.events.length > 200) S.events.splice(0, S.events.length - 200);
    if (m.pose && m.type === "delta") {
      const last = S.trail[S.trail.length - 1];
      if (!last || Math.hypot(last[0] - m.pose.x, last[1] - m.pose.y) > 0.05) S.trail.push([m.pose.x, m.pose.y]);
      if (S.trail.length > 8000) S.trail = S.trail.filter((_, n) => n % 2 === 0);
    }
    if (m.type === "snapshot" && !view.placed) fit();
    renderStatus();
  }

  // ---- the stream, reconnecting by itself ----
  let ws = null, backoff = 500;
  function connect() {
    if (!token) { setConn(false, "no token: open the address lidarnav printed"); return; }
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(token));
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { backoff = 500; stats.connects++; setConn(true, "live"); };
    ws.onmessage = (ev) => {
      stats.messages++;
      if (typeof ev.data === "string") {
        stats.bytes += ev.data.length;
        try { onState(JSON.parse(ev.data)); } catch (e) { console.error("bad frame", e); }
      } else {
        stats.bytes += ev.data.byteLength;
        const dv = new DataView(ev.data);
        if (dv.byteLength < 4) return;
        const tag = dv.getUint8(0);
        if (tag === 86) onVoxels(dv); else if (tag === 80) onPoints(dv);
      }
      dirty = true;
    };
    ws.onclose = () => {
      setConn(false, "reconnecting…");
      ws = null;
      setTimeout(connect, backoff);
      backoff = Math.min(5000, backoff * 2);
    };
    ws.onerror = () => { /* onclose follows */ };
  }
  function setConn(up, text) { const c = $("conn"); c.textContent = text; c.classList.toggle("up", up); }

  // ---- commands: only on an explicit click ----
  async function command(path, body) {
    try {
      const r = await fetch("/api/" + path, {
        method: "POST",
        headers: { "Authorization": "Bearer " + token, "Content-Type": "application/json" },
        body: body === undefined ? undefined : JSON.stringify(body),
      });
      const j = await r.json().catch(() => ({}));
      if (!r.ok) { toast((j.error || r.statusText) + " (" + r.status + ")", true); return false; }
      toast(path === "mission" ? "mission of " + body.waypoints.length + " waypoints sent" : path + " sent");
      return true;
    } catch (e) { toast("cannot reach the rover: " + e, true); return false; }
  }
  let toastTimer = 0;
  function toast(text, err) {
    const t = $("toast"); t.textContent = text; t.style.display = "block"; t.classList.toggle("err", !!err);
    clearTimeout(toastTimer); toastTimer = setTimeout(() => { t.style.display = "none"; }, 4000);
  }
  $("stop").onclick = () => command("stop");
  $("pause").onclick = () => command("pause");
  $("resume").onclick = () => command("resume");
  $("upload").onclick = () => {
    if (!draft.length) { toast("the draft has no waypoint: click the map to add some", true); return; }
    command("mission", { waypoints: draft.map((w) => [round3(w[0]), round3(w[1])]) });
  };
  $("copy").onclick = () => { draft = S.waypoints.slice(S.current).map((w) => w.slice()); renderDraft(); dirty = true; };
  $("clear").onclick = () => { draft = []; renderDraft(); dirty = true; };
  const round3 = (v) => Math.round(v * 1000) / 1000;

  // ---- the draft list ----
  function renderDraft() {
    const ol = $("waypoints");
    ol.textContent = "";
    draft.forEach((w, n) => {
      const li = document.createElement("li");
      li.dataset.testid = "waypoint";
      li.appendChild(document.createTextNode(w[0].toFixed(2) + ", " + w[1].toFixed(2)));
      const b = (label, title, f) => {
        const x = document.createElement("button"); x.textContent = label; x.title = title;
        x.onclick = () => { f(); renderDraft(); dirty = true; }; li.appendChild(x);
      };
      b("↑", "earlier", () => { if (n > 0) draft.splice(n - 1, 0, draft.splice(n, 1)[0]); });
      b("↓", "later", () => { if (n < draft.length - 1) draft.splice(n + 1, 0, draft.splice(n, 1)[0]); });
      b("✕", "delete", () => { draft.splice(n, 1); });
      ol.appendChild(li);
    });
    $("upload").disabled = draft.length === 0;
  }

  // ---- the status panel ----
  function renderStatus() {
    const st = $("state");
    st.textContent = S.state; st.className = "badge " + S.state;
    $("reason").textContent = S.reason || "";
    $("reason").title = S.reason || "";
    $("s-pose").textContent = S.pose ? S.pose.x.toFixed(2) + ", " + S.pose.y.toFixed(2) + " m" : "–";
    $("s-heading").textContent = S.heading == null ? "–" : S.heading.toFixed(0) + "°";
    $("s-speed").textContent = S.speed.toFixed(2) + " m/s (command " + (S.command || 0).toFixed(2) + ")";
    $("s-wp").textContent = S.waypoints.length ? Math.min(S.current + 1, S.waypoints.length) + " / " + S.waypoints.length : "–";
    $("s-map").textContent = S.occupied + " voxels";
    $("s-time").textContent = S.t.toFixed(1) + " s";
    const tb = $("sensors");
    tb.textContent = "";
    for (const s of S.sensors) {
      const tr = tb.insertRow();
      const cells = [s.sensor, s.rate_hz == null ? "" : s.rate_hz.toFixed(1) + " Hz",
        s.sync_offset_ms == null ? "" : s.sync_offset_ms.toFixed(1) + " ms", s.fix || "", s.last_error || (s.ok ? "ok" : "")];
      cells.forEach((c) => { tr.insertCell().textContent = c; });
      tr.className = s.ok ? "good" : "bad";
    }
    const ul = $("events");
    if (ul.childElementCount !== Math.min(S.events.length, 60) || ul.dataset.last !== String(S.events.length && S.events[S.events.length - 1].t)) {
      ul.textContent = "";
      for (const e of S.events.slice(-60).reverse()) {
        const li = document.createElement("li");
        li.innerHTML = '<span class="t"></span><span class="k"></span> ';
        li.children[0].textContent = e.t.toFixed(1);
        li.children[1].textContent = e.kind; li.children[1].classList.add(e.kind);
        li.appendChild(document.createTextNode(e.detail));
        li.title = e.code;
        ul.appendChild(li);
      }
      ul.dataset.last = String(S.events.length && S.events[S.events.length - 1].t);
    }
  }

  // ---- view: pan, zoom, follow ----
  const canvas = $("map"), ctx = canvas.getContext("2d");
  const view = { x: 0, y: 0, scale: 30, follow: true, placed: false }; // scale: px per m
  let dirty = true;
  const toScreen = (x, y) => [canvas.width / 2 + (x - view.x) * view.scale, canvas.height / 2 - (y - view.y) * view.scale];
  const toWorld = (sx, sy) => [view.x + (sx - canvas.width / 2) / view.scale, view.y - (sy - canvas.height / 2) / view.scale];
  function resize() {
    const r = canvas.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
    canvas.width = Math.max(1, Math.round(r.width * dpr)); canvas.height = Math.max(1, Math.round(r.height * dpr));
    dirty = true;
  }
  function fit() {
    const xs = [], ys = [];
    const add = (x, y) => { xs.push(x); ys.push(y); };
    S.waypoints.forEach((w) => add(w[0], w[1])); draft.forEach((w) => add(w[0], w[1]));
    if (S.pose) add(S.pose.x, S.pose.y);
    S.trail.forEach((p) => add(p[0], p[1]));
    if (!xs.length) return;
    const x0 = Math.min(...xs) - 5, x1 = Math.max(...xs) + 5, y0 = Math.min(...ys) - 5, y1 = Math.max(...ys) + 5;
    view.x = (x0 + x1) / 2; view.y = (y0 + y1) / 2;
    view.scale = Math.max(2, Math.min(200, Math.min(canvas.width / (x1 - x0), canvas.height / (y1 - y0))));
    view.placed = true; dirty = true;
  }
  function zoom(f, sx, sy) {
    const [wx, wy] = toWorld(sx, sy);
    view.scale = Math.max(0.5, Math.min(400, view.scale * f));
    const [nx, ny] = toWorld(sx, sy);
    view.x += wx - nx; view.y += wy - ny; dirty = true;
  }
  $("zoomin").onclick = () => zoom(1.4, canvas.width / 2, canvas.height / 2);
  $("zoomout").onclick = () => zoom(1 / 1.4, canvas.width / 2, canvas.height / 2);
  $("fit").onclick = () => { view.follow = false; $("follow").classList.remove("on"); fit(); };
  $("follow").onclick = () => { view.follow = !view.follow; $("follow").classList.toggle("on", view.follow); dirty = true; };
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const dpr = window.devicePixelRatio || 1;
    zoom(Math.exp(-e.deltaY * 0.0015), e.offsetX * dpr, e.offsetY * dpr);
  }, { passive: false });

  // click = add a waypoint to the draft; drag a draft waypoint = move it; drag elsewhere = pan
  let drag = null;
  function hitDraft(sx, sy) {
    for (let n = draft.length - 1; n >= 0; n--) {
      const [x, y] = toScreen(draft[n][0], draft[n][1]);
      if (Math.hypot(x - sx, y - sy) < 10 * (window.devicePixelRatio || 1)) return n;
    }
    return -1;
  }
  canvas.addEventListener("pointerdown", (e) => {
    if (e.button !== 0) return;
    const dpr = window.devicePixelRatio || 1, sx = e.offsetX * dpr, sy = e.offsetY * dpr;
    drag = { sx, sy, n: hitDraft(sx, sy), moved: false, vx: view.x, vy: view.y };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    const dpr = window.devicePixelRatio || 1, sx = e.offsetX * dpr, sy = e.offsetY * dpr;
    const [wx, wy] = toWorld(sx, sy);
    $("cursor").textContent = wx.toFixed(2) + ", " + wy.toFixed(2) + " m";
    if (!drag) return;
    if (Math.hypot(sx - drag.sx, sy - drag.sy) > 4 * dpr) drag.moved = true;
    if (!drag.moved) return;
    if (drag.n >= 0) { draft[drag.n] = [wx, wy]; renderDraft(); } else {
      view.follow = false; $("follow").classList.remove("on");
      view.x = drag.vx - (sx - drag.sx) / view.scale; view.y = drag.vy + (sy - drag.sy) / view.scale;
    }
    dirty = true;
  });
  canvas.addEventListener("pointerup", (e) => {
    if (!drag) return;
    const dpr = window.devicePixelRatio || 1;
    if (!drag.moved && drag.n < 0) {
      const [wx, wy] = toWorld(e.offsetX * dpr, e.offsetY * dpr);
      if (draft.length >= S.cfg.max_waypoints) toast("at most " + S.cfg.max_waypoints + " waypoints", true);
      else { draft.push([wx, wy]); renderDraft(); }
    }
    drag = null; dirty = true;
  });

  // ---- drawing ----
  function grid() {
    const [x0, y1] = toWorld(0, 0), [x1, y0] = toWorld(canvas.width, canvas.height);
    const steps = [0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500];
    const step = steps.find((v) => v * view.scale >= 40) || 1000;
    ctx.strokeStyle = "#20262e"; ctx.lineWidth = 1; ctx.beginPath();
    for (let x = Math.floor(x0 / step) * step; x <= x1; x += step) { const [sx] = toScreen(x, 0); ctx.moveTo(sx, 0); ctx.lineTo(sx, canvas.height); }
    for (let y = Math.floor(y0 / step) * step; y <= y1; y += step) { const [, sy] = toScreen(0, y); ctx.moveTo(0, sy); ctx.lineTo(canvas.width, sy); }
    ctx.stroke();
    ctx.fillStyle = "#56606b"; ctx.font = "11px sans-serif";
    ctx.fillText(step + " m grid", 10, canvas.height - 24);
  }
  function polyline(pts, style, width, dash) {
    if (pts.length < 2) return;
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash || []); ctx.beginPath();
    pts.forEach((p, n) => { const [sx, sy] = toScreen(p[0], p[1]); if (n) ctx.lineTo(sx, sy); else ctx.moveTo(sx, sy); });
    ctx.stroke(); ctx.setLineDash([]);
  }
  function marker(x, y, r, fill, stroke, label) {
    const [sx, sy] = toScreen(x, y);
    ctx.beginPath(); ctx.arc(sx, sy, r, 0, 2 * Math.PI);
    ctx.fillStyle = fill; ctx.fill(); ctx.strokeStyle = stroke; ctx.lineWidth = 2; ctx.stroke();
    if (label) { ctx.fillStyle = "#fff"; ctx.font = "bold 11px sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.fillText(label, sx, sy); ctx.textAlign = "left"; ctx.textBaseline = "alphabetic"; }
  }
  function draw() {
    const t0 = performance.now();
    if (view.follow && S.pose) {
      const [sx, sy] = toScreen(S.pose.x, S.pose.y), m = 0.25;
      if (sx < canvas.width * m || sx > canvas.width * (1 - m) || sy < canvas.height * m || sy > canvas.height * (1 - m)) { view.x = S.pose.x; view.y = S.pose.y; }
    }
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#111418"; ctx.fillRect(0, 0, canvas.width, canvas.height);
    grid();
    const [[ax0, ay0], [ax1, ay1]] = S.cfg.area;
    polyline([[ax0, ay0], [ax1, ay0], [ax1, ay1], [ax0, ay1], [ax0, ay0]], "#3b4451", 1, [6, 6]);
    // map tiles
    const s = S.cfg.voxel_size_m, tw = TILE * s;
    ctx.imageSmoothingEnabled = false;
    const [vx0, vy1] = toWorld(0, 0), [vx1, vy0] = toWorld(canvas.width, canvas.height);
    for (const tl of tiles.values()) {
      const x0 = tl.ti * tw, y0 = tl.tj * tw;
      if (x0 > vx1 || x0 + tw < vx0 || y0 > vy1 || y0 + tw < vy0) continue;
      if (tl.dirty) { tl.ctx.putImageData(tl.img, 0, 0); tl.dirty = false; }
      const [sx, sy] = toScreen(x0, y0 + tw);
      ctx.drawImage(tl.canvas, sx, sy, tw * view.scale, tw * view.scale);
    }
    // the last revolution's points
    ctx.fillStyle = "rgba(235, 235, 255, 0.55)";
    const pr = Math.max(1, Math.min(3, view.scale * 0.03));
    for (let n = 0; n < S.points.length; n += 3) {
      const [sx, sy] = toScreen(S.points[n], S.points[n + 1]);
      ctx.fillRect(sx - pr / 2, sy - pr / 2, pr, pr);
    }
    polyline(S.trail.concat(S.pose ? [[S.pose.x, S.pose.y]] : []), "#6fa8e6", 2);
    polyline(S.plan, "#e052d6", 2.5);
    // the running mission
    const wp = S.waypoints;
    polyline(wp.slice(Math.max(0, S.current - 1)), "rgba(120, 220, 140, 0.5)", 1.5, [4, 4]);
    wp.forEach((w, n) => marker(w[0], w[1], n === S.current ? 9 : 7, n < S.current ? "#2d4a35" : n === S.current ? "#29a04a" : "#1f6b35", n === S.current ? "#c9ffd6" : "#6fcf87", String(n + 1)));
    // the draft
    polyline(draft, "rgba(255, 170, 60, 0.8)", 1.5, [6, 4]);
    draft.forEach((w, n) => marker(w[0], w[1], 8, "#b86a10", "#ffb14a", String(n + 1)));
    // the simulator's true pose (simulated runs), as an outline
    if (S.truePose) {
      const [sx, sy] = toScreen(S.truePose.x, S.truePose.y), dpr = window.devicePixelRatio || 1;
      const L = Math.max(20 * dpr, 0.5 * view.scale), W = Math.max(13 * dpr, 0.3 * view.scale);
      ctx.save(); ctx.translate(sx, sy); ctx.rotate(-S.truePose.yaw);
      ctx.strokeStyle = "rgba(255, 255, 255, 0.6)"; ctx.lineWidth = 1; ctx.setLineDash([3, 3]);
      ctx.beginPath(); ctx.moveTo(L * 0.7, 0); ctx.lineTo(-L * 0.3, W / 2); ctx.lineTo(-L * 0.3, -W / 2); ctx.closePath();
      ctx.stroke(); ctx.restore();
    }
    // the rover: its footprint and heading
    if (S.pose) {
      const [sx, sy] = toScreen(S.pose.x, S.pose.y), dpr = window.devicePixelRatio || 1;
      const L = Math.max(20 * dpr, 0.5 * view.scale), W = Math.max(13 * dpr, 0.3 * view.scale);
      ctx.save(); ctx.translate(sx, sy); ctx.rotate(-S.pose.yaw);
      ctx.fillStyle = "#ffe14a"; ctx.strokeStyle = "#111"; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.moveTo(L * 0.7, 0); ctx.lineTo(-L * 0.3, W / 2); ctx.lineTo(-L * 0.3, -W / 2); ctx.closePath();
      ctx.fill(); ctx.stroke(); ctx.restore();
    }
    const ms = performance.now() - t0;
    stats.frames++; stats.drawMs.push(ms);
    if (stats.drawMs.length > 2000) stats.drawMs.splice(0, 1000);
  }
  let lastRaf = 0;
  function frame(ts) {
    if (lastRaf) { stats.rafGaps.push(ts - lastRaf); if (stats.rafGaps.length > 2000) stats.rafGaps.splice(0, 1000); }
    lastRaf = ts;
    if (dirty) { dirty = false; draw(); }
    requestAnimationFrame(frame);
  }
  // for browser tests: read-only views of the page's state and its view transform
  window.gcsDebug = {
    state: () => S, draft: () => draft.map((w) => w.slice()), columns: () => columns.size,
    toScreen: (x, y) => { const dpr = window.devicePixelRatio || 1, [sx, sy] = toScreen(x, y); return [sx / dpr, sy / dpr]; },
    view: () => ({ x: view.x, y: view.y, scale: view.scale, follow: view.follow }),
    redraw: () => { dirty = true; },
  };
  window.addEventListener("resize", resize);
  resize(); renderDraft(); renderStatus(); connect(); requestAnimationFrame(frame);
})();
