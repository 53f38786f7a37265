// The live page of `cbla web`. Plain DOM and SVG, no library: galleries are
// often offline. State comes as server-sent events from /api/stream: each
// message holds what changed since the previous one of the same stream.
"use strict";

const WINDOW_S = 120;        // trailing chart span (s)
const CHART_W = 272, CHART_H = 34;
const TILE_W = 292;          // px, as .board in app.css
const SVG_NS = "http://www.w3.org/2000/svg";
const HB_LABELS = {          // heartbeat fields with a short label; any other field is shown by its name
  uptime_s: "board uptime s", config_version: "config ver", fault_flags: "faults", step_overruns: "overruns",
  max_step_time_us: "max step µs", rx_dropped: "rx dropped", crc_errors: "crc errors",
  toggle_errors: "toggle errors", timeouts: "rx timeouts", tx_overflow: "tx overflow",
  can_tx_error_count: "CAN TEC", can_rx_error_count: "CAN REC", ir_shares_missed: "IR shares missed",
  can_tx_aborted: "CAN tx aborted", can_bus_off_events: "CAN bus-offs", can_rx_lost: "CAN rx lost",
};
const TENTACLE_ACTIONS = ["rest", "left", "right", "centre"];  // M of a Tentacle (firmware/lib/board/src/nodes.cpp)
// SM of each node type as the board names them (a board without neighbours has one input fewer).
const PROTOCELL_S = ["ambient_light", "ir", "ir_neighbours"], TENTACLE_S = ["accel_x", "accel_y", "accel_z", "ir",
  "ir_neighbours"];
const FEW_POINTS = 8;        // fewer points than this are drawn as dots joined by steps, not a line
const GOOD_ZERO = new Set(["fault_flags", "step_overruns", "rx_dropped", "crc_errors", "toggle_errors", "timeouts",
  "tx_overflow", "can_tx_error_count", "can_rx_error_count", "ir_shares_missed", "can_tx_aborted",
  "can_bus_off_events", "can_rx_lost"]);

const view = {
  info: null, t: 0, tPerf: 0, openedAt: null, boards: new Map(), entries: [], selected: null,
  firstOfStream: true, lastChartDraw: 0, shownDump: null, treeShown: null, streamUp: false, bus: null,
};
// Read by the browser tests and the benchmark: what the page has drawn.
window.cblaStats = { updates: 0, latencyMs: [], lastSeq: 0 };

const $ = (id) => document.getElementById(id);
function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}
function svg(tag, attrs) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
}
function fmt(v, digits = 4) {
  if (v === null || v === undefined) return "–";
  const n = Number(v);
  return Number.isInteger(n) ? String(n) : String(+n.toPrecision(digits));
}
// Action value and mean error are in the node's raw sensor counts (docs/engine.md):
// every one the page shows carries the unit, whole: `digits` significant digits
// below 1000, whole counts up to 999 999, then with an exponent (never cut,
// never an integer-looking 123000 for 123457).
const VALUE_UNIT = "counts";
function fmtCounts(v, digits = 3) {
  if (v === null || v === undefined) return "–";
  const n = Number(v), a = Math.abs(n);
  if (a >= 1e6) return n.toExponential(digits - 1);
  if (a >= 1000) return String(Math.round(n));
  return String(+n.toPrecision(digits));
}
function withUnit(v) { return v === null || v === undefined ? "–" : `${fmtCounts(v)} ${VALUE_UNIT}`; }
function serverNow() { return view.t + (performance.now() - view.tPerf) / 1000; }

// ------------------------------------------------------------------ boards
function boardTile(id) {
  let b = view.boards.get(id);
  if (b) return b;
  const root = el("div", "board not-heard");
  root.dataset.board = id;
  const head = el("div", "board-head");
  head.append(el("span", "board-id", `board ${id}`));
  const heard = el("span", "last-heard", "not heard");
  head.append(heard);
  const nodes = el("div", "nodes");
  const counters = el("table", "counters");
  root.append(head, nodes, counters);
  b = { id, root, heard, nodesEl: nodes, counters, nodes: new Map(), lastHeard: null, heardOnce: false, cells: {} };
  view.boards.set(id, b);
  placeBoards();
  return b;
}

