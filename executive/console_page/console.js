// The operator console: speaks the executive's own line protocol over a websocket (instructions out as text
// lines, events in as JSON); camera frames come as binary messages: 4-byte header length, JSON header, JPEG.
"use strict";

const $ = (id) => document.getElementById(id);
const canvas = $("camera");
const context = canvas.getContext("2d");
const MAX_LIST_ITEMS = 200;
const GREEN = "#00c853", RED = "#e53935", BLUE = "#1e88e5", AMBER = "#ffb300";

// What the page shows; window.consoleState lets a test (or a curious operator) read it.
const state = { image: null, overlay: {}, stages: [], frameLatenciesMs: [], captures: [], framesShown: 0, client: null };
window.consoleState = state;
let socket = null;

function connect() {
  showConnection("connecting");
  socket = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/socket`);
  socket.binaryType = "arraybuffer";
  socket.onmessage = (message) => {
    if (typeof message.data === "string") onEvent(JSON.parse(message.data));
    else onFrame(message.data);
  };
  socket.onclose = () => {
    showConnection("disconnected");
    setTimeout(connect, 1000);  // the executive may be restarting: keep trying
  };
}

function send(line) {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(line);
}

function showConnection(text) {
  const badge = $("connection");
  badge.dataset.state = text;
  badge.textContent = text;
}

function onEvent(event) {
  switch (event.event) {
    case "console": return onHello(event);
    case "history": return event.events.forEach(onEvent);
    case "state": return showState(event);
    case "ack": return showAck(event);
    case "cycle": return startCycle(event);
    case "attempt": return showAttempt(event);
    case "stage": return showStage(event);
    case "result": return showResult(event);
  }
}

function onHello(hello) {
  state.client = hello.client;
  [canvas.width, canvas.height] = hello.image_size;
  const picker = $("category");
  picker.replaceChildren(...hello.categories.map((name) => new Option(name, name)));
  picker.disabled = $("grasp").disabled = hello.categories.length === 0;
  picker.title = hello.detector_error || "";
  $("tree").replaceChildren(...hello.tree.map((node) => {
    const item = document.createElement("li");
    item.style.paddingLeft = `${node.depth * 14 + 4}px`;
    item.innerHTML = `${escape(node.name)} <span class="kind">${escape(node.kind)}</span>`;
    return item;
  }));
  if (hello.auth_required) {
    const token = new URLSearchParams(location.hash.slice(1)).get("token") || prompt("Token of this executive");
    send(`auth ${token || ""}`);
  }
  send("subscribe");  // every client's events, not only this page's own acks and results
  showConnection("connected");
  draw();
}

function onFrame(buffer) {
  const headerLength = new DataView(buffer).getUint32(0);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, headerLength)));
  const jpeg = new Blob([new Uint8Array(buffer, 4 + headerLength)], { type: "image/jpeg" });
  createImageBitmap(jpeg).then((bitmap) => {
    if (state.image) state.image.close();
    state.image = bitmap;
    draw();
    // Capture and display are on the same machine's clock: the difference is the whole way to the screen.
    const latency = Date.now() - header.captured_ms;
    state.frameLatenciesMs.push(latency);
    state.captures.push({ source: header.source, captured_ms: header.captured_ms });
    if (state.captures.length > 1000) { state.frameLatenciesMs.shift(); state.captures.shift(); }
    state.framesShown += 1;
    $("frame-info").textContent = `${header.source} frame, robot t ${header.stamp.toFixed(2)} s, ${latency.toFixed(0)} ms to screen`;
  });
}

function draw() {
  if (state.image) context.drawImage(state.image, 0, 0, canvas.width, canvas.height);
  else { context.fillStyle = "#222"; context.fillRect(0, 0, canvas.width, canvas.height); }
  const overlay = state.overlay;
  context.lineWidth = Math.max(2, canvas.width / 320);
  if (overlay.outline && overlay.outline.length) {
    context.strokeStyle = GREEN;
    context.beginPath();
    overlay.outline.forEach(([u, v], i) => (i ? context.lineTo(u, v) : context.moveTo(u, v)));
    context.closePath();
    context.stroke();
  }
  if (overlay.box) {
    const [u0, v0, u1, v1] = overlay.box;
    context.strokeStyle = AMBER;
    context.strokeRect(u0, v0, u1 - u0, v1 - v0);
  }
  drawGrasp(overlay.raw, RED);
  drawGrasp(overlay.corrected, BLUE);
}

// The rectangle of executive/images.py grasp_corners: width along the closing axis, half of it across.
function drawGrasp(grasp, colour) {
  if (!grasp) return;
  const along = [Math.cos(grasp.angle) * grasp.width / 2, Math.sin(grasp.angle) * grasp.width / 2];
  const across = [-Math.sin(grasp.angle) * grasp.width / 4, Math.cos(grasp.angle) * grasp.width / 4];
  const corner = (a, b) => [grasp.u + a * along[0] + b * across[0], grasp.v + a * along[1] + b * across[1]];
  const corners = [corner(-1, -1), corner(1, -1), corner(1, 1), corner(-1, 1)];
  context.strokeStyle = colour;
  context.beginPath();
  corners.forEach(([u, v], i) => (i ? context.lineTo(u, v) : context.moveTo(u, v)));
  context.closePath();
  context.stroke();
  context.lineWidth *= 2;  // the jaws, as on --save-images
  for (const [a, b] of [[0, 3], [1, 2]]) {
    context.beginPath();
    context.moveTo(...corners[a]);
    context.lineTo(...corners[b]);
    context.stroke();
  }
  context.lineWidth /= 2;
}

// A displayed position -> camera pixel, whatever size the page gives the canvas.
canvas.addEventListener("click", (click) => {
  const box = canvas.getBoundingClientRect();
  const u = Math.min(canvas.width - 1, Math.max(0, Math.floor((click.clientX - box.left) / box.width * canvas.width)));
  const v = Math.min(canvas.height - 1, Math.max(0, Math.floor((click.clientY - box.top) / box.height * canvas.height)));
  send(`click ${u} ${v}`);
});
$("grasp").addEventListener("click", () => send(`grasp ${$("category").value}`));
$("cancel").addEventListener("click", () => send("cancel"));
$("stop").addEventListener("click", () => send("stop"));

function showState(update) {
  const items = $("tree").children;
  for (let i = 0; i < items.length && i < update.statuses.length; i++) items[i].dataset.status = update.statuses[i];
  $("running").textContent = update.running ? describe(update.running) : "nothing";
  $("queue").replaceChildren(...update.queued.map((instruction) => listItem(describe(instruction))));
}

function describe(instruction) {
  const what = instruction.op === "click" ? `click ${instruction.u} ${instruction.v}` : `grasp ${instruction.category}`;
  return `#${instruction.id} ${what}`;
}

