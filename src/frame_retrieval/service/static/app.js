// FRAME web page: plain JavaScript, no build step. Talks to the /v1 API of the service that serves it.
"use strict";
const $ = (id) => document.getElementById(id);
const state = { scene: null };

function token() { return $("token").value.trim(); }
function status(text, error) { const s = $("status"); s.textContent = text; s.className = error ? "error" : ""; }

async function api(path, body) {
  const headers = { "Accept": "application/json" };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  if (token()) headers["Authorization"] = "Bearer " + token();
  const r = await fetch(path, { method: body === undefined ? "GET" : "POST", headers,
                                body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = await r.json(); } catch (e) { data = { detail: r.statusText }; }
  if (!r.ok) {
    let msg = data && data.detail;
    if (Array.isArray(msg)) msg = msg.map((d) => (d.loc || []).join(".") + ": " + d.msg).join("; ");
    const err = new Error(r.status + ": " + msg);
    err.status = r.status;
    throw err;
  }
  return data;
}

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  for (const c of children) e.append(c);
  return e;
}
const SVG = "http://www.w3.org/2000/svg";
function svg(tag, attrs) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  return e;
}

function bar(value, neg) {
  const fill = el("div", { class: "fill" + (neg ? " neg" : "") });
  fill.style.width = (Math.max(0, Math.min(1, value)) * 100).toFixed(1) + "%";
  return el("div", { class: "track" }, fill);
}

async function loadScenes() {
  try {
    const data = await api("/v1/scenes");
    const sel = $("scene");
    sel.replaceChildren(...data.scenes.map((s) =>
      el("option", { value: s.scene_id }, `${s.scene_id} (${s.n_objects} objects)`)));
    const wanted = new URLSearchParams(location.search).get("scene");
    if (wanted) sel.value = wanted;
    status(`${data.scenes.length} scene(s). Type a query and press Ask.`);
    await loadPlan(sel.value);
  } catch (e) {
    status(e.status === 401 ? "This service needs a token: enter it above, then press Ask." : "Cannot list scenes: " + e.message, true);
  }
}

async function loadPlan(sceneId) {
  if (!sceneId) return;
  state.scene = await api("/v1/scenes/" + encodeURIComponent(sceneId));
  drawPlan([]);
}

function drawPlan(ranked) {
  const plan = $("plan");
  plan.replaceChildren();
  const scene = state.scene;
  if (!scene || !scene.objects.length) return;
  const rank = new Map(ranked.map((r, i) => [r.object_id, i + 1]));
  const xs = [], ys = [];
  for (const o of scene.objects) {
    xs.push(o.center[0] - o.size[0] / 2, o.center[0] + o.size[0] / 2);
    ys.push(o.center[1] - o.size[1] / 2, o.center[1] + o.size[1] / 2);
  }
  const pad = 1, x0 = Math.min(...xs) - pad, x1 = Math.max(...xs) + pad, y0 = Math.min(...ys) - pad, y1 = Math.max(...ys) + pad;
  plan.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);  // y up: draw at -y
  const u = Math.max(x1 - x0, y1 - y0) / 60;  // text sizes follow the scene's extent
  // rooms: the box around each room's objects (the store keeps room ids and types, no outlines)
  const types = new Map(scene.rooms.map((r) => [r.room_id, r.room_type]));
  const byRoom = new Map();
  for (const o of scene.objects) if (o.room) (byRoom.get(o.room) || byRoom.set(o.room, []).get(o.room)).push(o);
  for (const [room, objs] of byRoom) {
    const rx0 = Math.min(...objs.map((o) => o.center[0] - o.size[0] / 2)) - 0.3;
    const rx1 = Math.max(...objs.map((o) => o.center[0] + o.size[0] / 2)) + 0.3;
    const ry0 = Math.min(...objs.map((o) => o.center[1] - o.size[1] / 2)) - 0.3;
    const ry1 = Math.max(...objs.map((o) => o.center[1] + o.size[1] / 2)) + 0.3;
    plan.append(svg("rect", { class: "room", x: rx0, y: -ry1, width: rx1 - rx0, height: ry1 - ry0, "data-room-id": room }));
    const label = svg("text", { class: "room-label", x: rx0 + 0.4 * u, y: -ry1 + 1.6 * u, "font-size": 1.4 * u });
    label.textContent = types.get(room) || room;
    plan.append(label);
  }
  const hits = [];
  for (const o of scene.objects) {
    const r = rank.get(o.object_id);
    const box = svg("rect", {
      class: "obj" + (r ? " hit" : "") + (r === 1 ? " best" : ""),
      x: o.center[0] - o.size[0] / 2, y: -(o.center[1] + o.size[1] / 2),
      width: Math.max(o.size[0], 0.05), height: Math.max(o.size[1], 0.05), "data-object-id": o.object_id,
    });
    const tip = svg("title");
    tip.textContent = `${o.object_id}: ${o.category}${o.room ? " in " + (types.get(o.room) || o.room) : ""}` +
                      (r ? ` (rank ${r})` : "");
    box.append(tip);
    if (r) hits.push([box, o, r]); else plan.append(box);
  }
  hits.sort((a, b) => b[2] - a[2]);  // highlighted boxes last (the best on top), so they are drawn over the rest
  for (const [box, o, r] of hits) {
    plan.append(box);
    const t = svg("text", { class: "rank-label", x: o.center[0], y: -o.center[1], "font-size": 1.3 * u,
                            "text-anchor": "middle", "dominant-baseline": "central" });
    t.textContent = String(r);
    plan.append(t);
  }
}

