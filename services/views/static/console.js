// The tbsnav console's page: chat with the gateway and a live SVG map, over one WebSocket to the console.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const STATUS_WORDS = { ok: "ok", clarify: "clarify", error: "error", timeout: "timeout", sending: "sending…" };
const RECONNECT_MS = 1000;

const view = { world: null, pose: null, grounding: null, plan: null, costmap: null, services: null,
  vantage: null, search: null, costmapOn: false, highlight: null, picked: null, client: null };
// What the page measured: each world's stamp, arrival and redraw (wall-clock ms), for benchmarks.
const stats = { worlds: [], draws: 0 };
window.tbsnavStats = stats;

const $ = (id) => document.getElementById(id);
const now = () => performance.timeOrigin + performance.now();

function el(tag, attrs, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function svg(tag, attrs, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

// ---- the socket ------------------------------------------------------------------------------------
let socket = null;
let nextId = 1;
const pending = new Map();

function connect() {
  socket = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  socket.onopen = () => {
    $("connection-banner").hidden = true;
    if (view.costmapOn) send({ type: "costmap", on: true });
  };
  socket.onmessage = (event) => take(JSON.parse(event.data), now());
  socket.onclose = () => {
    $("connection-banner").hidden = false;
    for (const [id, entry] of pending) {
      showReply(entry, { status: "error", message: "no reply: the connection to the console was lost" });
      pending.delete(id);
    }
    setTimeout(connect, RECONNECT_MS);
  };
}

function send(message) {
  if (!socket || socket.readyState !== WebSocket.OPEN) return false;
  socket.send(JSON.stringify(message));
  return true;
}

function take(message, arrived) {
  switch (message.type) {
    case "hello":
      view.client = message.client;
      $("robot-name").textContent = "· " + message.robot;
      break;
    case "services": view.services = message; showStatus(); break;
    case "world":
      view.world = message;
      stats.worlds.push({ seq: message.seq, stamp_ms: message.stamp_ns / 1e6, arrived_ms: arrived });
      showLegend(message.legend);
      redraw();
      break;
    case "pose": view.pose = message; redraw(); break;
    case "grounding": {
      const other = (item) => item && item.command_id !== message.command_id;
      view.grounding = message;
      if (other(view.plan)) { view.plan = null; view.costmap = null; }
      if (other(view.vantage)) view.vantage = null;
      if (other(view.search)) view.search = null;
      redraw();
      break;
    }
    case "view": view.vantage = message; showVantageDetails(message); redraw(); break;
    case "search":
      // A search of another command: what the commands before it drew is no longer the robot's.
      if (!view.search || view.search.command_id !== message.command_id) {
        view.grounding = null; view.plan = null; view.costmap = null; view.vantage = null;
      }
      view.search = message;
      redraw();
      break;
    case "progress": if (message.client === view.client) showProgress(message); break;
    case "searching": {
      const entry = pending.get(message.id);
      if (entry) startSearch(entry);
      break;
    }
    case "stopped": {
      const entry = pending.get(message.id);
      if (entry) { pending.delete(message.id); showReply(entry, { status: message.sent ? "ok" : "error", message: message.message }); }
      break;
    }
    case "plan": view.plan = message; view.costmap = null; redraw(); break;
    case "costmap": view.costmap = message; redraw(); break;
    case "costmap_failed": $("map-info").textContent = "no cost map: " + message.message; break;
    case "reply": {
      const entry = pending.get(message.id);
      if (entry) { pending.delete(message.id); showReply(entry, message.reply); }
      break;
    }
    case "problem": addNote(message.message); break;
    default: break;
  }
}

// ---- the chat --------------------------------------------------------------------------------------
const sent = [];
let recall = 0;

function submit(text) {
  text = text.trim();
  if (!text) return;
  if (sent[sent.length - 1] !== text) sent.push(text);
  recall = sent.length;
  if (text === "/stop") { stopRobot(); return; }
  ask(text, { type: "command", text });
}

// The Stop button and /stop: like the chat's /stop, a Stop for this page's client; a search ends.
function stopRobot() { ask("/stop", { type: "stop" }); }

// One entry of the history: what was said, then (for a search) its progress, then the answer.
function ask(said, message) {
  const entry = el("li", { class: "entry" });
  entry.append(el("div", { class: "said" }, said));
  const reply = el("div", { class: "reply sending" });
  reply.append(el("span", { class: "status" }, STATUS_WORDS.sending));
  entry.append(reply);
  $("history").append(entry);
  entry.scrollIntoView({ block: "end" });
  const id = nextId++;
  if (send({ ...message, id })) pending.set(id, reply);
  else showReply(reply, { status: "error", message: "not sent: the page is not connected to the console" });
}

// A search was sent: its answer comes when it ends; meanwhile its progress lines go above the answer.
let searching = null;

function startSearch(reply) {
  const progress = el("ol", { class: "progress", "aria-label": "search progress" });
  progress.append(el("li", { class: "progress-note" }, "searching; progress follows (Stop or a new command cancels)"));
  reply.before(progress);
  searching = progress;
}

function showProgress(message) {
  let list = searching;
  if (!list || !list.isConnected) {  // a search sent before this page (re)loaded: a box of its own
    const entry = el("li", { class: "entry" });
    list = el("ol", { class: "progress", "aria-label": "search progress" });
    entry.append(list);
    $("history").append(entry);
    searching = list;
  }
  list.append(el("li", { class: "progress-line", "data-step": message.step }, message.message));
  list.lastChild.scrollIntoView({ block: "end" });
}

function addNote(text) {
  const entry = el("li", { class: "entry" });
  const reply = el("div", { class: "reply error" });
  reply.append(el("pre", { class: "message" }, text));
  entry.append(reply);
  $("history").append(entry);
}

// The message as a block of fixed-width lines, so that a syntax error's caret stands under its place.
function messageBlock(text) {
  const pre = el("pre", { class: "message" });
  const lines = text.split("\n");
  lines.forEach((line, i) => {
    if (/^\s*\^\s*$/.test(line)) pre.append(el("span", { class: "caret" }, line));
    else pre.append(document.createTextNode(line));
    if (i < lines.length - 1) pre.append(document.createTextNode("\n"));
  });
  return pre;
}

function showReply(box, reply) {
  box.className = "reply " + reply.status;
  box.replaceChildren(el("span", { class: "status" }, STATUS_WORDS[reply.status] || reply.status));
  box.append(messageBlock(reply.message || ""));
  const details = [];
  if (reply.status === "ok" && reply.path && reply.path.waypoints.length) {
    const p = reply.path;
    details.push(`path: ${p.waypoints.length} waypoints, ${p.length_m.toFixed(1)} m, cost ${p.cost.toFixed(1)}`);
  }
  if (reply.status === "ok" && reply.candidates && reply.candidates.length) {
    details.push("next candidates: " + reply.candidates.map((c) => `${c.id} (${c.probability.toFixed(2)})`).join(", "));
  }
  if (reply.status === "timeout" && reply.missing_services && reply.missing_services.length) {
    details.push("not alive: " + reply.missing_services.join(", "));
  }
  for (const line of details) box.append(el("div", { class: "details" }, line));
  if (reply.action === "observe" && reply.command_id) {
    box.dataset.command = reply.command_id;
    if (view.vantage) showVantageDetails(view.vantage);
  }
  if (reply.status === "clarify" && reply.candidates) {
    const choices = el("div", { class: "candidates" });
    for (const c of reply.candidates) {
      const button = el("button", { type: "button", class: "candidate", "data-id": c.id },
        `${c.index}) ${c.description} (p = ${c.probability.toFixed(2)})`);
      button.addEventListener("click", () => submit(String(c.index)));
      button.addEventListener("mouseenter", () => { view.highlight = c.id; redraw(); });
      button.addEventListener("mouseleave", () => { view.highlight = null; redraw(); });
      choices.append(button);
    }
    box.append(choices);
  }
  box.scrollIntoView({ block: "end" });
}

// An observe's reply gets its vantage pose in words, whichever of the two came first.
function showVantageDetails(vantage) {
  for (const box of document.querySelectorAll(".reply[data-command]")) {
    if (box.dataset.command !== vantage.command_id || box.querySelector(".view-details")) continue;
    const p = vantage.pose;
    box.append(el("div", { class: "details view-details" },
      `view: from (${p.x.toFixed(1)}, ${p.y.toFixed(1)}) facing ${Math.round(p.yaw * 180 / Math.PI)}°, ` +
      `${Math.round(vantage.visible_fraction * 100)}% of ${vantage.target}'s outline in sight, ${vantage.distance_m.toFixed(1)} m away`));
  }
}

function setUpChat() {
  const input = $("command");
  $("command-form").addEventListener("submit", (event) => {
    event.preventDefault();
    submit(input.value);
    input.value = "";
  });
  input.addEventListener("keydown", (event) => {
    if (event.key !== "ArrowUp" && event.key !== "ArrowDown") return;
    event.preventDefault();
    recall = Math.max(0, Math.min(sent.length, recall + (event.key === "ArrowUp" ? -1 : 1)));
    input.value = recall < sent.length ? sent[recall] : "";
  });
  $("stop").addEventListener("click", stopRobot);
  $("costmap-toggle").addEventListener("change", (event) => {
    view.costmapOn = event.target.checked;
    send({ type: "costmap", on: view.costmapOn });
    redraw();
  });
}

// ---- the status line -------------------------------------------------------------------------------
function showStatus() {
  const s = view.services;
  const line = $("status");
  line.replaceChildren();
  const robot = el("span", { class: "robot " + (s.robot_alive ? "online" : "offline") },
    `robot ${s.robot}: ${s.robot_alive ? "online" : "offline"} (${s.up} of ${s.of} services)`);
  line.append(robot);
  for (const service of s.services) {
    const recent = service.error && Date.now() - service.error.stamp_ns / 1e6 < 60000;
    const chip = el("span", { class: `service ${service.alive ? "alive" : "down"}${recent ? " warned" : ""}`,
      "data-service": service.name }, service.name + (service.alive ? "" : " down"));
    if (service.error) chip.title = `last error (${service.error.reason}): ${service.error.message}`;
    line.append(chip);
  }
  if (s.world_refused) line.append(el("span", { class: "service down" }, s.world_refused));
  $("gateway-banner").hidden = s.gateway_alive;
}

function showLegend(entries) {
  const legend = $("legend");
  legend.replaceChildren();
  for (const entry of entries || []) {
    const swatch = el("span", { class: "swatch" });
    swatch.style.background = entry.colour;
    if (entry.kind === "goal") { swatch.classList.add("dashed"); swatch.style.borderColor = entry.colour; }
    if (entry.kind === "landmark") { swatch.classList.add("outline"); swatch.style.borderColor = entry.colour; }
    if (["path", "view", "search"].includes(entry.kind)) swatch.classList.add("line");
    const item = el("li", {});
    item.append(swatch, document.createTextNode(entry.text));
    legend.append(item);
  }
}

// ---- the map ---------------------------------------------------------------------------------------
let drawPending = false;

function redraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    draw();
    const world = stats.worlds[stats.worlds.length - 1];
    if (world && world.drawn_ms === undefined && view.world && view.world.seq === world.seq) {
      world.drawn_ms = now();
      requestAnimationFrame(() => { world.painted_ms = now(); });
    }
  });
}

