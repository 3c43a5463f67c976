// The teach page (/teach?profile=NAME) and the study page (/study): a scene drawn with the console's map
// code (map.js), questions answered by clicking an object, each answer kept by the console at once.
"use strict";

const $ = (id) => document.getElementById(id);
const query = new URLSearchParams(location.search);

function el(tag, attrs, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

async function call(path, body) {
  const options = body === undefined ? {} : { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body) };
  let response;
  try {
    response = await fetch(path, options);
  } catch (error) {
    throw new Error("the console cannot be reached (is `tbsnav console` still running?); nothing was lost: " +
      "answer again when it is back");
  }
  const data = await response.json().catch(() => ({ error: `the console answered ${response.status}` }));
  if (!response.ok) throw new Error(data.error || `the console answered ${response.status}`);
  return data;
}

function say(text, kind) {
  const box = $("message");
  box.textContent = text;
  box.className = kind || "";
}

// The scene, its objects clickable; marks: [{id, kind}] outlined; paths: [{mode, waypoints, colour}].
function drawScene(world, pose, marks, paths) {
  const map = $("map");
  const f = TbsMap.frame(world);
  map.setAttribute("viewBox", f.viewBox);
  const layers = [TbsMap.objects(world, f)];
  const byId = new Map(world.objects.map((o) => [o.id, o]));
  const marked = TbsMap.svg("g", { id: "marks", "pointer-events": "none" });
  for (const mark of marks || []) {
    const o = byId.get(mark.id);
    if (o) marked.append(TbsMap.svg("polygon", { class: "mark " + mark.kind, points: f.pts(o.polygon), fill: "none",
      stroke: "#d62728", "stroke-width": f.unit * 0.6, "data-mark": mark.kind }));
  }
  layers.push(marked);
  const drawn = TbsMap.svg("g", { id: "paths", "pointer-events": "none" });
  for (const path of paths || []) {
    if (!path.waypoints || path.waypoints.length < 2) continue;
    drawn.append(TbsMap.svg("polyline", { class: "path", points: f.pts(path.waypoints), stroke: path.colour, fill: "none",
      "stroke-width": f.unit * 0.45, "data-mode": path.mode }));
  }
  layers.push(drawn);
  layers.push(TbsMap.labels(world, f));
  if (pose) layers.push(TbsMap.robot(pose, f));
  map.replaceChildren(...layers);
  $("map-empty").hidden = true;
}

// ---- teach ---------------------------------------------------------------------------------------
const teach = { profile: null, prompt: null, shownAt: 0, busy: false, relation: query.get("relation") };

function showCounts(counts, enough) {
  const body = $("counts-body");
  body.replaceChildren();
  let ready = false;
  for (const [relation, row] of Object.entries(counts)) {
    const tr = el("tr", { "data-relation": relation });
    tr.append(el("th", { scope: "row" }, relation), el("td", { class: "train" }, String(row.train)),
      el("td", { class: "heldout" }, String(row.heldout)), el("td", { class: "none" }, String(row.none)),
      el("td", { class: "enough" }, row.train >= enough ? "enough" : `${enough - row.train} to go`));
    if (row.train >= enough) ready = true;
    body.append(tr);
  }
  $("retrain").disabled = !ready;
}

async function nextPrompt() {
  const relation = teach.relation ? `&relation=${encodeURIComponent(teach.relation)}` : "";
  const data = await call(`/teach/prompt?profile=${encodeURIComponent(teach.profile)}${relation}`);
  teach.prompt = data.prompt;
  $("prompt").textContent = data.prompt.words;
  $("prompt").dataset.relation = data.prompt.relation;
  $("prompt").dataset.split = data.prompt.split;
  $("stored").textContent = `answers are kept in ${data.file}`;
  showCounts(data.counts, data.enough);
  drawScene(data.world, data.pose, [], []);
  teach.shownAt = performance.now();
}

async function answerTeach(id) {
  if (teach.busy || !teach.prompt) return;
  teach.busy = true;
  try {
    const seconds = (performance.now() - teach.shownAt) / 1000;
    const kept = await call("/teach/answer", { profile: teach.profile, token: teach.prompt.token, answer: id, seconds });
    const answers = kept.kept === 1 ? "1 answer" : `${kept.kept} answers`;
    say(`kept (${id === null ? "none fits" : "object " + id}, ${kept.split}); ${answers} in your profile`, "ok");
    $("answered").textContent = String(kept.kept);
    showCounts(kept.counts, kept.enough);
    await nextPrompt();
  } catch (error) {
    say(error.message, "error");
  } finally {
    teach.busy = false;
  }
}

