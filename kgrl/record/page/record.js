// kgrl record: draw demonstrations on a canvas of the task's size (x right, y up), each
// stroke sent to the local server as it ends: [[x, y, t (s), pressure], ...] in canvas units.
"use strict";
const canvas = document.getElementById("canvas");
const ctx = canvas.getContext("2d");
let state = null;      // the session, from the server
let stroke = null;     // the stroke being drawn: {points, device, id}
let busy = false;

function toCanvas(ev) {  // page pixels -> canvas units, y up
  const r = canvas.getBoundingClientRect();
  const [W, H] = state.canvas;
  return [(ev.clientX - r.left) / r.width * W, (1 - (ev.clientY - r.top) / r.height) * H];
}
function toPixels([x, y]) {
  const [W, H] = state.canvas;
  return [x / W * canvas.width, (1 - y / H) * canvas.height];
}
function polyline(points, style, width) {
  if (!points || points.length < 2) return;
  ctx.strokeStyle = style; ctx.lineWidth = width; ctx.lineJoin = ctx.lineCap = "round";
  ctx.beginPath();
  points.forEach((p, i) => { const [u, v] = toPixels(p); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
  ctx.stroke();
}
function redraw() {
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (!state) return;
  polyline(state.standard, "rgba(220, 170, 60, 0.35)", 10);  // the stroke, faintly
  (state.drawn || []).forEach(d => polyline(d, "rgba(31, 79, 160, 0.35)", 1.5));  // saved ones
  if (stroke) polyline(stroke.points, "#1f4fa0", 2.5);
}
function show(s) {
  state = s;
  const [W, H] = s.canvas;
  canvas.width = W; canvas.height = H;
  document.getElementById("count").textContent = s.count;
  document.getElementById("total").textContent = s.n;
  document.getElementById("prompt").textContent = s.need_standard
    ? "First draw the stroke to learn (the standard), in the direction it is drawn."
    : (s.done ? "Done: every demonstration is recorded." :
       `Draw the stroke "${s.name}" over the faint one, once per demonstration.`);
  const list = document.getElementById("demos");
  list.replaceChildren(...s.demos.map(d => {
    const li = document.createElement("li");
    li.textContent = d.file + (d.outlier ? " — unlike the others" : "");
    if (d.outlier) {
      li.className = "outlier";
      const b = document.createElement("button");
      b.textContent = "Discard"; b.dataset.file = d.file;
      b.onclick = () => post("/api/discard", {file: d.file});
      li.appendChild(b);
    }
    return li;
  }));
  const done = document.getElementById("done");
  done.hidden = !(s.done && s.count >= 2);
  if (!done.hidden) {
    document.getElementById("preview").src = "/api/preview.png?count=" + s.count + "&t=" + Date.now();
    document.getElementById("train").textContent = s.train;
  }
  redraw();
}
async function post(path, body) {
  busy = true;
  try {
    const r = await fetch(path, {method: "POST", headers: {"Content-Type": "application/json"},
                                 body: JSON.stringify(body || {})});
    const s = await r.json();
    if (!r.ok) { message(s.error); const again = await fetch("/api/state"); show(await again.json()); }
    else { message(""); show(s); }
  } catch (e) { message("the recording server does not answer: " + e); }
  finally { busy = false; }
}
function message(text) { document.getElementById("message").textContent = text || ""; }

canvas.addEventListener("pointerdown", ev => {
  if (!state || busy) return;
  canvas.setPointerCapture(ev.pointerId);
  stroke = {points: [], device: ev.pointerType || "mouse", id: ev.pointerId};
  add(ev);
});
canvas.addEventListener("pointermove", ev => {
  if (!stroke || ev.pointerId !== stroke.id) return;
  const events = ev.getCoalescedEvents ? ev.getCoalescedEvents() : [ev];
  (events.length ? events : [ev]).forEach(add);
  redraw();
});
function add(ev) {
  const [x, y] = toCanvas(ev);
  const p = ev.pointerType === "mouse" ? 0.5 : (ev.pressure || 0.5);
  stroke.points.push([x, y, ev.timeStamp / 1000, p]);
}
function end(ev) {
  if (!stroke || ev.pointerId !== stroke.id) return;
  const s = stroke; stroke = null;
  post("/api/stroke", {points: s.points, device: s.device});
}
canvas.addEventListener("pointerup", end);
canvas.addEventListener("pointercancel", () => { stroke = null; redraw(); });
document.getElementById("undo").onclick = () => post("/api/undo");
document.getElementById("clear").onclick = () => { stroke = null; message(""); redraw(); };
fetch("/api/state").then(r => r.json()).then(show).catch(e => message("cannot load: " + e));