function centroid(points) {
  let x = 0, y = 0;
  for (const [px, py] of points) { x += px; y += py; }
  return [x / points.length, y / points.length];
}

function draw() {
  const world = view.world;
  const map = $("map");
  if (!world) return;
  $("map-empty").hidden = true;
  const f = TbsMap.frame(world);  // the map code the teach and study pages draw with too
  const { width, height, X, Y, pts, unit } = f;
  map.setAttribute("viewBox", f.viewBox);
  const layers = [];
  const byId = new Map(world.objects.map((o) => [o.id, o]));

  if (view.costmapOn && view.costmap) layers.push(costmapImage(view.costmap, X, Y));

  layers.push(TbsMap.objects(world, f));

  const g = view.grounding;
  if (g) {
    const heat = svg("g", { id: "goal-distribution" });
    for (const c of g.candidates) {
      const o = byId.get(c.id);
      // A candidate the robot all but rules out has no fill: its probability is in the object's tooltip.
      if (o && c.fill) heat.append(svg("polygon", { class: "candidate-fill", points: pts(o.polygon), fill: c.fill, "data-id": c.id }));
    }
    layers.push(heat);
    const marks = svg("g", { id: "marks" });
    if (g.path_landmark && byId.has(g.path_landmark.id)) {
      marks.append(svg("polygon", { class: "landmark-mark", points: pts(byId.get(g.path_landmark.id).polygon),
        stroke: "#00bcd4", "stroke-width": unit * 0.5, "data-mark": "landmark" }));
    }
    const goal = byId.get(g.goal.id);
    if (goal) {
      const [cx, cy] = centroid(goal.polygon);
      const grown = goal.polygon.map(([x, y]) => [cx + (x - cx) * 1.25 + Math.sign(x - cx) * 0.4,
        cy + (y - cy) * 1.25 + Math.sign(y - cy) * 0.4]);
      marks.append(svg("polygon", { class: "goal-mark", points: pts(grown), stroke: "#d62728",
        "stroke-width": unit * 0.4, "stroke-dasharray": `${unit * 1.2} ${unit * 0.8}`, "data-mark": "goal" }));
    }
    layers.push(marks);
  }
  if (view.highlight && byId.has(view.highlight)) {
    layers.push(svg("polygon", { class: "highlight", points: pts(byId.get(view.highlight).polygon), fill: "none",
      "stroke-width": unit * 0.6 }));
  }

  const plan = view.plan;
  if (plan && plan.waypoints.length > 1) {
    const path = svg("g", { id: "path" });
    path.append(svg("polyline", { class: "path", points: pts(plan.waypoints), stroke: "#00e5ff",
      "stroke-width": unit * 0.45, "data-command": plan.command_id }));
    const [ex, ey] = plan.waypoints[plan.waypoints.length - 1];
    path.append(svg("circle", { cx: X(ex), cy: Y(ey), r: unit * 0.7, fill: "#2ca02c" }));
    layers.push(path);
  }

  if (view.vantage) layers.push(vantageMarks(view.vantage, X, Y, unit));
  if (view.search) layers.push(searchMarks(view.search, X, Y, pts, unit));

  layers.push(TbsMap.labels(world, f));

  if (view.pose) layers.push(robotMark(view.pose, X, Y, unit));
  layers.push(scaleBar(width, height, unit));
  map.replaceChildren(...layers);
  stats.draws += 1;

  const info = [`world ${world.seq} (${world.mode}), ${world.objects.length} objects`];
  if (view.picked && byId.has(view.picked)) info.unshift(describe(view.picked).split("\n").join(" · "));
  if (view.pose) info.push(`robot at (${view.pose.x.toFixed(1)}, ${view.pose.y.toFixed(1)}), heading ${Math.round(view.pose.yaw * 180 / Math.PI)}°`);
  if (plan) info.push(`path ${plan.length_m.toFixed(1)} m to ${plan.goal}${plan.mode ? " " + plan.mode : ""}`);
  if (view.vantage) info.push(`vantage sees ${Math.round(view.vantage.visible_fraction * 100)}% of ${view.vantage.target}`);
  const search = view.search;
  if (search) {
    const state = search.running ? `step ${search.step}` : (search.ended === "found" ? `found ${search.found.id}` : search.ended);
    info.push(`search ${state}: ${Math.round(search.covered * 100)}% covered, ${search.driven_m.toFixed(1)} m driven`);
  }
  $("map-info").textContent = info.join(" · ");
}

