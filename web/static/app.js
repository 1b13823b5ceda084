// The hsoc dashboard page: robots list, live map and plots over a WebSocket, run control,
// teleop, history. Plain JS, no build step, nothing from outside this server.
"use strict";

const $ = (sel) => document.querySelector(sel);
const el = (tag, attrs = {}, ...kids) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  }
  for (const k of kids) e.append(k);
  return e;
};

const app = {
  operator: null,
  robots: [],
  selected: null,
  ws: null,
  view: null,        // the selected robot's live state (snapshot + frames)
  frames: [],        // arrival times, for frames/s
  held: false,       // this operator holds teleop control of the selected robot
  history: { offset: 0, limit: 25, total: 0, selected: null },
};

// ------------------------------------------------------------------ helpers

function toast(msg, error = false) {
  const t = $("#toast");
  t.textContent = msg;
  t.className = "show" + (error ? " error" : "");
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => { t.className = ""; }, error ? 6000 : 2500);
}

async function api(method, path, body) {
  const opts = { method, headers: {}, credentials: "same-origin" };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  const r = await fetch(path, opts);
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  if (!r.ok) {
    let msg = data && data.detail !== undefined ? data.detail : r.statusText;
    if (Array.isArray(msg)) msg = msg.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
    const err = new Error(String(msg)); err.status = r.status; throw err;
  }
  return data;
}

function fmt(v, nd = 2) { return v === null || v === undefined ? "–" : Number(v).toFixed(nd); }

// ------------------------------------------------------------------ auth

async function refreshMe() {
  try {
    const me = await api("GET", "/api/me");
    setOperator(me.operator, me.client);
  } catch (e) { setOperator(null, null); }
}

function setOperator(name, client) {
  app.operator = name;
  app.client = client;  // the teleop client name the server reports as holder
  document.body.classList.toggle("operator", !!name);
  $("#whoami").textContent = name ? `operator ${name}` : "viewer";
  $("#login-form").hidden = !!name;
  $("#logout-btn").hidden = !name;
}

async function login(token) {
  try {
    const r = await api("POST", "/api/login", { token });
    await refreshMe();
    toast(`logged in as ${r.operator}`);
  } catch (e) { toast(`login failed: ${e.message}`, true); }
}

// ------------------------------------------------------------------ robots list

async function refreshRobots() {
  try {
    app.robots = await api("GET", "/api/robots");
  } catch (e) { return; }
  const ul = $("#robots");
  ul.replaceChildren();
  if (!app.robots.length) ul.append(el("li", { class: "muted empty", text: "no robot on the network yet" }));
  for (const r of app.robots) {
    const li = el("li", { "data-robot": r.id, class: r.id === app.selected ? "selected" : "" });
    const kind = r.kind || "?";
    li.append(
      el("div", {}, el("span", { class: "rid", text: r.id }), " ", el("span", { class: `badge ${kind}`, text: kind }),
        r.holder ? el("span", { class: "badge held", text: ` ${r.holder}` }) : ""),
      el("div", { class: "meta", text: `${r.world || "–"} · step ${r.step ?? "–"} · ${r.captures}/${r.collisions}` }),
    );
    if (r.info_error) li.append(el("div", { class: "meta", text: r.info_error }));
    li.addEventListener("click", () => selectRobot(r.id));
    ul.append(li);
  }
  if (!app.selected && app.robots.length) selectRobot(app.robots[0].id);
}

async function refreshDaemons() {
  let ds = [];
  try { ds = await api("GET", "/api/daemons"); } catch (e) { ds = []; }
  const ul = $("#daemons");
  ul.replaceChildren();
  if (!ds.length) ul.append(el("li", { class: "muted empty", text: "none (run control needs one)" }));
  for (const d of ds) {
    const running = (d.running || []).map((r) => `${r.robot}: ${r.controller} step ${r.step}`).join(", ");
    ul.append(el("li", { "data-daemon": d.name, text: `${d.name}${d.answering ? "" : " (not answering)"} — ${running || "idle"}` }));
  }
  setWorldFiles([...new Set(ds.flatMap((d) => d.worlds || []))].sort());
}

// the world files a daemon may load (hsoc daemon --worlds-dir), after the shipped worlds
function setWorldFiles(files) {
  const sel = $("#run-world");
  let group = $("#run-world-files");
  const key = files.join("\n");
  if (group && group.dataset.key === key) return;
  const keep = sel.value;
  if (!group) { group = el("optgroup", { id: "run-world-files", label: "world files" }); sel.append(group); }
  group.dataset.key = key;
  group.replaceChildren(...files.map((f) => el("option", { value: f, text: f })));
  group.hidden = !files.length;
  sel.value = keep;
  if (sel.value !== keep) sel.value = "";
}

// ------------------------------------------------------------------ live view

