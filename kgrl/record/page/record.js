// kgrl record, one stroke: draw demonstrations on a canvas of the task's size (x right, y up),
// each stroke sent to the local server as it ends: [[x, y, t (s), pressure], ...] in canvas units.
"use strict";
let state = null;      // the session, from the server
let stroke = null;     // the stroke being drawn: {points, device}
let busy = false;

function redraw() {
  kgrl.clear();
  if (!state) return;
  kgrl.polyline(state.standard, "rgba(220, 170, 60, 0.35)", 10);  // the stroke, faintly
  (state.drawn || []).forEach(d => kgrl.polyline(d, "rgba(31, 79, 160, 0.35)", 1.5));  // saved ones
  if (stroke) kgrl.polyline(stroke.points, "#1f4fa0", 2.5);
}
function show(s) {
  state = s;
  kgrl.setCanvas(s.canvas);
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
async function refresh() {
  const r = await kgrl.api("/api/state");
  if (r.ok) show(r.data);
}
async function post(path, body) {
  busy = true;
  try {
    const r = await kgrl.api(path, body || {});
    if (r.ok) { kgrl.message(""); show(r.data); } else await refresh();
  } finally { busy = false; }
}

kgrl.pointer({
  start(p, device) {
    if (!state || busy) return false;
    stroke = {points: [p], device};
    return true;
  },
  add(p) { stroke.points.push(p); redraw(); },
  end() { const s = stroke; stroke = null; post("/api/stroke", {points: s.points, device: s.device}); },
  cancel() { stroke = null; redraw(); },
});
document.getElementById("undo").onclick = () => post("/api/undo");
document.getElementById("clear").onclick = () => { stroke = null; kgrl.message(""); redraw(); };
refresh();