const VIEW_COLOUR = "#b388ff", SEARCH_COLOUR = "#ff9800";

// An arrow-head at a pose, pointing the way it faces.
function heading(pose, X, Y, size) {
  const c = Math.cos(pose.yaw), s = Math.sin(pose.yaw);
  const corner = (fx, fy) => `${X(pose.x + size * (fx * c - fy * s)).toFixed(2)},${Y(pose.y + size * (fx * s + fy * c)).toFixed(2)}`;
  return [corner(1, 0), corner(-0.6, 0.55), corner(-0.3, 0), corner(-0.6, -0.55)].join(" ");
}

// Observe: the vantage pose facing the target, a dashed line of sight to it and the share in view.
function vantageMarks(vantage, X, Y, unit) {
  const group = svg("g", { id: "view", "data-command": vantage.command_id });
  const p = vantage.pose;
  if (vantage.target_centre) {
    const [tx, ty] = vantage.target_centre;
    group.append(svg("line", { id: "line-of-sight", x1: X(p.x), y1: Y(p.y), x2: X(tx), y2: Y(ty), stroke: VIEW_COLOUR,
      "stroke-width": unit * 0.3, "stroke-dasharray": `${unit} ${unit * 0.6}` }));
  }
  group.append(svg("polygon", { id: "vantage", points: heading(p, X, Y, unit * 2.2), fill: VIEW_COLOUR, stroke: "#000",
    "stroke-width": unit * 0.12 }));
  group.append(svg("text", { class: "mark-text", x: X(p.x), y: Y(p.y) + unit * 3.5, "font-size": unit * 2, "stroke-width": unit * 0.25 },
    `sees ${Math.round(vantage.visible_fraction * 100)}%`));
  return group;
}