function selectRobot(id) {
  if (app.selected === id && app.ws) return;
  app.selected = id;
  app.held = false;
  updateTeleopButtons();
  for (const li of document.querySelectorAll("#robots li")) li.classList.toggle("selected", li.dataset.robot === id);
  $("#robot-title").textContent = id;
  connect();
}

function connect() {
  if (app.ws) { app.ws.onclose = null; app.ws.close(); }
  app.view = null;
  const id = app.selected;
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/ws/robots/${encodeURIComponent(id)}?hz=10&ack=1`);
  app.ws = ws;
  ws.onmessage = (m) => {
    const msg = JSON.parse(m.data);
    onMessage(msg);
    // acknowledge once handled: the server sends a slow page fewer, fresher frames
    if (msg.n !== undefined && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ ack: msg.n }));
  };
  ws.onclose = () => { if (app.ws === ws) setTimeout(() => { if (app.ws === ws) connect(); }, 1000); };
}

function onMessage(msg) {
  if (msg.type === "snapshot") {
    app.view = {
      info: msg.info, world: msg.world, trail: msg.trail, collisions: msg.collisions_at,
      captures: msg.captures_at, curve: msg.curve, plot: msg.plot, events: msg.events, live: msg.live,
    };
    setPlan(msg.plan);
    if (!map.fitted || (msg.world && map.worldKey !== worldKey(msg.world))) map.fit();
    const i = msg.info;
    $("#robot-meta").textContent = i ? `${i.kind} · ${i.world || ""} · ${i.model} · ${(i.sensors[0] || {}).device || ""} · ${i.clock}` : (msg.info_error || "");
    renderEvents(true);
  } else if (msg.type === "frame" && app.view) {
    const v = app.view;
    v.live = msg.live;
    if (msg.trail) v.trail.push(...msg.trail);
    if (msg.collisions_at) v.collisions.push(...msg.collisions_at);
    if (msg.captures_at) v.captures.push(...msg.captures_at);
    if (msg.curve) v.curve.push(...msg.curve);
    if (msg.plot) { v.plot.push(...msg.plot); if (v.plot.length > 2000) v.plot.splice(0, v.plot.length - 2000); }
    if (msg.events) { v.events.push(...msg.events); if (v.events.length > 200) v.events.splice(0, v.events.length - 200); renderEvents(false, msg.events); }
    if (v.world && msg.live.target_index !== undefined) v.world.target_index = msg.live.target_index;
    if ("plan" in msg) setPlan(msg.plan);
  } else if (msg.type === "gone") {
    $("#robot-meta").textContent = "robot server gone — waiting for it to come back";
    if (app.view) app.view.gone = true;
  }
  const now = performance.now();
  app.frames.push(now);
  while (app.frames.length && now - app.frames[0] > 3000) app.frames.shift();
  updateCounters();
  map.dirty = true;
  plotsDirty = true;
}

function updateCounters() {
  const v = app.view;
  const s = v && v.live && v.live.sip;
  $("#counter-step").textContent = s ? s.seq : "–";
  $("#counter-captures").textContent = s ? s.captures : "–";
  $("#counter-collisions").textContent = s ? s.collisions : "–";
  $("#counter-v").textContent = s ? fmt(s.v) : "–";
  $("#counter-w").textContent = s ? fmt(s.w) : "–";
  $("#counter-holder").textContent = s ? (s.controller || "free") : "–";
  const run = v && v.live && v.live.run;
  renderValues(run);
  $("#counter-run").textContent = run ? `${run.controller} ${run.status} (${run.run_id})` : "none";
  const n = app.frames.length;
  $("#counter-fps").textContent = n > 1 ? fmt((n - 1) / ((app.frames[n - 1] - app.frames[0]) / 1000), 1) : "–";
  if (s && app.held && s.controller !== app.client) { app.held = false; updateTeleopButtons(); }
}

function renderEvents(all, fresh) {
  const ol = $("#events");
  if (all) ol.replaceChildren();
  const list = all ? (app.view ? app.view.events : []) : fresh;
  for (const e of list) {
    const d = e.data || {};
    const extra = d.reason || d.client || d.message || (d.world ? `world ${d.world}` : "");
    ol.prepend(el("li", { class: e.kind, text: `#${e.seq} ${e.kind}${extra ? " — " + extra : ""}` }));
  }
  while (ol.children.length > 200) ol.lastChild.remove();
}

// ------------------------------------------------------------------ the planning layer's map

// the plan of the run on the robot (its map, path and waypoint; null: none), and the map's
// cells drawn once into an image of one pixel per cell (row 0 the lowest y: drawn flipped)
const plan = { data: null, image: null, seq: -1 };

