// The qavoid monitor page: receives the scene, the thinned history and then every frame over
// one WebSocket (/ws) and draws them. It never sends anything but the socket's own closing.
// Memory stays bounded however long the flight: frames and the path are thinned the way the
// server thins its history (src/summary.rs, `Thinned`), events are capped.
'use strict';

const MAX_FRAMES = 2000;
const MAX_PATH = 4000;
const MAX_EVENTS = 300;
const MAX_MARKS = 500;
/** A new path point only after this much motion, metres. */
const PATH_STEP_M = 0.02;

/** At most `cap` items spread over everything pushed; the first and the newest are kept. */
class Thinned {
  constructor(cap) { this.cap = Math.max(4, cap + (cap % 2)); this.kept = []; this.newest = null; this.stride = 1; this.pushed = 0; }
  push(x) {
    if (this.pushed % this.stride === 0) {
      if (this.kept.length === this.cap) { this.kept = this.kept.filter((_, i) => i % 2 === 0); this.stride *= 2; }
      if (this.pushed % this.stride === 0) { this.kept.push(x); this.newest = null; } else { this.newest = x; }
    } else { this.newest = x; }
    this.pushed += 1;
  }
  items() { return this.newest === null ? this.kept : this.kept.concat([this.newest]); }
  last() { return this.newest !== null ? this.newest : this.kept[this.kept.length - 1]; }
  get length() { return this.kept.length + (this.newest === null ? 0 : 1); }
}

const $ = (id) => document.getElementById(id);
const st = {
  scene: null,
  latency: null, // the newest sense-to-act histogram (live frames carry it, history frames not)
  frames: new Thinned(MAX_FRAMES),
  path: new Thinned(MAX_PATH),
  marks: new Thinned(MAX_MARKS), // shield stops: {t, n, e}
  events: [],
  lastSeq: 0,
  live: true,
  view: null, // the frame shown when scrubbing
  extent: null, // map extent when no world is known
  dirty: true,
  facts: { frames: 0, first: null, moved: 0, lastQ: null, qChanges: 0, shield: 0, decisions: 0 },
  rate: [],
};

function fmt(v, d) { return v === null || v === undefined ? '-' : Number(v).toFixed(d); }

function setBadge(id, text, cls) {
  const el = $(id);
  el.textContent = text;
  el.className = 'badge' + (cls ? ' ' + cls : '');
}

// ---------------------------------------------------------------- receiving
function onFrame(f, fromHistory) {
  if (f.seq <= st.lastSeq) return; // already have it (history and live overlap)
  st.lastSeq = f.seq;
  st.frames.push(f);
  if (f.latency) st.latency = f.latency;
  const fa = st.facts;
  fa.frames += 1;
  if (f.pose) {
    const p = f.pose;
    if (!fa.first) fa.first = p;
    fa.moved = Math.max(fa.moved, Math.hypot(p.n_m - fa.first.n_m, p.e_m - fa.first.e_m));
    const last = st.path.last();
    if (!last || Math.hypot(p.n_m - last.n, p.e_m - last.e) >= PATH_STEP_M) st.path.push({ t: f.t_s, n: p.n_m, e: p.e_m });
    growExtent(p.n_m, p.e_m);
  }
  if (f.q) {
    const key = f.q.join(',');
    if (fa.lastQ !== null && key !== fa.lastQ) fa.qChanges += 1;
    fa.lastQ = key;
  }
  if (f.decision) fa.decisions = Math.max(fa.decisions, f.decision.n);
  for (const e of f.events) {
    if (!fromHistory) addEvent(e);
    if (e.kind === 'shield') {
      if (!fromHistory) fa.shield += 1;
      if (f.pose) st.marks.push({ t: f.t_s, n: f.pose.n_m, e: f.pose.e_m });
    }
  }
  if (!fromHistory) st.rate.push(performance.now());
  st.dirty = true;
}

function addEvent(e) {
  st.events.push(e);
  if (st.events.length > MAX_EVENTS) st.events.splice(0, st.events.length - MAX_EVENTS);
}