function percent(value) { return value === null || value === undefined ? "–" : `${Math.round(value * 100)}%`; }

function showTraining(training) {
  $("training-state").textContent = training.state === "idle" ? "" : `${training.state}: ${training.message}`;
  $("training-state").dataset.state = training.state;
  $("training-log").textContent = training.log.join("\n");
  const table = $("comparison-body");
  table.replaceChildren();
  const c = training.comparison;
  $("comparison").hidden = !c;
  if (!c) return;
  for (const [relation, row] of Object.entries(c.relations)) {
    const tr = el("tr", { "data-relation": relation });
    tr.append(el("th", { scope: "row" }, relation), el("td", {}, String(row.examples)),
      el("td", { class: "profile" }, percent(row.profile)), el("td", { class: "shipped" }, percent(row.shipped)));
    table.append(tr);
  }
  const all = el("tr", { "data-relation": "all" });
  all.append(el("th", { scope: "row" }, "all held-out"), el("td", {}, String(c.examples)),
    el("td", { class: "profile" }, percent(c.profile)), el("td", { class: "shipped" }, percent(c.shipped)));
  table.append(all);
}

async function retrain() {
  try {
    let status = await call("/teach/train", { profile: teach.profile });
    showTraining(status.training);
    while (status.training.state === "running") {
      await new Promise((resolve) => setTimeout(resolve, 500));
      status = await call(`/teach/status?profile=${encodeURIComponent(teach.profile)}`);
      showTraining(status.training);
    }
  } catch (error) {
    say(error.message, "error");
  }
}

function startTeach() {
  teach.profile = query.get("profile");
  if (!teach.profile) {
    $("profile-form").hidden = false;
    $("profile-form").addEventListener("submit", (event) => {
      event.preventDefault();
      const name = $("profile").value.trim();
      if (name) location.search = `?profile=${encodeURIComponent(name)}`;
    });
    say("Type your profile name to start: your answers are kept under it.");
    return;
  }
  $("profile-name").textContent = "· " + teach.profile;
  TbsMap.onClick($("map"), (id) => answerTeach(id),
    () => say("That click is on no object: click inside one of the shapes, or press “None fits”.", "error"));
  $("none-fits").addEventListener("click", () => answerTeach(null));
  $("retrain").addEventListener("click", retrain);
  nextPrompt().catch((error) => say(error.message, "error"));
  call(`/teach/status?profile=${encodeURIComponent(teach.profile)}`).then((s) => showTraining(s.training)).catch(() => {});
}

// ---- study ---------------------------------------------------------------------------------------
const MODE_COLOURS = { quickly: "#00e5ff", covertly: "#ff9800" };
const study = { participant: null, device: null, state: null, current: null, shownAt: 0, busy: false };

function deviceKey(participant) {
  const name = `tbsnav-study-device:${participant}`;
  let key = localStorage.getItem(name);
  if (!key) {
    const bytes = new Uint8Array(12);
    crypto.getRandomValues(bytes);
    key = [...bytes].map((b) => b.toString(16).padStart(2, "0")).join("");
    localStorage.setItem(name, key);
  }
  return key;
}

function firstOpen(state) {
  return state.items.find((item) => !("your_goal" in item) ||
    state.modes.some((mode) => !(mode in item.ratings) && item.paths[mode] && !item.paths[mode].error));
}