async function setPlan(p) {
  plan.data = p || null;
  map.dirty = true;
  const el = $("#map");
  if (!p) { plan.image = null; el.dataset.planCells = "0"; el.dataset.planPath = "0"; return; }
  el.dataset.planPath = String(p.path.length);
  const seq = p.seq;
  try {
    const bytes = Uint8Array.from(atob(p.cells), (ch) => ch.charCodeAt(0));
    const raw = new Uint8Array(await new Response(new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"))).arrayBuffer());
    if (plan.data !== p || raw.length !== p.width * p.height) return;  // a newer one came, or a bad one
    const img = new ImageData(p.width, p.height);
    let occupied = 0;
    for (let i = 0; i < p.height; i++) {
      for (let j = 0; j < p.width; j++) {
        const v = raw[i * p.width + j], o = ((p.height - 1 - i) * p.width + j) * 4;
        if (v === 255) continue;  // never seen: transparent
        if (v > 50) { img.data.set([31, 41, 55, 90 + v * 1.6], o); occupied++; }
        else img.data.set([59, 130, 246, 28], o);
      }
    }
    const c = plan.canvas || (plan.canvas = document.createElement("canvas"));
    c.width = p.width; c.height = p.height;
    c.getContext("2d").putImageData(img, 0, 0);
    plan.image = c; plan.seq = seq;
    el.dataset.planCells = String(occupied);
    map.dirty = true;
  } catch (e) { plan.image = null; }
}

// ------------------------------------------------------------------ the map (pan/zoom canvas)

// a new world is fitted to the map: a new name, or the same name at another size (another file)
function worldKey(w) { return `${w.name} ${w.size[0]} ${w.size[1]}`; }

const map = {
  canvas: null, ctx: null, scale: 40, ox: 20, oy: 500, fitted: false, dirty: true, worldKey: null,
  floorCanvas: null, floorOf: null, floorKey: null,
  init() {
    this.canvas = $("#map"); this.ctx = this.canvas.getContext("2d");
    let drag = null;
    this.canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; this.canvas.classList.add("dragging"); this.canvas.setPointerCapture(e.pointerId); });
    this.canvas.addEventListener("pointermove", (e) => {
      if (!drag) return;
      const k = this.canvas.width / this.canvas.clientWidth;
      this.ox += (e.clientX - drag[0]) * k; this.oy += (e.clientY - drag[1]) * k;
      drag = [e.clientX, e.clientY]; this.dirty = true;
    });
    const end = () => { drag = null; this.canvas.classList.remove("dragging"); };
    this.canvas.addEventListener("pointerup", end);
    this.canvas.addEventListener("pointercancel", end);
    this.canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      const r = this.canvas.getBoundingClientRect(), k = this.canvas.width / r.width;
      const mx = (e.clientX - r.left) * k, my = (e.clientY - r.top) * k;
      const f = Math.exp(-e.deltaY * 0.0015);
      this.ox = mx - (mx - this.ox) * f; this.oy = my - (my - this.oy) * f; this.scale *= f;
      this.dirty = true;
    }, { passive: false });
    $("#map-fit").addEventListener("click", () => this.fit());
  },
  fit() {
    const v = app.view;
    let w = 10, h = 10;
    if (v && v.world) { [w, h] = v.world.size; this.worldKey = worldKey(v.world); }
    const W = this.canvas.width, H = this.canvas.height, m = 16;
    this.scale = Math.min((W - 2 * m) / w, (H - 2 * m) / h);
    this.ox = (W - w * this.scale) / 2; this.oy = H - (H - h * this.scale) / 2;
    this.fitted = !!(v && v.world); this.dirty = true;
  },
  // the world's floor, walls and obstacles, drawn once per world and view (a map_server map can
  // hold thousands of obstacles), then copied into every frame
  floor(w) {
    const key = `${this.scale} ${this.ox} ${this.oy} ${this.canvas.width} ${this.canvas.height}`;
    if (this.floorOf === w && this.floorKey === key) return this.floorCanvas;
    const f = this.floorCanvas || (this.floorCanvas = document.createElement("canvas"));
    f.width = this.canvas.width; f.height = this.canvas.height;
    const c = f.getContext("2d");
    c.fillStyle = "#fff"; c.strokeStyle = "#374151"; c.lineWidth = 2;
    c.fillRect(this.X(0), this.Y(w.size[1]), w.size[0] * this.scale, w.size[1] * this.scale);
    c.strokeRect(this.X(0), this.Y(w.size[1]), w.size[0] * this.scale, w.size[1] * this.scale);
    c.fillStyle = "#9ca3af"; c.strokeStyle = "#6b7280"; c.lineWidth = 1;
    for (const poly of w.obstacles) {
      c.beginPath();
      poly.forEach(([x, y], i) => (i ? c.lineTo(this.X(x), this.Y(y)) : c.moveTo(this.X(x), this.Y(y))));
      c.closePath(); c.fill(); c.stroke();
    }
    this.floorOf = w; this.floorKey = key;
    return f;
  },
  X(x) { return this.ox + x * this.scale; },
  Y(y) { return this.oy - y * this.scale; },
  draw() {
    const c = this.ctx, W = this.canvas.width, H = this.canvas.height, v = app.view;
    c.clearRect(0, 0, W, H);
    if (!v) { c.fillStyle = "#9ca3af"; c.font = "14px system-ui"; c.fillText(app.selected ? "connecting…" : "select a robot", 20, 30); return; }
    const w = v.world;
    if (w) {
      c.drawImage(this.floor(w), 0, 0);
      w.targets.forEach(([x, y], i) => {
        const done = i < w.target_index, cur = i === w.target_index;
        c.beginPath(); c.arc(this.X(x), this.Y(y), Math.max(3, w.target_radius * this.scale), 0, 7);
        c.strokeStyle = done ? "#86efac" : cur ? "#16a34a" : "#d1d5db"; c.lineWidth = cur ? 2.5 : 1.2;
        if (cur) { c.fillStyle = "rgba(22,163,74,.12)"; c.fill(); }
        c.stroke();
        c.fillStyle = done ? "#86efac" : "#6b7280"; c.font = "10px system-ui";
        c.fillText(String(i + 1), this.X(x) + 4, this.Y(y) - 4);
      });
    }
    const p = plan.data;
    if (p && $("#show-plan").checked) {
      if (plan.image) {
        c.imageSmoothingEnabled = false;
        c.drawImage(plan.image, this.X(p.origin[0]), this.Y(p.origin[1] + p.height * p.cell), p.width * p.cell * this.scale, p.height * p.cell * this.scale);
      }
      if (p.path.length > 1) {
        c.strokeStyle = "rgba(234,88,12,.9)"; c.lineWidth = 2; c.beginPath();
        p.path.forEach(([x, y], i) => (i ? c.lineTo(this.X(x), this.Y(y)) : c.moveTo(this.X(x), this.Y(y))));
        c.stroke();
      }
      if (p.waypoint) { c.fillStyle = "#ea580c"; c.beginPath(); c.arc(this.X(p.waypoint[0]), this.Y(p.waypoint[1]), 4, 0, 7); c.fill(); }
    }
    if ($("#show-trail").checked && v.trail.length > 1) {
      c.strokeStyle = "rgba(37,99,235,.55)"; c.lineWidth = 1.5; c.beginPath();
      v.trail.forEach(([x, y], i) => (i ? c.lineTo(this.X(x), this.Y(y)) : c.moveTo(this.X(x), this.Y(y))));
      c.stroke();
    }
    c.lineWidth = 2;
    for (const [x, y] of v.collisions) {
      const X = this.X(x), Y = this.Y(y); c.strokeStyle = "#dc2626";
      c.beginPath(); c.moveTo(X - 4, Y - 4); c.lineTo(X + 4, Y + 4); c.moveTo(X + 4, Y - 4); c.lineTo(X - 4, Y + 4); c.stroke();
    }
    for (const [x, y] of v.captures) {
      c.fillStyle = "#16a34a"; c.beginPath(); c.arc(this.X(x), this.Y(y), 4, 0, 7); c.fill();
    }
    const s = v.live && v.live.sip;
    if (s) {
      const scan = v.live.scan;
      if (scan && $("#show-beams").checked) {
        c.strokeStyle = "rgba(220,38,38,.22)"; c.lineWidth = 1; c.beginPath();
        const hits = [];
        for (let i = 0; i < scan.ranges.length; i++) {
          const r = scan.ranges[i], a = s.th + scan.angles[i];
          const x = s.x + r * Math.cos(a), y = s.y + r * Math.sin(a);
          c.moveTo(this.X(s.x), this.Y(s.y)); c.lineTo(this.X(x), this.Y(y));
          if (r < scan.max_range - 1e-3) hits.push([x, y]);
        }
        c.stroke();
        c.fillStyle = "#dc2626";
        for (const [x, y] of hits) c.fillRect(this.X(x) - 1, this.Y(y) - 1, 2, 2);
      }
      if (s.target) {
        c.strokeStyle = "rgba(22,163,74,.5)"; c.setLineDash([4, 4]); c.beginPath();
        c.moveTo(this.X(s.x), this.Y(s.y)); c.lineTo(this.X(s.target[0]), this.Y(s.target[1])); c.stroke(); c.setLineDash([]);
      }
      const R = Math.max(4, ((v.info && v.info.radius) || 0.25) * this.scale);
      c.fillStyle = s.stall ? "#fca5a5" : "#bfdbfe"; c.strokeStyle = "#1d4ed8"; c.lineWidth = 2;
      c.beginPath(); c.arc(this.X(s.x), this.Y(s.y), R, 0, 7); c.fill(); c.stroke();
      c.beginPath(); c.moveTo(this.X(s.x), this.Y(s.y));
      c.lineTo(this.X(s.x) + Math.cos(s.th) * R * 1.6, this.Y(s.y) - Math.sin(s.th) * R * 1.6); c.stroke();
    }
    if (v.gone) { c.fillStyle = "rgba(255,255,255,.7)"; c.fillRect(0, 0, W, H); c.fillStyle = "#dc2626"; c.font = "16px system-ui"; c.fillText("robot server gone", 20, 30); }
  },
};