function nodeRow(b, n) {
  let r = b.nodes.get(n.index);
  if (r) return r;
  const root = el("div", "node");
  root.dataset.node = n.index;
  root.dataset.board = b.id;
  const name = el("span", "node-name", n.name);
  const mode = el("span", "mode", n.mode);
  // The current action beside the mode; action value and mean error on their
  // own line under them, each kept whole (the line wraps between them, never
  // inside a number).
  const numAction = el("span", "num-m", "M –");
  numAction.title = n.index > 0 ? "current action M: the Tentacle's motion" : "current action M: LED duty (%)";
  const nums = el("span", "node-nums");
  const numValue = el("span", "num-av", "value –"), numError = el("span", "num-me", "error –");
  numValue.title = `action value (${VALUE_UNIT})`;
  numError.title = `mean error (${VALUE_UNIT})`;
  nums.append(numValue, numError);
  const chart = svg("svg", { class: "chart", viewBox: `0 0 ${CHART_W} ${CHART_H}`, preserveAspectRatio: "none" });
  const scale = el("div", "chart-scale", "");
  scale.title = "range of each line over the chart's window (each line has its own scale); time runs left to right";
  root.append(name, mode, numAction, nums, chart, scale);
  root.addEventListener("click", () => selectNode(b.id, n.index, n.name));
  r = { root, mode, nums, numAction, numValue, numError, chart, scale, points: [], name: n.name, dirty: true };
  b.nodes.set(n.index, r);
  const rows = [...b.nodes.keys()].sort((x, y) => x - y);
  b.nodesEl.replaceChildren(...rows.map((k) => b.nodes.get(k).root));
  return r;
}

function updateCounters(b, hb) {
  if (!hb) return;
  for (const [k, v] of Object.entries(hb)) {
    if (k === "engine_mode") continue;
    let cell = b.cells[k];
    if (!cell) {
      // Two counters per row, in the order the heartbeat lists them.
      let row = b.counters.rows[b.counters.rows.length - 1];
      if (!row || row.cells.length >= 4) row = b.counters.insertRow();
      row.insertCell().textContent = HB_LABELS[k] || k.replace(/_/g, " ");
      cell = row.insertCell();
      cell.className = "v";
      cell.dataset.key = k;
      b.cells[k] = cell;
    }
    cell.textContent = k === "fault_flags" ? "0x" + Number(v).toString(16) : String(v);
    cell.classList.toggle("bad", GOOD_ZERO.has(k) && Number(v) !== 0);
  }
}

// The current action in words: a Tentacle's motion by name, the Protocell's LED duty in %.
function actionText(n) {
  if (n.action === null || n.action === undefined) return "M –";
  if (n.index > 0) return TENTACLE_ACTIONS[Math.round(n.action)] ?? `M ${fmt(n.action, 3)}`;
  return `LED ${fmt(n.action, 3)} %`;
}

function applyBoard(msg) {
  const b = boardTile(msg.id);
  b.lastHeard = msg.last_heard;
  if (!b.heardOnce) {
    b.heardOnce = true;
    b.root.classList.remove("not-heard");
  }
  updateCounters(b, msg.heartbeat);
  for (const n of msg.nodes) {
    if (n.mode === "absent" && !b.nodes.has(n.index)) continue;
    const r = nodeRow(b, n);
    r.mode.textContent = n.mode;
    r.mode.className = "mode " + n.mode;
    r.root.dataset.mode = n.mode;
    r.numAction.textContent = actionText(n);
    r.numValue.textContent = `value ${withUnit(n.action_value)}`;
    r.numError.textContent = `error ${withUnit(n.mean_error)}`;
    r.nums.title = `step ${n.step ?? "–"}, region ${n.region ?? "–"} of ${n.region_count ?? "–"}`;
    if (n.points.length) {
      view.firstPointT = Math.min(view.firstPointT ?? Infinity, n.points[0][0]);
      r.points.push(...n.points);
      r.dirty = true;
    }
  }
}