function showAck(ack) {
  let text;
  if (!ack.accepted) text = `rejected ${ack.line ? `"${ack.line}"` : ack.op || ""}: ${ack.reason} (${ack.message})`;
  else if (ack.op === "click" || ack.op === "grasp") text = `accepted ${describe(ack)}, ${ack.queued} ahead`;
  else text = `accepted #${ack.id} ${ack.op}${ack.cancels !== undefined ? ` cancels ${[].concat(ack.cancels).join(", ") || "nothing"}` : ""}`;
  prepend($("acks"), listItem(text, ack.accepted ? "accepted" : "rejected", ack));
}

function startCycle(cycle) {
  state.stages = [];
  state.overlay = {};
  showTimeline();
  draw();
}

function showStage(stage) {
  if (stage.status === "running") {
    state.stages.push({ stage: stage.stage, status: "running" });
  } else {
    const row = [...state.stages].reverse().find((s) => s.stage === stage.stage && s.status === "running");
    if (row) Object.assign(row, { status: stage.status, ms: stage.duration_ms, robot_s: stage.robot_s, reason: stage.reason });
    if (stage.target) Object.assign(state.overlay, { outline: stage.target.outline, box: stage.target.detection && stage.target.detection.box });
    if ("raw_grasp" in stage) showGrasps(stage);
  }
  showTimeline();
}

function showAttempt(attempt) {
  if (attempt.attempt > 1) state.stages.push({ stage: `attempt ${attempt.attempt}`, status: "attempt" });
  showTimeline();
}

function showGrasps(event) {
  state.overlay.raw = event.raw_grasp && event.raw_grasp.pixels;
  state.overlay.corrected = event.corrected_grasp && event.corrected_grasp.pixels;
  draw();
}

function showTimeline() {
  const longest = Math.max(1, ...state.stages.map((s) => s.ms || 0));
  $("timeline").tBodies[0].replaceChildren(...state.stages.map((s) => {
    const row = document.createElement("tr");
    row.dataset.status = s.status;
    if (s.status === "attempt") {
      row.innerHTML = `<th colspan="3">${escape(s.stage)}</th>`;
      return row;
    }
    const duration = s.ms === undefined ? "running" : `${s.ms.toFixed(0)} ms (robot ${s.robot_s.toFixed(2)} s)`;
    row.innerHTML = `<td>${escape(s.stage)}</td><td>${escape(duration)}${s.reason ? ` <span class="failure">${escape(s.reason)}</span>` : ""}</td>` +
      `<td class="bar"><span style="width:${((s.ms || 0) / longest * 100).toFixed(1)}%"></span></td>`;
    return row;
  }));
}

function showResult(result) {
  if (result.raw_grasp !== undefined) showGrasps(result);
  const why = result.success ? "success" : `failure: ${result.reason}${result.message ? ` (${result.message})` : ""}`;
  const took = Object.values(result.timings_ms || {}).reduce((a, b) => a + b, 0);
  prepend($("results"), listItem(`${describe({ id: result.id, ...result.instruction })}: ${why}, ${result.attempts} attempt(s), ${took.toFixed(0)} ms`,
    result.success ? "success" : "failure", result));
}

function listItem(text, className, event) {
  const item = document.createElement("li");
  item.textContent = text;
  if (className) item.className = className;
  if (event && event.id !== undefined) item.dataset.id = event.id;
  return item;
}

function prepend(list, item) {
  list.prepend(item);
  while (list.children.length > MAX_LIST_ITEMS) list.lastChild.remove();
}

function escape(text) {
  return String(text).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
}

connect();