let plotsDirty = true;
const PALETTE = ["#dc2626", "#2563eb", "#16a34a", "#d97706", "#7c3aed", "#0891b2", "#db2777", "#4b5563"];

// what the run's controller reports, as it reports it: counts as integers, the rest rounded
function renderValues(run) {
  const dl = $("#controller-values");
  $("#controller-name").textContent = run ? run.controller : "no run";
  const values = (run && run.values) || {};
  const counts = new Set((run && run.counters) || []);
  const names = Object.keys(values).sort();
  if (dl.dataset.names !== names.join(",")) {
    dl.replaceChildren(...names.flatMap((n) => [el("dt", { text: n }), el("dd", { "data-key": n })]));
    dl.dataset.names = names.join(",");
  }
  for (const dd of dl.querySelectorAll("dd")) {
    const x = values[dd.dataset.key];
    dd.textContent = counts.has(dd.dataset.key) ? String(Math.round(x)) : fmt(x, 3);
  }
}
function drawPlots() {
  const v = app.view;
  const p = v ? v.plot : [];
  const col = (k) => p.map((q) => [q.step, q[k]]);
  const run = v && v.live && v.live.run;
  const plots = (run && run.plots) || {};
  const counts = new Set((run && run.counters) || []);
  const box = $("#controller-plots");
  const layout = JSON.stringify(plots);
  if (box.dataset.layout !== layout) {  // another controller (or another layout): its own cards
    box.replaceChildren(...Object.keys(plots).map((t) => el("div", { class: "card" },
      el("h2", { text: t + " " }, el("span", { class: "muted small", text: plots[t].join(" ") })),
      el("canvas", { width: "420", height: "180", "data-plot": t }))));
    box.dataset.layout = layout;
  }
  for (const c of box.querySelectorAll("canvas")) {
    const names = plots[c.dataset.plot] || [];
    const integer = names.length > 0 && names.every((n) => counts.has(n));
    Plot.draw(c, names.map((n, i) => ({
      name: n, color: PALETTE[i % PALETTE.length], step: integer,
      points: p.map((q) => [q.step, q.v ? q.v[n] : null]),
    })), integer ? { xlabel: "step", ymin: 0, integer: true } : { xlabel: "step" });
  }
  // cumulative collisions at each capture, and where the robot is now
  const curve = v ? v.curve.map(([c, k]) => [c, k]) : [];
  const s = v && v.live && v.live.sip;
  const now = s ? [[s.captures, s.collisions]] : [];
  Plot.draw($("#plot-curve"), [
    { name: "at captures", color: "#dc2626", points: curve, step: true, dots: true },
    { name: "now", color: "#9ca3af", points: curve.length ? [curve[curve.length - 1], ...now] : now, dots: true },
  ], { empty: "no capture yet", xlabel: "captures", ymin: 0, xmin: 0, integer: true });
}