function placeBoards() {
  const box = $("boards");
  const layout = view.info ? view.info.layout : {};
  const ids = [...view.boards.keys()].sort((a, b) => a - b);
  const placed = ids.filter((id) => layout[id]);
  const xs = [...new Set(placed.map((id) => layout[id][0]))].sort((a, b) => a - b);
  const ys = [...new Set(placed.map((id) => layout[id][1]))].sort((a, b) => a - b);
  const rest = ids.filter((id) => !layout[id]);
  for (const id of ids) view.boards.get(id).root.style.gridColumn = view.boards.get(id).root.style.gridRow = "";
  // Against the window, not the boards' box: opening the side panel narrows the
  // box, and the plan must not reflow then (the box scrolls sideways instead).
  const room = document.documentElement.clientWidth - 20;
  if (!placed.length || xs.length * (TILE_W + 10) > Math.max(room, 600)) {
    // No positions, or a plan wider than the screen (a long row): wrap the
    // tiles in position order (by y, then x), the others after in id order.
    box.classList.remove("positioned");
    const order = placed.sort((a, b) => layout[a][1] - layout[b][1] || layout[a][0] - layout[b][0]);
    box.replaceChildren(...order.concat(rest).map((id) => view.boards.get(id).root));
    return;
  }
  // Plan view: columns by x, rows by y (ranks keep order and never overlap).
  box.classList.add("positioned");
  box.style.gridTemplateColumns = `repeat(${xs.length}, ${TILE_W}px)`;
  for (const id of placed) {
    const s = view.boards.get(id).root.style;
    s.gridColumn = String(xs.indexOf(layout[id][0]) + 1);
    s.gridRow = String(ys.indexOf(layout[id][1]) + 1);
  }
  rest.forEach((id, i) => {
    const s = view.boards.get(id).root.style;
    s.gridColumn = String((i % xs.length) + 1);
    s.gridRow = String(ys.length + 1 + Math.floor(i / xs.length));
  });
  box.replaceChildren(...ids.map((id) => view.boards.get(id).root));
}

// ------------------------------------------------------------------ charts
function drawChart(r, now) {
  // The window grows with what the page has seen, up to WINDOW_S.
  const span = Math.min(WINDOW_S, Math.max(30, now - (view.firstPointT ?? now)));
  const t0 = now - span;
  r.points = r.points.filter((p) => p[0] >= t0 - 15);  // keep one step before the window for the line start
  const x = (t) => ((t - t0) / span) * CHART_W;
  const parts = [];
  // idle spans: from an idle point to the next point
  for (let i = 0; i < r.points.length; i++) {
    if (!r.points[i][4]) continue;
    const a = Math.max(0, x(r.points[i][0]));
    const b = i + 1 < r.points.length ? x(r.points[i + 1][0]) : x(now);
    if (b > a) parts.push(svg("rect", { class: "idle-span", x: a, y: 0, width: b - a, height: CHART_H }));
  }
  const scales = [];
  for (const [col, cls, name] of [[1, "line-av", "value"], [2, "line-me", "error"]]) {
    const vals = r.points.filter((p) => p[col] !== null);
    if (!vals.length) continue;
    let lo = Math.min(...vals.map((p) => p[col])), hi = Math.max(...vals.map((p) => p[col]));
    scales.push(`${name} ${fmtCounts(lo)}…${fmtCounts(hi)} ${VALUE_UNIT}`);
    if (hi - lo < 1e-12) { lo -= 1; hi += 1; }
    const y = (v) => CHART_H - 2 - ((v - lo) / (hi - lo)) * (CHART_H - 4);
    if (vals.length < FEW_POINTS) {
      // A few steps (a Tentacle's every 12.5 s): a dot per step, held until the next, never a slanted line.
      const d = vals.map((p, i) => {
        const x1 = i + 1 < vals.length ? x(vals[i + 1][0]) : x(now);
        return `M${x(p[0]).toFixed(1)},${y(p[col]).toFixed(1)} H${x1.toFixed(1)}`;
      }).join(" ");
      parts.push(svg("path", { class: cls + " held", d }));
      for (const p of vals) parts.push(svg("circle", { class: cls + " dot", cx: x(p[0]), cy: y(p[col]), r: 1.8 }));
      continue;
    }
    const pts = vals.map((p) => `${x(p[0]).toFixed(1)},${y(p[col]).toFixed(1)}`);
    parts.push(svg("polyline", { class: cls, points: pts.join(" ") }));
  }
  // The scales: each line's own range (min…max over the window) and the time span.
  // Each range is one unbreakable piece; a narrow card wraps between them.
  const pieces = [...(scales.length ? scales : ["no steps yet"]), `last ${Math.round(span)} s`];
  r.scale.replaceChildren(...pieces.flatMap((p, i) => [...(i ? [" · "] : []), el("span", "range", p)]));
  for (const e of view.entries) {
    if (e < t0) continue;
    parts.push(svg("line", { class: "entry-marker", x1: x(e), x2: x(e), y1: 0, y2: CHART_H, "data-t": e }));
  }
  r.chart.replaceChildren(...parts);
  r.dirty = false;
}