// Search: the path driven so far, the next vantage point, and what it found.
function searchMarks(search, X, Y, pts, unit) {
  const group = svg("g", { id: "search", "data-command": search.command_id });
  if (search.driven.length > 1) {
    group.append(svg("polyline", { id: "driven", class: "path", points: pts(search.driven), stroke: SEARCH_COLOUR,
      "stroke-width": unit * 0.4 }));
  }
  if (search.next) {
    const n = search.next;
    group.append(svg("circle", { id: "next-vantage", cx: X(n.x), cy: Y(n.y), r: unit * 1.1, fill: "none",
      stroke: SEARCH_COLOUR, "stroke-width": unit * 0.35 }));
    group.append(svg("text", { class: "mark-text", x: X(n.x), y: Y(n.y) - unit * 2.2, "font-size": unit * 2, "stroke-width": unit * 0.25 },
      `next · ${Math.round(search.covered * 100)}% covered`));
  }
  if (search.found) {
    const [fx, fy] = search.found.centre;
    group.append(svg("circle", { id: "found", cx: X(fx), cy: Y(fy), r: unit * 2, fill: "none", stroke: "#3fb950",
      "stroke-width": unit * 0.5 }));
  }
  return group;
}

function robotMark(pose, X, Y, unit) {
  return svg("polygon", { id: "robot", points: heading(pose, X, Y, unit * 2.5), fill: "#ffffff", stroke: "#000",
    "stroke-width": unit * 0.15 });
}