function tick() {
  if (map.dirty) { map.dirty = false; map.draw(); }
  if (plotsDirty) { plotsDirty = false; drawPlots(); }
  requestAnimationFrame(tick);
}

// ------------------------------------------------------------------ run control

async function loadOptions() {
  try {
    const o = await api("GET", "/api/options");
    const sc = $("#run-controller"), fc = $("#f-controller"), sw = $("#run-world");
    for (const c of o.controllers) { sc.append(el("option", { value: c, text: c })); fc.append(el("option", { value: c, text: c })); }
    sc.value = "cm";
    sc.addEventListener("change", describeController);
    $("#run-planner").addEventListener("change", describeController);
    describeController();
    const sp = $("#run-planner");
    for (const p of o.planners || []) if (p !== "none") sp.append(el("option", { value: p, text: p }));
    const files = $("#run-world-files");  // shipped worlds first, then the daemons' files
    for (const w of o.worlds) sw.insertBefore(el("option", { value: w, text: w }), files);
  } catch (e) { /* the form stays minimal */ }
}

async function loadInitialStates() {
  try {
    const r = await api("GET", "/api/runs?controller=cm&limit=50");
    const sel = $("#run-initial"), keep = sel.value;
    sel.replaceChildren(el("option", { value: "", text: "(fresh)" }));
    for (const s of r.runs) if (s.has_state) sel.append(el("option", { value: s.run_id, text: `${s.run_id} (${s.captures}/${s.collisions})` }));
    sel.value = keep;
  } catch (e) { /* no daemon */ }
}