function drawCharts(force) {
  const now = serverNow();
  for (const b of view.boards.values()) {
    for (const r of b.nodes.values()) if (force || r.dirty) drawChart(r, now);
  }
}

// ------------------------------------------------------------------ updates
function applySnapshot(s) {
  if (view.firstOfStream && s.t < view.t) {
    // The server restarted (its clock began again): start the page's span anew.
    view.openedAt = null;
    view.firstPointT = null;
    view.entries = [];
  }
  view.t = s.t;
  view.tPerf = performance.now();
  if (view.openedAt === null) {
    view.openedAt = s.t;
    $("download").href = `/api/log?since=${s.t}`;
  }
  if (view.firstOfStream) {
    // A new stream starts with everything it has: replace, do not append.
    for (const b of view.boards.values()) for (const r of b.nodes.values()) r.points = [];
    view.firstOfStream = false;
  }
  for (const b of s.boards) applyBoard(b);
  const bus = s.bus;
  $("bus-fps").textContent = fmt(bus.frames_per_s);
  $("bus-load").textContent = bus.load_pct.toFixed(2);
  $("bus-frames").textContent = bus.frames;
  $("bus-drops").textContent = bus.host_drops;
  $("bus-boards").textContent = s.board_ids.length;
  view.bus = bus;
  showConnection();
  const stale = view.info.stale_after_s;
  for (const b of view.boards.values()) {
    if (b.lastHeard === null) continue;
    const age = s.t - b.lastHeard;
    b.heard.textContent = `heard ${age.toFixed(1)} s ago`;
    b.root.classList.toggle("stale", age > stale);
    b.root.dataset.age = age.toFixed(2);
  }
  const full = performance.now() - view.lastChartDraw > 1000;
  drawCharts(full);
  if (full) view.lastChartDraw = performance.now();
  if (view.selected) {
    const key = `${view.selected.board}/${view.selected.node}`;
    if (s.dumps[key] !== undefined && view.shownDump !== `${key}#${s.dumps[key]}`) loadLatestTree();
  }
  const st = window.cblaStats;
  st.updates++;
  st.lastSeq = s.seq;
  if (s.newest_frame_wall) {
    const newest = s.newest_frame_wall;
    requestAnimationFrame(() => {
      st.latencyMs.push(Date.now() - newest * 1000);
      if (st.latencyMs.length > 2000) st.latencyMs.shift();
    });
  }
}

// The header pill and the banner say the same thing, from one place: the
// page's stream to `cbla web`, then the bus behind it.
function showConnection() {
  const pill = $("conn"), banner = $("bus-lost");
  const bus = view.bus;
  let state, text, why = "";
  if (!view.streamUp) {
    state = "down"; text = "page reconnecting…"; why = "lost the connection to cbla web; the browser retries";
  } else if (!bus || bus.state === "live") {
    state = "live"; text = view.info && view.info.replay ? "replay" : "live";
  } else if (view.info && view.info.replay) {
    state = "ended"; text = "replay ended"; why = bus.bus_lost;
  } else {
    state = "down"; text = "bus lost";
    const next = bus.next_try_in_s === null || bus.next_try_in_s === undefined ? "" :
      `; next try in ${bus.next_try_in_s.toFixed(1)} s`;
    why = `bus lost: ${bus.bus_lost}${next} (reconnecting with back-off)`;
  }
  pill.textContent = text;
  pill.className = "conn " + state;
  pill.dataset.state = state;
  banner.hidden = !why;
  banner.textContent = why;
  banner.dataset.state = state;
}