function showStudy(state) {
  study.state = state;
  $("study-name").textContent = `· ${state.study} · ${state.participant}`;
  const problems = $("problems");
  problems.replaceChildren(...state.problems.map((p) => el("li", {}, p)));
  problems.hidden = state.problems.length === 0;
  const item = firstOpen(state);  // the commands in order; a reload resumes at the first not done
  const done = state.items.filter((i) => isDone(state, i)).length;
  $("progress").textContent = `${done} of ${state.items.length} commands answered`;
  if (!item) {
    study.current = null;
    $("command-text").textContent = "";
    $("command-text").dataset.item = "";
    $("step").textContent = "Thank you: every command is answered. You may close this page.";
    $("step").dataset.step = "done";
    $("none-fits").hidden = true;
    $("ratings").replaceChildren();
    return;
  }
  if (study.current !== item.id) study.shownAt = performance.now();
  study.current = item.id;
  $("command-text").textContent = `“${item.text}”`;
  $("command-text").dataset.item = item.id;
  const scene = state.scenes[item.scene];
  if (!("your_goal" in item)) {
    $("step").textContent = "Click the object you think this command means (or “None fits”).";
    $("step").dataset.step = "goal";
    $("none-fits").hidden = false;
    $("ratings").replaceChildren();
    drawScene(scene.world, scene.pose, [], []);
    return;
  }
  $("step").textContent = `Your goal: ${item.your_goal === null ? "none fits" : "object " + item.your_goal}. ` +
    "Now rate each planned path: does it go the way its mode says and keep to the command?";
  $("step").dataset.step = "rate";
  $("none-fits").hidden = true;
  const paths = [];
  const ratings = $("ratings");
  ratings.replaceChildren();
  for (const mode of state.modes) {
    const path = item.paths[mode];
    const box = el("fieldset", { class: "rating", "data-mode": mode });
    box.append(el("legend", {}, `Path “${mode}” (${mode === "covertly" ? "hidden from view" : "fast and short"})`));
    const swatch = el("span", { class: "swatch line" });
    swatch.style.background = MODE_COLOURS[mode];
    box.append(swatch);
    if (!path || path.error || !path.waypoints) {
      box.append(el("span", {}, `no path was planned in this mode${path && path.error ? ": " + path.error : ""}`));
    } else {
      paths.push({ mode, waypoints: path.waypoints, colour: MODE_COLOURS[mode] || "#fff" });
      for (const [conform, words] of [[true, "Conform"], [false, "Not conform"]]) {
        const button = el("button", { type: "button", "data-conform": String(conform),
          "aria-pressed": String(item.ratings[mode] === conform) }, words);
        button.addEventListener("click", () => rate(item.id, mode, conform));
        box.append(button);
      }
    }
    ratings.append(box);
  }
  drawScene(scene.world, scene.pose, item.your_goal ? [{ id: item.your_goal, kind: "yours" }] : [], paths);
}

function isDone(state, item) {
  return "your_goal" in item &&
    state.modes.every((mode) => mode in item.ratings || !item.paths[mode] || item.paths[mode].error);
}

async function studyCall(path, body) {
  if (study.busy) return;
  study.busy = true;
  try {
    const state = await call(path, { participant: study.participant, device: study.device, ...body });
    say("kept", "ok");
    showStudy(state);
  } catch (error) {
    say(error.message, "error");
  } finally {
    study.busy = false;
  }
}

function markGoal(id) {
  const item = study.state && study.state.items.find((i) => i.id === study.current);
  if (!item) return;
  if ("your_goal" in item) { say("Your goal for this command is kept; rate the paths now.", "error"); return; }
  studyCall("/study/goal", { item: item.id, goal: id, seconds: (performance.now() - study.shownAt) / 1000 });
}

function rate(itemId, mode, conform) { studyCall("/study/rate", { item: itemId, mode, conform }); }

async function begin(participant) {
  study.participant = participant;
  study.device = deviceKey(participant);
  try {
    const state = await call(`/study/state?participant=${encodeURIComponent(participant)}&device=${study.device}`);
    localStorage.setItem("tbsnav-study-participant", participant);
    $("participant-form").hidden = true;
    $("question").hidden = false;
    say("");
    showStudy(state);
  } catch (error) {
    $("participant-form").hidden = false;
    say(error.message, "error");
  }
}

function startStudy() {
  TbsMap.onClick($("map"), (id) => markGoal(id), () => {
    if ($("step").dataset.step === "goal") say("That click is on no object: click inside one of the shapes, or press “None fits”.", "error");
  });
  $("none-fits").addEventListener("click", () => markGoal(null));
  $("participant-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const id = $("participant").value.trim();
    if (id) begin(id);
  });
  const known = query.get("participant") || localStorage.getItem("tbsnav-study-participant");
  if (known) begin(known);
  else say("Type the participant id the organiser gave you.");
}

if (document.body.dataset.page === "teach") startTeach();
else startStudy();