function scaleBar(width, height, unit) {
  const target = width / 5;
  const magnitude = Math.pow(10, Math.floor(Math.log10(target)));
  const length = [1, 2, 5, 10].map((m) => m * magnitude).filter((l) => l <= target).pop() || magnitude;
  const x = unit * 3, y = height - unit * 3;
  const bar = svg("g", { class: "scale", id: "scale-bar" });
  bar.append(svg("line", { x1: x, y1: y, x2: x + length, y2: y, stroke: "#ddd", "stroke-width": unit * 0.4 }));
  bar.append(svg("text", { x: x + length / 2, y: y - unit * 1.2, "font-size": unit * 2.2, "text-anchor": "middle" }, `${length} m`));
  return bar;
}

function costmapImage(costmap, X, Y) {
  const canvas = document.createElement("canvas");
  canvas.width = costmap.width;
  canvas.height = costmap.height;
  const context = canvas.getContext("2d");
  const image = context.createImageData(costmap.width, costmap.height);
  const low = Math.log(costmap.low), span = Math.max(1e-9, Math.log(costmap.high) - low);
  for (let row = 0; row < costmap.height; row++) {
    for (let col = 0; col < costmap.width; col++) {
      const cost = costmap.costs[row * costmap.width + col];
      const at = ((costmap.height - 1 - row) * costmap.width + col) * 4;  // rows run north, images south
      if (cost === null) { image.data[at + 3] = 0; continue; }
      const t = (Math.log(cost) - low) / span;  // cheap (dark blue) to dear (yellow), on a log scale
      image.data[at] = 30 + 220 * t;
      image.data[at + 1] = 40 + 180 * t;
      image.data[at + 2] = 120 * (1 - t) + 30;
      image.data[at + 3] = 40 + 70 * t;
    }
  }
  context.putImageData(image, 0, 0);
  const [ox, oy] = costmap.origin;
  const w = costmap.width * costmap.resolution, h = costmap.height * costmap.resolution;
  return svg("image", { id: "costmap", href: canvas.toDataURL(), x: X(ox), y: Y(oy + h), width: w, height: h,
    preserveAspectRatio: "none", class: "costmap" });
}