function connect() {
  const es = new EventSource("/api/stream");
  es.onopen = () => { view.firstOfStream = true; view.streamUp = true; showConnection(); };
  es.onerror = () => { view.streamUp = false; showConnection(); };
  es.onmessage = (ev) => { view.streamUp = true; applySnapshot(JSON.parse(ev.data)); };
}

// ------------------------------------------------------------------ tree
function selectNode(board, node, name) {
  document.querySelectorAll(".node.selected").forEach((e) => e.classList.remove("selected"));
  const row = view.boards.get(board).nodes.get(node);
  if (row) row.root.classList.add("selected");
  view.selected = { board, node };
  view.shownDump = null;
  view.treeShown = null;
  if ($("panel").hidden) { $("panel").hidden = false; document.body.classList.add("panel-open"); placeBoards(); }
  $("panel-title").textContent = `board ${board} · ${name} (node ${node})`;
  $("tree").replaceChildren();
  requestTree();
  loadConfig();
}

async function requestTree() {
  const sel = view.selected;
  $("tree-info").textContent = "asking the board for its region tree…";
  const r = await fetch(`/api/tree/${sel.board}/${sel.node}`);
  const body = await r.json();
  if (sel !== view.selected) return;
  if (!r.ok) { $("tree-info").textContent = `no tree: ${body.error}`; return; }
  showTree(body);
}

async function loadLatestTree() {
  const sel = view.selected;
  const r = await fetch(`/api/tree/${sel.board}/${sel.node}/latest`);
  if (r.ok && sel === view.selected) showTree(await r.json());
}

// SM = S(t) + M(t) of a dump, named: |S| from a leaf's model (|S| x (|S| + 2) coefficients).
function smNames(node, regions) {
  const sensors = node === 0 ? PROTOCELL_S : TENTACLE_S;
  let n = sensors.length;
  for (const r of regions) {
    const co = (r.coefficients || []).length;
    const s = Math.round(Math.sqrt(co + 1) - 1);
    if (r.is_leaf && co && s * (s + 2) === co && s >= 1 && s <= sensors.length) { n = s; break; }
  }
  return [...sensors.slice(0, n), node === 0 ? "led_duty" : "motion"];
}
function leafText(r, names) {
  const n = r.exemplar_count ?? 0;
  // Fewer exemplars than model inputs: the model is not determined by its data.
  return n < names.length + 1 ? "leaf, under-determined" :
    `leaf, ${(r.coefficients || []).length} coefficients`;
}

// The split by its variable and the cut in the variable's unit: sensors in
// ADC counts, the LED's duty in %, a Tentacle's motion an index (0 rest .. 3 centre).
// The first child holds the values below the cut, the second the rest (the
// engine's rule: left when SM[dim] < split_value).
function splitText(name, r) {
  const cut = fmtCounts(r.split_value ?? 0, 4);
  if (name === undefined) return `SM[${r.split_dim ?? 0}] < ${cut}`;
  const unit = name === "led_duty" ? " %" : name === "motion" ? "" : ` ${VALUE_UNIT}`;
  return `${name} < ${cut}${unit}`;
}