// the chosen controller's options and defaults, as the hint of the options field
async function describeController() {
  const planner = $("#run-planner").value, input = $("#run-options");
  const name = $("#run-controller").value + (planner && planner !== "none" ? `+${planner}` : "");
  input.dataset.describing = name;
  try {
    const d = await api("GET", `/api/controllers/${encodeURIComponent(name)}`);
    if (input.dataset.describing !== name) return;  // another choice since: its answer wins
    const names = Object.keys(d.options);
    input.title = `${d.summary}\n\noptions (defaults): ` + names.map((k) => `${k}=${JSON.stringify(d.options[k])}`).join(", ");
    input.dataset.options = names.join(",");
  } catch (e) { input.title = "the controller's settings as a JSON object"; }
}

async function startRun(ev) {
  ev.preventDefault();
  if (!app.selected) return toast("select a robot first", true);
  const body = {
    robot: app.selected,
    controller: $("#run-controller").value,
    planner: $("#run-planner").value,
    seed: Number($("#run-seed").value),
    steps: Number($("#run-steps").value),
    learning: $("#run-learning").checked,
  };
  for (const [k, id] of [["world", "#run-world"], ["model", "#run-model"], ["ranger", "#run-ranger"], ["initial_state", "#run-initial"]]) {
    if ($(id).value) body[k] = $(id).value;
  }
  const options = $("#run-options").value.trim();
  if (options) {
    try { body.options = JSON.parse(options); } catch (e) { return toast(`options are not JSON: ${e.message}`, true); }
  }
  try {
    const r = await api("POST", "/api/runs", body);
    toast(`run ${r.run_id} started on ${r.robot}`);
    refreshDaemons();
  } catch (e) { toast(`run not started: ${e.message}`, true); }
}

async function stopRun() {
  if (!app.selected) return;
  try {
    const r = await api("POST", "/api/runs/stop", { robot: app.selected });
    toast(`run ${r.run_id}: ${r.status}`);
  } catch (e) { toast(`stop: ${e.message}`, true); }
}

async function estop() {
  if (!app.selected) return toast("no robot selected", true);
  if (!app.operator) return toast("E-stop: log in as an operator first", true);
  try {
    const r = await api("POST", `/api/robots/${app.selected}/estop`);
    app.held = true; updateTeleopButtons();
    toast(`E-STOP ${app.selected}: ${r.steps.join(", ")}`, true);
  } catch (e) { toast(`E-stop failed: ${e.message}`, true); }
}

// ------------------------------------------------------------------ teleop

const keysDown = new Set();
let driveTimer = null;

function updateTeleopButtons() {
  $("#teleop-take").disabled = app.held;
  $("#teleop-release").disabled = !app.held;
  for (const b of document.querySelectorAll("#teleop-pad button")) b.disabled = !app.held;
}

async function takeControl() {
  try {
    await api("POST", `/api/robots/${app.selected}/control/take`);
    app.held = true; toast(`you control ${app.selected}`);
  } catch (e) { toast(`control refused: ${e.message}`, true); }
  updateTeleopButtons();
}

async function releaseControl() {
  stopDriving();
  try { await api("POST", `/api/robots/${app.selected}/control/release`); } catch (e) { toast(e.message, true); }
  app.held = false; updateTeleopButtons();
}

function driveCommand() {
  const speed = Number($("#teleop-speed").value);
  let v = 0, dhead = 0;
  if (keysDown.has("up")) v += speed;
  if (keysDown.has("down")) v -= speed;
  if (keysDown.has("left")) dhead += 0.35;
  if (keysDown.has("right")) dhead -= 0.35;
  return { v, dhead };
}

async function sendDrive() {
  if (!app.held || !keysDown.size) return;
  try { await api("POST", `/api/robots/${app.selected}/drive`, driveCommand()); }
  catch (e) { toast(`drive: ${e.message}`, true); keysDown.clear(); stopDriving(); if (e.status === 409) { app.held = false; updateTeleopButtons(); } }
}

function press(key) {
  if (!app.held) return;
  if (key === "stop") { keysDown.clear(); stopDriving(); return; }
  if (keysDown.has(key)) return;
  keysDown.add(key);
  document.querySelector(`#teleop-pad [data-key=${key}]`)?.classList.add("on");
  sendDrive();
  if (!driveTimer) driveTimer = setInterval(sendDrive, 150);
}

function release(key) {
  if (!keysDown.delete(key)) return;
  document.querySelector(`#teleop-pad [data-key=${key}]`)?.classList.remove("on");
  if (!keysDown.size) stopDriving(); else sendDrive();
}

function stopDriving() {
  clearInterval(driveTimer); driveTimer = null;
  for (const b of document.querySelectorAll("#teleop-pad button.on")) b.classList.remove("on");
  if (app.held) api("POST", `/api/robots/${app.selected}/stop`).catch((e) => toast(`stop: ${e.message}`, true));
}