/** One row of the Q panel per column of the table (the paper's three, or a design's own). */
function buildQRows(actions) {
  const body = document.querySelector('#qtable tbody');
  if (body.children.length === actions.length && [...body.children].every((tr, i) => tr.dataset.action === actions[i])) return;
  body.replaceChildren(...actions.map((a) => {
    const tr = document.createElement('tr');
    tr.dataset.action = a;
    const th = document.createElement('th'); th.textContent = a;
    const bar = document.createElement('td'); bar.className = 'bar'; bar.appendChild(document.createElement('span'));
    const val = document.createElement('td'); val.className = 'val'; val.textContent = '-';
    tr.append(th, bar, val);
    return tr;
  }));
}

function onMessage(m) {
  if (m.type === 'scene') {
    st.scene = m.scene;
    buildQRows(m.scene.actions || []);
    $('title').textContent = (m.scene.source === 'sitl' ? 'SITL truth' : m.scene.source) + (m.scene.title ? ' - ' + m.scene.title : '');
  } else if (m.type === 'history') {
    const frames = m.frames.map((x) => x.frame);
    if (frames.length && frames[frames.length - 1].seq < st.lastSeq) resetFlight(); // a new run
    for (const f of frames) onFrame(f, true);
    // The history's events are the server's list: take them whole (it is the newest 200).
    st.events = m.events.slice(-MAX_EVENTS);
    st.facts.shield = Math.max(st.facts.shield, m.events.filter((e) => e.kind === 'shield').length);
  } else if (m.type === 'frame') {
    onFrame(m.frame, false);
  }
  st.dirty = true;
}

function resetFlight() {
  st.frames = new Thinned(MAX_FRAMES); st.path = new Thinned(MAX_PATH); st.marks = new Thinned(MAX_MARKS);
  st.events = []; st.lastSeq = 0; st.extent = null;
  st.facts = { frames: 0, first: null, moved: 0, lastQ: null, qChanges: 0, shield: 0, decisions: 0 };
}