function showTree(dump) {
  const key = `${dump.board}/${dump.node}`;
  view.shownDump = `${key}#${dump.dump_id}`;
  $("tree-info").textContent = `dump ${dump.dump_id}: ${dump.regions.length} regions, received at ` +
    `${fmt(dump.received_at)} s (the newest dump heard on the bus is shown, whoever asked for it)`;
  const t = $("tree");
  t.dataset.dumpId = dump.dump_id;
  t.dataset.board = dump.board;
  t.dataset.node = dump.node;
  // A box holds its longest line whole at 10.5 px monospace (6.3 px a
  // character): "ambient_light < 294.5 counts", "value -0.0001235 counts".
  const NONE = 255, W = 190, H = 70, GX = 10, GY = 34;
  const names = smNames(dump.node, dump.regions);
  const byId = new Map(dump.regions.map((r) => [r.region_id ?? 0, r]));
  const root = dump.regions.find((r) => (r.parent ?? NONE) === NONE) || dump.regions[0];
  // Two layouts, both inside the panel's width (no box cut, no sideways
  // scrolling): the tree drawn top-down (leaves left to right, parents
  // centred above their children) when its leaves fit side by side, else an
  // outline (one box a row, in the order left child before right, indented
  // by depth, the indent shrunk so the deepest box still fits).
  const avail = Math.max($("tree-wrap").clientWidth, W);
  const pos = new Map();
  let nextLeaf = 0, depthMax = 0, rows = 0;
  const seen = new Set();
  function place(r, depth) {
    const id = r.region_id ?? 0;
    if (seen.has(id)) return null;
    seen.add(id);
    depthMax = Math.max(depthMax, depth);
    const p = { row: rows++, depth, r, kids: [] };
    p.kids = r.is_leaf ? [] : [r.left, r.right].filter((c) => byId.has(c)).map((c) => place(byId.get(c), depth + 1))
      .filter((k) => k);
    p.x = p.kids.length ? (p.kids[0].x + p.kids[p.kids.length - 1].x) / 2 : (nextLeaf++) * (W + GX);
    p.y = depth * (H + GY);
    pos.set(id, p);
    return p;
  }
  place(root, 0);
  const outline = Math.max(nextLeaf, 1) * (W + GX) - GX > avail;
  const ROW = H + 8, INDENT = outline ? Math.max(0, Math.min(24, Math.floor((avail - W) / Math.max(depthMax, 1)))) : 0;
  if (outline) {
    for (const p of pos.values()) { p.x = p.depth * INDENT; p.y = p.row * ROW; }
  }
  t.dataset.layout = outline ? "outline" : "tree";
  const parts = [];
  for (const p of pos.values()) {
    for (const k of p.kids) {
      parts.push(svg("path", { class: "edge", d: outline ?
        `M${p.x + 6},${p.y + H} V${k.y + H / 2} H${k.x}` :
        `M${p.x + W / 2},${p.y + H} C${p.x + W / 2},${p.y + H + GY / 2} ` +
        `${k.x + W / 2},${k.y - GY / 2} ${k.x + W / 2},${k.y}` }));
    }
  }
  for (const p of pos.values()) {
    const r = p.r;
    const g = svg("g", { class: "region" + (r.is_leaf ? " leaf" : ""), transform: `translate(${p.x},${p.y})`,
      "data-region-id": r.region_id ?? 0, "data-exemplars": r.exemplar_count ?? 0 });
    g.append(svg("rect", { class: "box", width: W, height: H, rx: 4 }));
    const lines = [
      [`region ${r.region_id ?? 0}`, "rid"],
      [`exemplars ${r.exemplar_count ?? 0}`, "exemplars"],
      [`error ${fmtCounts(r.mean_error ?? 0, 4)} ${VALUE_UNIT}`, "error"],
      [`value ${fmtCounts(r.action_value ?? 0, 4)} ${VALUE_UNIT}`, "value"],
      [r.is_leaf ? leafText(r, names) : splitText(names[r.split_dim ?? 0], r), "split"],
    ];
    lines.forEach(([text, cls], i) => {
      const tx = svg("text", { x: 6, y: 13 + i * 12.5, class: cls });
      tx.textContent = text;
      g.append(tx);
    });
    parts.push(g);
  }
  t.setAttribute("width", outline ? W + depthMax * INDENT + 1 : Math.max(nextLeaf, 1) * (W + GX) - GX + 1);
  t.setAttribute("height", outline ? pos.size * ROW : (depthMax + 1) * (H + GY) - GY + 1);
  t.replaceChildren(...parts);
  view.treeShown = dump;
}