const KEYMAP = { ArrowUp: "up", KeyW: "up", ArrowDown: "down", KeyS: "down", ArrowLeft: "left", KeyA: "left", ArrowRight: "right", KeyD: "right", Space: "stop" };

// ------------------------------------------------------------------ history

async function refreshHistory() {
  const h = app.history;
  const q = new URLSearchParams({ limit: h.limit, offset: h.offset });
  for (const [k, id] of [["robot", "#f-robot"], ["controller", "#f-controller"], ["world", "#f-world"], ["status", "#f-status"]]) {
    const v = $(id).value.trim(); if (v) q.set(k, v);
  }
  const tbody = $("#history-table tbody");
  let r;
  try { r = await api("GET", `/api/runs?${q}`); }
  catch (e) { tbody.replaceChildren(el("tr", {}, el("td", { colspan: "10", class: "muted", text: e.message }))); $("#history-count").textContent = ""; return; }
  h.total = r.total;
  $("#history-count").textContent = `${r.total} run(s)`;
  tbody.replaceChildren();
  for (const s of r.runs) {
    const tr = el("tr", { "data-run": s.run_id, class: s.run_id === h.selected ? "selected" : "" });
    const cells = [new Date(s.started * 1000).toLocaleString(), s.run_id, s.robot, s.controller, s.world || "–", s.status, s.steps, s.captures, s.collisions, s.source];
    cells.forEach((c, i) => tr.append(el("td", { class: i === 5 ? `status-${s.status}` : "", text: String(c) })));
    tr.addEventListener("click", () => showRun(s.run_id));
    tbody.append(tr);
  }
}

async function showRun(id) {
  app.history.selected = id;
  for (const tr of document.querySelectorAll("#history-table tbody tr")) tr.classList.toggle("selected", tr.dataset.run === id);
  let r;
  try { r = await api("GET", `/api/runs/${encodeURIComponent(id)}`); } catch (e) { return toast(e.message, true); }
  $("#run-detail").hidden = false;
  $("#detail-title").textContent = `run ${r.run_id}`;
  $("#detail-download").href = `/api/runs/${encodeURIComponent(id)}/record.json`;
  $("#detail-mcap").href = `/api/runs/${encodeURIComponent(id)}/record.mcap`;
  const st = $("#detail-state"); st.hidden = !r.has_state; st.href = `/api/runs/${encodeURIComponent(id)}/state`;
  const dl = $("#detail-summary"); dl.replaceChildren();
  const m = r.metrics || {};
  const rows = [["robot", r.robot], ["controller", r.controller], ["status", r.status], ["world", r.world], ["model", r.model], ["ranger", r.ranger],
    ["seed", r.seed], ["budget", r.budget], ["learning", r.learning], ["steps", r.steps], ["captures", r.captures], ["collisions", r.collisions],
    ["started", new Date(r.started * 1000).toLocaleString()], ["ended", r.ended ? new Date(r.ended * 1000).toLocaleString() : "–"],
    ["elapsed (s)", m.elapsed_s !== undefined ? fmt(m.elapsed_s, 1) : "–"], ["operator", r.operator || "–"], ["source", r.source], ["error", r.error || "–"]];
  for (const [k, v] of rows) dl.append(el("dt", { text: k }), el("dd", { text: v === null || v === undefined ? "–" : String(v) }));
  // learning curve: cumulative collisions at each capture (and collision)
  const pts = (r.curve || []).map(([, cap, col]) => [cap, col]);
  Plot.draw($("#detail-curve"), [{ name: "collisions", color: "#dc2626", points: [[0, 0], ...pts], step: true, dots: true }],
    { xlabel: "captures", ymin: 0, xmin: 0, integer: true, empty: "no capture or collision in this run" });
  let world = null;
  if (r.world) { try { world = await api("GET", `/api/worlds/${encodeURIComponent(r.world)}`); } catch (e) { world = null; } }
  drawTrajectory($("#detail-traj"), r, world);
  const ol = $("#detail-events"); ol.replaceChildren();
  for (const e of (r.events || []).slice(0, 300)) ol.append(el("li", { class: e.kind, text: `step ${e.step} ${e.kind}${e.pose ? ` at (${fmt(e.pose[0])}, ${fmt(e.pose[1])})` : ""}` }));
}