function setUpTooltip() {
  const map = $("map"), tip = $("tooltip");
  map.addEventListener("mousemove", (event) => {
    const target = event.target.closest ? event.target.closest("[data-id]") : null;
    if (!target || !view.world) { tip.hidden = true; return; }
    tip.textContent = describe(target.getAttribute("data-id"));
    const frame = $("map-frame").getBoundingClientRect();
    tip.style.left = `${event.clientX - frame.left + 14}px`;
    tip.style.top = `${event.clientY - frame.top + 14}px`;
    tip.hidden = false;
  });
  map.addEventListener("mouseleave", () => { tip.hidden = true; });
}

function describe(id) {
  const o = view.world.objects.find((item) => item.id === id);
  if (!o) return id;
  const lines = [`object ${o.id}: ${o.label === null ? "unknown" : `${o.words} ${o.probability.toFixed(2)}`}`];
  if (o.labels.length > 1) lines.push(o.labels.map(([name, p]) => `${name} ${p.toFixed(2)}`).join(", "));
  const g = view.grounding;
  if (g) {
    const c = g.candidates.find((item) => item.id === id);
    if (c) lines.push(`goal probability ${c.probability.toFixed(2)}${g.goal.id === id ? " (the goal)" : ""}`);
    if (g.path_landmark && g.path_landmark.id === id) lines.push(`path landmark, p = ${g.path_landmark.probability.toFixed(2)}`);
  }
  return lines.join("\n");
}

// A click on an object: while a question is open, a candidate's click answers it with its id; any other
// click marks the object and names it under the map.
function setUpClicks() {
  TbsMap.onClick($("map"), (id) => {
    const open = [...document.querySelectorAll(".reply.clarify .candidate")].pop();
    const asked = open ? [...open.parentElement.querySelectorAll(".candidate")].map((b) => b.dataset.id) : [];
    if (asked.includes(id) && open.closest(".entry") === $("history").lastElementChild) { submit(id); return; }
    view.highlight = id;
    view.picked = id;
    redraw();
  });
}

setUpChat();
setUpTooltip();
setUpClicks();
connect();