// ------------------------------------------------------------------ configuration
async function loadConfig() {
  const info = view.info;
  $("config").hidden = true;
  $("config-table").replaceChildren();
  $("config-result").textContent = "";
  const note = $("config-note");
  note.hidden = false;
  if (!info.config_allowed) { note.textContent = "read-only: configuration needs `cbla web --allow-config`"; return; }
  if (!info.authorized) { note.textContent = "configuration needs the access token: open the URL `cbla web` printed"; return; }
  note.hidden = true;
  const sel = view.selected;
  const r = await fetch(`/api/config/${sel.board}/${sel.node}`);
  const body = await r.json();
  if (sel !== view.selected) return;
  if (!r.ok) { note.hidden = false; note.textContent = `no parameters: ${body.reason || body.error}`; return; }
  showConfig(body);
}

function showConfig(reply) {
  $("config").hidden = false;
  $("config-version").textContent = `config version ${reply.config_version}, telemetry every ${reply.telemetry_decimation} steps`;
  const table = $("config-table");
  table.replaceChildren();
  table.dataset.board = reply.board;
  table.dataset.node = reply.node;
  for (const [k, v] of Object.entries(reply.values)) {
    const row = table.insertRow();
    row.insertCell().textContent = k;
    const input = el("input");
    input.name = k;
    input.value = typeof v === "boolean" ? String(v) : fmt(v);
    input.dataset.original = input.value;
    input.addEventListener("input", () => input.classList.toggle("changed", input.value !== input.dataset.original));
    row.insertCell().append(input);
    // The value's unit, from the host's parameter table (/api/info, proto/cbla.proto).
    const unit = row.insertCell();
    unit.className = "unit";
    unit.textContent = (view.info.param_units || {})[k] || "";
    if (unit.textContent === VALUE_UNIT) unit.title = "the node's raw sensor units (ADC counts), as the charts";
  }
}

async function applyConfig(ev) {
  ev.preventDefault();
  const values = {};
  for (const input of $("config-table").querySelectorAll("input")) {
    if (input.value !== input.dataset.original) values[input.name] = input.value;
  }
  const res = $("config-result");
  if (!Object.keys(values).length) { res.textContent = "nothing changed"; res.className = "config-result"; return; }
  const sel = view.selected;
  res.textContent = "sending…";
  const r = await fetch(`/api/config/${sel.board}/${sel.node}`, {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ values }) });
  const body = await r.json();
  if (r.ok) {
    res.textContent = `accepted: config version ${body.config_version}`;
    res.className = "config-result accepted";
    showConfig(body);
  } else if (body.reason) {
    res.textContent = `refused by board ${sel.board}: ${body.reason}`;
    res.className = "config-result refused";
  } else {
    res.textContent = `not sent: ${body.error}`;
    res.className = "config-result refused";
  }
  res.scrollIntoView({ block: "nearest" });  // the answer is never left below the visible panel
}

// ------------------------------------------------------------------ start
async function start() {
  view.info = await (await fetch("/api/info")).json();
  for (const id of Object.keys(view.info.layout)) boardTile(Number(id));  // boards expected but not heard yet
  $("access").textContent = view.info.config_allowed ? (view.info.authorized ? "configuration allowed" :
    "configuration: token needed") : "read-only";
  $("entry-btn").addEventListener("click", () => {
    const t = serverNow();
    view.entries.push(t);
    $("entries").textContent = "entered at " + view.entries.map((e) => `${e.toFixed(1)} s`).join(", ") +
      " (s since cbla web started, the charts' clock)";
    drawCharts(true);
  });
  $("panel-close").addEventListener("click", () => {
    $("panel").hidden = true;
    document.body.classList.remove("panel-open");
    placeBoards();
    view.selected = null;
    document.querySelectorAll(".node.selected").forEach((e) => e.classList.remove("selected"));
  });
  $("panel-refresh").addEventListener("click", () => view.selected && requestTree());
  $("config-form").addEventListener("submit", applyConfig);
  window.addEventListener("resize", placeBoards);
  // The tree's layout depends on the panel's width (showTree).
  window.addEventListener("resize", () => { if (view.selected && view.treeShown) showTree(view.treeShown); });
  connect();
}
start();