function drawTrajectory(canvas, r, world) {
  const c = canvas.getContext("2d"), W = canvas.width, H = canvas.height;
  c.clearRect(0, 0, W, H);
  const tr = r.trajectory || [];
  canvas.dataset.points = String(tr.length);
  const evs = (r.events || []).filter((e) => e.pose && (e.kind === "collision" || e.kind === "capture"));
  const xs = [...tr.map((p) => p[1]), ...evs.map((e) => e.pose[0])], ys = [...tr.map((p) => p[2]), ...evs.map((e) => e.pose[1])];
  if (world) { xs.push(0, world.size[0]); ys.push(0, world.size[1]); }
  if (!xs.length) { c.fillStyle = "#9ca3af"; c.fillText("no trajectory recorded", 20, 30); return; }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const s = Math.min((W - 30) / Math.max(1e-3, x1 - x0), (H - 30) / Math.max(1e-3, y1 - y0));
  const X = (x) => 15 + (x - x0) * s, Y = (y) => H - 15 - (y - y0) * s;
  if (world) {  // the shipped world of that name (the run's poses are odometric: drift shows)
    c.strokeStyle = "#374151"; c.lineWidth = 1.5; c.strokeRect(X(0), Y(world.size[1]), world.size[0] * s, world.size[1] * s);
    c.fillStyle = "#d1d5db";
    for (const poly of world.obstacles) {
      c.beginPath(); poly.forEach(([x, y], i) => (i ? c.lineTo(X(x), Y(y)) : c.moveTo(X(x), Y(y)))); c.closePath(); c.fill();
    }
    c.strokeStyle = "#16a34a"; c.lineWidth = 1;
    for (const [x, y] of world.targets) { c.beginPath(); c.arc(X(x), Y(y), Math.max(3, world.target_radius * s), 0, 7); c.stroke(); }
  }
  c.strokeStyle = "#2563eb"; c.lineWidth = 1.4; c.beginPath();
  tr.forEach((p, i) => (i ? c.lineTo(X(p[1]), Y(p[2])) : c.moveTo(X(p[1]), Y(p[2]))));
  c.stroke();
  for (const e of evs) {
    c.fillStyle = e.kind === "collision" ? "#dc2626" : "#16a34a";
    c.beginPath(); c.arc(X(e.pose[0]), Y(e.pose[1]), 3.5, 0, 7); c.fill();
  }
}

function showTab(name) {
  for (const b of document.querySelectorAll(".tab")) b.classList.toggle("active", b.dataset.tab === name);
  $("#view-live").hidden = name !== "live";
  $("#view-history").hidden = name !== "history";
  if (name === "history") refreshHistory();
}

// ------------------------------------------------------------------ start

async function main() {
  map.init();
  for (const b of document.querySelectorAll(".tab")) b.addEventListener("click", () => showTab(b.dataset.tab));
  $("#login-form").addEventListener("submit", (e) => { e.preventDefault(); const t = $("#login-token").value.trim(); if (t) login(t); $("#login-token").value = ""; });
  $("#logout-btn").addEventListener("click", async () => { await api("POST", "/api/logout").catch(() => null); setOperator(null); });
  $("#estop").addEventListener("click", estop);
  $("#run-form").addEventListener("submit", startRun);
  $("#run-stop").addEventListener("click", stopRun);
  $("#teleop-take").addEventListener("click", takeControl);
  $("#teleop-release").addEventListener("click", releaseControl);
  $("#teleop-speed").addEventListener("input", () => { $("#teleop-speed-val").textContent = Number($("#teleop-speed").value).toFixed(2); });
  for (const b of document.querySelectorAll("#teleop-pad button")) {
    const k = b.dataset.key;
    b.addEventListener("pointerdown", (e) => { e.preventDefault(); press(k); });
    b.addEventListener("pointerup", () => release(k));
    b.addEventListener("pointerleave", () => release(k));
  }
  document.addEventListener("keydown", (e) => {
    const k = KEYMAP[e.code];
    if (!k || !app.held || ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName)) return;
    e.preventDefault(); if (!e.repeat) press(k);
  });
  document.addEventListener("keyup", (e) => { const k = KEYMAP[e.code]; if (k) release(k); });
  window.addEventListener("blur", () => { if (keysDown.size) { keysDown.clear(); stopDriving(); } });
  $("#history-filters").addEventListener("submit", (e) => { e.preventDefault(); app.history.offset = 0; refreshHistory(); });
  $("#history-prev").addEventListener("click", () => { app.history.offset = Math.max(0, app.history.offset - app.history.limit); refreshHistory(); });
  $("#history-next").addEventListener("click", () => { if (app.history.offset + app.history.limit < app.history.total) { app.history.offset += app.history.limit; refreshHistory(); } });
  updateTeleopButtons();

  const params = new URLSearchParams(location.search);
  if (params.has("token")) {
    const t = params.get("token");
    history.replaceState(null, "", location.pathname);
    await login(t);
  } else {
    await refreshMe();
  }
  loadOptions();
  await refreshRobots();
  refreshDaemons();
  loadInitialStates();
  setInterval(refreshRobots, 2000);
  setInterval(refreshDaemons, 3000);
  setInterval(() => { if (!$("#view-history").hidden) refreshHistory(); }, 3000);
  setInterval(loadInitialStates, 15000);
  requestAnimationFrame(tick);
}

main();