function connect() {
  const ws = new WebSocket((location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/ws');
  ws.onopen = () => setBadge('conn', 'live', 'good');
  ws.onmessage = (ev) => { try { onMessage(JSON.parse(ev.data)); } catch (e) { console.error('monitor: bad message', e); } };
  ws.onclose = () => { setBadge('conn', 'disconnected: retrying', 'bad'); setTimeout(connect, 1000); };
  ws.onerror = () => ws.close();
}

// ---------------------------------------------------------------- the map
function growExtent(n, e) {
  const x = st.extent || { n0: n - 3, n1: n + 3, e0: e - 3, e1: e + 3 };
  x.n0 = Math.min(x.n0, n - 3); x.n1 = Math.max(x.n1, n + 3); x.e0 = Math.min(x.e0, e - 3); x.e1 = Math.max(x.e1, e + 3);
  st.extent = x;
}

function mapExtent() {
  const s = st.scene;
  if (s && s.world) { const b = s.world.bounds; return { n0: b.north_min_m - 1, n1: b.north_max_m + 1, e0: b.east_min_m - 1, e1: b.east_max_m + 1 }; }
  if (s && s.fence) { const f = s.fence; return { n0: f.north_min_m - 1, n1: f.north_max_m + 1, e0: f.east_min_m - 1, e1: f.east_max_m + 1 }; }
  return st.extent || { n0: -5, n1: 5, e0: -5, e1: 5 };
}

function drawMap(f) {
  const c = $('map'), g = c.getContext('2d');
  const W = c.width, H = c.height, x = mapExtent();
  const k = Math.min(W / (x.e1 - x.e0), H / (x.n1 - x.n0));
  const ox = (W - k * (x.e1 - x.e0)) / 2, oy = (H - k * (x.n1 - x.n0)) / 2;
  const P = (n, e) => [ox + (e - x.e0) * k, oy + (x.n1 - n) * k];
  g.clearRect(0, 0, W, H);
  // grid, 1 m (5 m bold)
  g.lineWidth = 1;
  for (let e = Math.ceil(x.e0); e <= x.e1; e++) { g.strokeStyle = e % 5 ? '#eef0f3' : '#d6dae0'; const [a] = P(0, e); g.beginPath(); g.moveTo(a, 0); g.lineTo(a, H); g.stroke(); }
  for (let n = Math.ceil(x.n0); n <= x.n1; n++) { g.strokeStyle = n % 5 ? '#eef0f3' : '#d6dae0'; const [, b] = P(n, 0); g.beginPath(); g.moveTo(0, b); g.lineTo(W, b); g.stroke(); }
  // axis numbers on the 5 m lines: east along the bottom, north along the left edge
  g.fillStyle = '#6b7280'; g.font = '11px sans-serif';
  for (let e = Math.ceil(x.e0 / 5) * 5; e <= x.e1; e += 5) { const [a] = P(0, e); g.fillText(e + (e === Math.ceil(x.e0 / 5) * 5 ? ' m E' : ''), a + 2, H - 3); }
  for (let n = Math.ceil(x.n0 / 5) * 5; n <= x.n1; n += 5) { const [, b] = P(n, 0); g.fillText(n + (n === Math.ceil(x.n0 / 5) * 5 ? ' m N' : ''), 2, b - 2); }
  const s = st.scene;
  if (s && s.world) {
    g.fillStyle = '#8d939b'; g.strokeStyle = '#8d939b';
    for (const o of s.world.obstacles) drawObstacle(g, o, P, k);
  }
  if (s && s.fence) {
    const f0 = s.fence, [a, b] = P(f0.north_max_m, f0.east_min_m), [cc, d] = P(f0.north_min_m, f0.east_max_m);
    g.setLineDash([6, 4]); g.strokeStyle = '#c77700'; g.lineWidth = 1.5; g.strokeRect(a, b, cc - a, d - b); g.setLineDash([]);
  }
  if (s) for (const [n, e] of s.goals_ne_m) { const [a, b] = P(n, e); g.fillStyle = '#1b8a3a'; g.beginPath(); g.arc(a, b, 6, 0, 7); g.fill(); }
  // path up to the frame shown
  const t = f ? f.t_s : Infinity;
  g.strokeStyle = '#2f6db3'; g.lineWidth = 2; g.beginPath();
  let started = false;
  for (const p of st.path.items()) { if (p.t > t) break; const [a, b] = P(p.n, p.e); if (started) g.lineTo(a, b); else { g.moveTo(a, b); started = true; } }
  g.stroke();
  g.strokeStyle = '#b3261e'; g.lineWidth = 2;
  for (const m of st.marks.items()) { if (m.t > t) break; const [a, b] = P(m.n, m.e); g.beginPath(); g.moveTo(a - 5, b - 5); g.lineTo(a + 5, b + 5); g.moveTo(a + 5, b - 5); g.lineTo(a - 5, b + 5); g.stroke(); }
  if (!f || !f.pose) return;
  const p = f.pose, yaw = p.yaw_deg * Math.PI / 180;
  // lidar returns, in the world
  g.fillStyle = '#dc5a28';
  for (const [ang, r] of f.returns) {
    const bearing = yaw - ang * Math.PI / 180;
    const [a, b] = P(p.n_m + r * Math.cos(bearing), p.e_m + r * Math.sin(bearing));
    g.fillRect(a - 1.5, b - 1.5, 3, 3);
  }
  if (f.decision) { const nx = f.decision.next, [a, b] = P(nx.n_m, nx.e_m); g.strokeStyle = '#1b8a3a'; g.lineWidth = 1.5; g.beginPath(); g.arc(a, b, 4, 0, 7); g.stroke(); }
  // the vehicle, pointing along its heading
  const [vx, vy] = P(p.n_m, p.e_m), L = Math.max(9, 0.35 * k);
  const dir = (d, len) => [vx + Math.sin(yaw + d) * len, vy - Math.cos(yaw + d) * len];
  const [ax, ay] = dir(0, L), [bx, by] = dir(2.5, L * 0.6), [cx2, cy2] = dir(-2.5, L * 0.6);
  g.fillStyle = '#12355b'; g.beginPath(); g.moveTo(ax, ay); g.lineTo(bx, by); g.lineTo(cx2, cy2); g.closePath(); g.fill();
}

function drawObstacle(g, o, P, k) {
  if (o.type === 'cylinder') {
    const [a, b] = P(o.north_m, o.east_m); g.beginPath(); g.arc(a, b, Math.max(1, o.radius_m * k), 0, 7); g.fill();
  } else if (o.type === 'box') {
    const y = o.yaw_deg * Math.PI / 180, al = [Math.cos(y), Math.sin(y)], ac = [-Math.sin(y), Math.cos(y)];
    g.beginPath();
    [[1, 1], [1, -1], [-1, -1], [-1, 1]].forEach(([i, j], q) => {
      const [a, b] = P(o.north_m + i * o.half_length_m * al[0] + j * o.half_width_m * ac[0], o.east_m + i * o.half_length_m * al[1] + j * o.half_width_m * ac[1]);
      if (q) g.lineTo(a, b); else g.moveTo(a, b);
    });
    g.closePath(); g.fill();
  } else if (o.type === 'wall') {
    const [a, b] = P(o.from[0], o.from[1]), [c2, d] = P(o.to[0], o.to[1]);
    g.lineWidth = Math.max(1, o.thickness_m * k); g.lineCap = 'round'; g.beginPath(); g.moveTo(a, b); g.lineTo(c2, d); g.stroke(); g.lineCap = 'butt';
  }
}

// ---------------------------------------------------------------- the scan
/** x3 / x4 (eq. 5): which of a side's zones hold returns -> [inner, outer]. */
function zonesOf(v) { return [v === 0 || v === 2, v === 1 || v === 2]; }

function drawPolar(f) {
  const c = $('polar'), g = c.getContext('2d'), W = c.width, H = c.height;
  g.clearRect(0, 0, W, H);
  // No perception: a design table reads its state its own way; no paper zones are drawn.
  const s = st.scene, pc = s ? s.perception : { fov_deg: 75, bins_m: [3, 5.5], zone_split_deg: 25, zone_outer_deg: 50 };
  const maxR = f && f.max_range_m > 0 ? f.max_range_m : 8, cx = W / 2, cy = H / 2 + 5, R = Math.min(W / 2, H / 2) - 8, k = R / maxR;
  // body angle g (left positive, degrees) -> canvas: forward up, left to the left
  const A = (deg) => -Math.PI / 2 - deg * Math.PI / 180;
  const wedge = (a0, a1, fill) => { g.fillStyle = fill; g.beginPath(); g.moveTo(cx, cy); g.arc(cx, cy, R, A(a1), A(a0)); g.closePath(); g.fill(); };
  const occ = f && f.state && f.state.x ? { right: zonesOf(f.state.x[2]), left: zonesOf(f.state.x[3]) } : { right: [false, false], left: [false, false] };
  const on = 'rgba(220,90,40,0.22)', off = 'rgba(47,109,179,0.07)';
  g.strokeStyle = '#c3c9d1'; g.lineWidth = 1;
  if (pc) {
    wedge(0, pc.zone_split_deg, occ.left[0] ? on : off); // h1
    wedge(pc.zone_split_deg, pc.zone_outer_deg, occ.left[1] ? on : off); // h2
    wedge(-pc.zone_split_deg, 0, occ.right[0] ? on : off); // h3
    wedge(-pc.zone_outer_deg, -pc.zone_split_deg, occ.right[1] ? on : off); // h4
    for (const b of pc.bins_m) { g.beginPath(); g.arc(cx, cy, b * k, 0, 7); g.stroke(); }
    g.fillStyle = '#6b7580'; g.font = '10px sans-serif';
    for (const b of pc.bins_m) g.fillText(b + ' m', cx + 3, cy - b * k - 2);
    for (const a of [pc.fov_deg, -pc.fov_deg, pc.zone_split_deg, -pc.zone_split_deg, pc.zone_outer_deg, -pc.zone_outer_deg]) {
      g.strokeStyle = Math.abs(a) === pc.fov_deg ? '#6b7580' : '#c3c9d1'; g.beginPath(); g.moveTo(cx, cy); g.lineTo(cx + Math.cos(A(a)) * R, cy + Math.sin(A(a)) * R); g.stroke();
    }
  }
  g.strokeStyle = '#c3c9d1'; g.beginPath(); g.arc(cx, cy, maxR * k, 0, 7); g.stroke();
  g.fillStyle = '#12355b'; g.beginPath(); g.moveTo(cx, cy - 8); g.lineTo(cx - 5, cy + 5); g.lineTo(cx + 5, cy + 5); g.closePath(); g.fill();
  if (!f) return;
  g.fillStyle = '#dc5a28';
  for (const [ang, r] of f.returns) g.fillRect(cx + Math.cos(A(ang)) * r * k - 1.5, cy + Math.sin(A(ang)) * r * k - 1.5, 3, 3);
  if (s && s.shield_distance_m) { g.setLineDash([3, 3]); g.strokeStyle = '#b3261e'; g.beginPath(); g.arc(cx, cy, s.shield_distance_m * k, 0, 7); g.stroke(); g.setLineDash([]); }
}

function stateText(f) {
  if (!f || !f.state) return 'state - (no scan)';
  if (!f.state.x) return 'state (row) ' + f.state.id + '\n(the table\'s own state design)';
  const pc = (st.scene && st.scene.perception) || { bins_m: [3, 5.5] };
  const [x1, x2, x3, x4] = f.state.x;
  const bin = (x) => (x === 0 ? '< ' + pc.bins_m[0] + ' m' : x === 1 ? '< ' + pc.bins_m[1] + ' m' : 'far or none');
  const zone = (x) => ['inner only', 'outer only', 'both', 'neither'][x];
  return 'state ' + String(f.state.id).padStart(4, '0') + '\n' +
    'x1 ' + x1 + ' left nearest ' + bin(x1) + '\nx2 ' + x2 + ' right nearest ' + bin(x2) + '\n' +
    'x3 ' + x3 + ' right zones: ' + zone(x3) + '\nx4 ' + x4 + ' left zones: ' + zone(x4);
}

// ---------------------------------------------------------------- Q, latency, status
function drawQ(f) {
  const rows = document.querySelectorAll('#qtable tr');
  const q = f && f.q, mx = q ? Math.max(1e-9, ...q.map(Math.abs)) : 1;
  const d = f && f.decision;
  rows.forEach((tr, i) => {
    const v = q ? q[i] : null, span = tr.querySelector('td.bar span');
    tr.querySelector('td.val').textContent = fmt(v, 3);
    const w = v === null ? 0 : Math.abs(v) / mx * 50;
    span.style.width = w + '%'; span.style.left = (v !== null && v < 0 ? 50 - w : 50) + '%';
    tr.classList.toggle('greedy', !!f && f.greedy_now === tr.dataset.action);
    tr.classList.toggle('overridden', !!d && d.shield_override && d.greedy === tr.dataset.action && d.greedy !== d.action);
  });
  $('qtable').dataset.q = q ? q.join(',') : '';
  $('decision').textContent = !d ? 'no decision yet' :
    'decision #' + d.n + ' in state ' + String(d.state_id).padStart(4, '0') + ': table ' + d.greedy + ', flown ' + d.action +
    (d.shield_override ? '  (shield overrode ' + d.greedy + ')' : '') + (d.fence_override ? '  (fence)' : '');
}

function drawLatency(f) {
  const c = $('latency'), g = c.getContext('2d'), W = c.width, H = c.height;
  g.clearRect(0, 0, W, H);
  if (!f) return;
  // History frames carry no histogram (it is cumulative): show the newest one seen.
  const L = f.latency || st.latency, lo = 0, hi = 4; // log10 µs: 1 µs .. 10 ms
  if (!L) return;
  const X = (us) => 4 + (Math.log10(Math.max(1, us)) - lo) / (hi - lo) * (W - 8);
  const mx = Math.max(1, ...L.bins.map((b) => b[2]));
  g.fillStyle = '#2f6db3';
  for (const [a, b, n] of L.bins) { const x0 = X(Math.max(1, a)), x1 = X(b), h = n / mx * (H - 18); g.fillRect(x0, H - 14 - h, Math.max(1, x1 - x0 - 1), h); }
  g.fillStyle = '#6b7580'; g.font = '10px sans-serif';
  for (const [us, t] of [[1, '1 µs'], [10, '10'], [100, '100'], [1000, '1 ms'], [10000, '10 ms']]) g.fillText(t, Math.min(W - 28, X(us)), H - 2);
  $('latency-text').textContent = L.count ? '(' + L.count + ': p50 ' + fmt(L.p50_us, 0) + ' µs, p99 ' + fmt(L.p99_us, 0) + ' µs, max ' + fmt(L.max_us, 0) + ' µs)' : '(none yet)';
}

function drawStatus(f) {
  if (!f) return;
  setBadge('mode', 'mode ' + (f.mode || '-'));
  setBadge('armed', f.armed ? 'armed' : 'disarmed', f.armed ? 'good' : '');
  const hb = f.link.heartbeat_age_s;
  setBadge('link', f.link.lost ? 'link lost' + (hb !== null ? ' (' + fmt(hb, 1) + ' s)' : '') : 'link ' + fmt(hb, 2) + ' s', f.link.lost ? 'bad' : 'good');
  const la = f.lidar_age_s;
  setBadge('lidar', 'lidar ' + (la === null ? 'none' : fmt(la, 2) + ' s'), la === null || la > 0.5 ? 'bad' : 'good');
  setBadge('phase', f.phase || '-');
  const p = f.pose;
  $('pose').textContent = p ? 'N ' + fmt(p.n_m, 2) + ' m  E ' + fmt(p.e_m, 2) + ' m  alt ' + fmt(-p.d_m, 2) + ' m  heading ' + fmt((p.yaw_deg + 360) % 360, 0) + '°' : 'pose -';
  if (p) { $('pose').dataset.n = p.n_m; $('pose').dataset.e = p.e_m; }
  const s = f.stats;
  $('counts').textContent = s ? '(' + s.decisions + ' decisions, ' + s.distance_m.toFixed(1) + ' m, shield ' + s.shield_interventions + ', fence ' + s.fence_interventions + ')' : '';
}

function drawEvents() {
  const ol = $('events');
  const want = st.events.slice(-60).reverse();
  ol.textContent = '';
  for (const e of want) { const li = document.createElement('li'); li.className = e.kind; li.textContent = fmt(e.t_s, 2) + ' s  ' + (e.text.startsWith(e.kind + ':') ? e.text : e.kind + ': ' + e.text); ol.appendChild(li); }
}

function render() {
  requestAnimationFrame(render);
  if (!st.dirty) return;
  st.dirty = false;
  const frames = st.frames.items(), slider = $('slider');
  slider.max = Math.max(0, frames.length - 1);
  if (st.live) slider.value = slider.max;
  const f = st.live ? frames[frames.length - 1] : (st.view || frames[Number(slider.value)]);
  drawMap(f); drawPolar(f); drawQ(f); drawLatency(f); drawStatus(f); drawEvents();
  $('state').textContent = stateText(f);
  $('time').textContent = f ? 't ' + fmt(f.t_s, 2) + ' s' + (st.live ? '' : ' (scrubbing)') : 't -';
  const now = performance.now();
  st.rate = st.rate.filter((t) => now - t < 1000);
  $('seen').textContent = st.facts.frames + ' frames, ' + st.rate.length + ' /s';
  updateFacts();
}

/** The tab's tallies as data attributes (also while hidden, when animation frames stop). */
function updateFacts() {
  const el = $('facts').dataset, fa = st.facts;
  el.frames = fa.frames; el.movedM = fa.moved.toFixed(2); el.qChanges = fa.qChanges; el.shieldEvents = fa.shield; el.decisions = fa.decisions;
}

$('slider').addEventListener('input', () => { st.live = false; st.view = st.frames.items()[Number($('slider').value)]; st.dirty = true; });
$('live').addEventListener('click', () => { st.live = true; st.view = null; st.dirty = true; });
setInterval(() => { st.dirty = true; updateFacts(); }, 500); // the rate readout decays without frames
connect();
requestAnimationFrame(render);