function showDecomposition(d, answer) {
  const box = $("decomposition");
  box.className = "";
  const terms = el("div", { class: "terms" });
  const max = Math.max(1, ...Object.values(d.weights), ...Object.values(d.exclusions));
  for (const [a, w] of Object.entries(d.weights)) terms.append(el("span", { class: "term-name" }, a), bar(w / max), el("span", {}, w.toFixed(2)));
  for (const [a, w] of Object.entries(d.exclusions)) terms.append(el("span", { class: "term-name" }, "not " + a), bar(w / max, true), el("span", {}, w.toFixed(2)));
  const parts = [terms];
  if (!Object.keys(d.weights).length && !Object.keys(d.exclusions).length) parts.push(el("p", { class: "muted" }, "No attribute recognised."));
  if (d.unknown && d.unknown.length) parts.push(el("p", { class: "chips", id: "unknown" }, "Unknown words: ", ...d.unknown.map((u) => el("span", {}, u))));
  if (answer.dropped && answer.dropped.length) parts.push(el("p", { class: "muted" }, "No probe for: " + answer.dropped.join(", ")));
  const note = answer.note || d.note;
  if (note) parts.push(el("p", { class: "muted", id: "note" }, "Note: " + note));
  box.replaceChildren(...parts);
}

function showRanked(answer) {
  const byId = new Map((state.scene ? state.scene.objects : []).map((o) => [o.object_id, o]));
  const excluded = new Set(Object.keys(answer.exclusions));
  $("ranked").replaceChildren(...answer.ranked.map((r, i) => {
    const o = byId.get(r.object_id) || {};
    const terms = el("div", { class: "terms" });
    for (const [a, s] of Object.entries(r.evidence)) {
      terms.append(el("span", { class: "term-name" }, (excluded.has(a) ? "not " : "") + a), bar(s, excluded.has(a)), el("span", {}, s.toFixed(2)));
    }
    return el("li", { "data-object-id": r.object_id, id: i === 0 ? "top-answer" : `answer-${i + 1}` },
      el("div", { class: "obj-head" }, el("span", { class: "oid" }, r.object_id),
         el("span", { class: "muted" }, [o.category, o.room].filter(Boolean).join(" · ")),
         el("span", { class: "score" }, r.score.toFixed(3))),
      el("div", { class: "muted" }, o.short_caption || ""), terms);
  }));
}

async function ask(ev) {
  if (ev) ev.preventDefault();
  try {
    if (!$("scene").value) await loadScenes();
    const sceneId = $("scene").value;
    if (!state.scene || state.scene.scene_id !== sceneId) await loadPlan(sceneId);
    const body = { scene_id: sceneId, query: $("query").value, top_k: Number($("top").value) || 5 };
    if ($("backend").value) body.backend = $("backend").value;
    const t0 = performance.now();
    const answer = await api("/v1/query", body);
    showDecomposition(answer.decomposition, answer);
    showRanked(answer);
    drawPlan(answer.ranked);
    status(`${answer.ranked.length} object(s) ranked in ${(performance.now() - t0).toFixed(0)} ms.`);
    document.body.dataset.answered = "1";
  } catch (e) {
    status(e.status === 401 ? "The service needs a token (or the token is wrong): enter it above." : e.message, true);
  }
}

$("ask").addEventListener("submit", ask);
$("scene").addEventListener("change", () => loadPlan($("scene").value).then(() => ask()).catch((e) => status(e.message, true)));
$("token").addEventListener("change", () => { sessionStorage.setItem("frame-token", token()); loadScenes(); });
$("token").value = sessionStorage.getItem("frame-token") || new URLSearchParams(location.hash.slice(1)).get("token") || "";
loadScenes();
