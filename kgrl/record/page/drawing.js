// kgrl record, a drawing: its template drawn faintly, then demonstrations of the whole drawing,
// one stroke per pen lift, in any order. Each lift sends the take so far to the server, which
// assigns its strokes to the template's and saves it once every template stroke is drawn
// (or Done is pressed): kept when it fits, else shown here with what is wrong.
"use strict";
const COLOURS = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"];
const colour = j => COLOURS[j % COLOURS.length];
let state = null;     // the session, from the server
let take = [];        // strokes of the demonstration being drawn: [[x, y, t, p], ...]
let device = "mouse";
let current = null;   // the stroke under the pen
let pending = null;   // the server's assignment of the take so far
let verdict = null;   // the last saved take, shown until the pen goes down again
let inflight = false, wantDone = false;

function drawTemplate(highlight) {
  (state.template || []).forEach((s, j) => {
    const missing = highlight && highlight.missing.includes(j);
    kgrl.polyline(s.points, missing ? "rgba(210, 30, 30, 0.85)" : "rgba(220, 170, 60, 0.40)",
                  missing ? 12 : 10, missing ? [14, 10] : null);
    kgrl.dot(s.points[0], 6, "rgba(40, 160, 60, 0.9)");
    kgrl.arrow(s.points, "rgba(190, 130, 20, 0.9)", 14);
    const name = /^stroke[0-9]+$/.test(s.name) ? `${j + 1}` : `${j + 1} ${s.name}`;
    kgrl.label(s.points[0], missing ? `${name}: missing` : name, missing ? "#c00" : "#a07010");
  });
}
function drawTake(strokes, a) {  // the strokes coloured by the template stroke they are
  strokes.forEach((pts, i) => {
    const j = a ? a.template_of[i] : -1;
    if (a && j < 0) {
      kgrl.polyline(pts, "#d00", 4, [6, 5]); kgrl.dot(pts[0], 5, "#d00");
      kgrl.label(pts[0], `drawn ${i + 1}: extra`, "#c00");
    } else if (a && a.reversed[i]) {
      kgrl.polyline(pts, "#ff7f0e", 4); kgrl.arrow(pts, "#ff7f0e", 12);
      kgrl.label(pts[pts.length - 1], `drawn ${i + 1}: backwards`, "#c60");
    } else kgrl.polyline(pts, a ? colour(j) : "#1f4fa0", 2.5);
  });
}
function redraw() {
  kgrl.clear();
  if (!state) return;
  (state.drawn || []).forEach((demos, j) => demos.forEach(d => kgrl.polyline(d, colour(j) + "40", 1.2)));
  const shown = verdict && !take.length && !current ? verdict : null;
  drawTemplate(shown && !shown.kept ? shown.assignment : null);
  if (shown) drawTake(shown.strokes, shown.assignment);
  else drawTake(take.map(s => s.map(p => p.slice(0, 2))), pending && pending.n === take.length ? pending.a : null);
  if (current) kgrl.polyline(current, "#1f4fa0", 2.5);
}
function showVerdict(r) {
  const box = document.getElementById("verdict");
  box.hidden = !r;
  if (!r) return;
  box.className = r.kept ? "kept" : "flagged";
  const names = state.template.map(s => s.name);
  const order = r.assignment.template_of.map(j => (j >= 0 ? names[j] : "?")).join(", ");
  document.getElementById("verdict-title").textContent = r.kept
    ? `${r.take} kept: drawn in the order ${order}.`
    : `${r.take} does not fit: it is kept aside (rejected/), not learned from. Draw the drawing again.`;
  document.getElementById("problems").replaceChildren(...r.problems.map(t => {
    const li = document.createElement("li"); li.textContent = t; return li;
  }));
}
function show(s) {
  state = s;
  kgrl.setCanvas(s.canvas);
  document.getElementById("count").textContent = s.count;
  document.getElementById("total").textContent = s.n;
  document.getElementById("prompt").textContent = s.need_template
    ? "First draw the drawing itself, its template: every stroke, lifting the pen between them; then press Done."
    : (s.done ? "Done: every demonstration is recorded (more are welcome)."
       : `Draw the whole drawing over the faint one (${s.template.length} strokes, any order), ` +
         `${s.n - s.count} more time(s).`);
  document.getElementById("rejected").textContent = s.rejected
    ? `${s.rejected} demonstration(s) did not fit (kept aside in rejected/)` : "";
  document.getElementById("takes").replaceChildren(...s.takes.map(t => {
    const li = document.createElement("li");
    li.textContent = t.take + (t.unlike.length ? ` — ${t.unlike.join(", ")} unlike the others` : "");
    if (t.unlike.length) li.className = "outlier";
    const b = document.createElement("button");
    b.textContent = "Discard"; b.onclick = () => act("/api/discard", {take: t.take});
    li.appendChild(b);
    return li;
  }));
  const done = document.getElementById("done");
  done.hidden = !(s.done && s.count >= 2);
  document.getElementById("train").textContent = s.train;
  showLearn(s.learn);
  document.getElementById("done-take").textContent = s.need_template ? "Done: this is the drawing" : "Done";
  progress();
  redraw();
}
function progress() {
  const p = document.getElementById("progress");
  if (!state || state.need_template) { p.textContent = `Strokes drawn: ${take.length}`; return; }
  const m = state.template.length;
  let text = `Strokes drawn: ${take.length} of ${m}`;
  if (pending && pending.n === take.length && pending.a.missing.length && take.length)
    text += ` — still to draw: ${pending.a.missing.map(j => state.template[j].name).join(", ")}`;
  p.textContent = text;
}
let polling = false;
function showLearn(l) {  // with `kgrl record --learn RUN`: the learning's lines, then its picture
  const button = document.getElementById("learn");
  button.hidden = !l || !state || state.count < 2;
  if (!l) return;
  button.disabled = l.running;
  button.textContent = l.running ? "Learning…" : (l.run ? "Learn it again" : "Learn and draw it");
  const box = document.getElementById("learning");
  box.hidden = !l.run;
  if (!l.run) return;
  document.getElementById("learn-status").textContent = l.running
    ? `Learning every stroke, then drawing it with the simulated arm, in ${l.run}…`
    : (l.code === 0 ? `Learned and drawn: ${l.run}` : `The learning stopped (exit code ${l.code}): see its last lines.`);
  const pre = document.getElementById("learn-lines");
  pre.textContent = l.lines.join("\n");
  pre.scrollTop = pre.scrollHeight;
  const img = document.getElementById("learned");
  if (l.picture) {
    const src = "/api/learned.png?run=" + encodeURIComponent(l.run);
    if (img.getAttribute("src") !== src) img.src = src;
  }
  img.hidden = !l.picture;
  document.getElementById("deploy").hidden = !l.deploy;
  document.getElementById("deploy-command").textContent = l.deploy || "";
  if (l.running && !polling) { polling = true; setTimeout(poll, 1000); }
}
async function poll() {
  const r = await kgrl.api("/api/learn");
  polling = false;
  if (r.ok) showLearn(r.data);
  else setTimeout(poll, 2000);  // the message says why; try again
}
async function act(path, body) {
  const r = await kgrl.api(path, body);
  if (r.ok) { kgrl.message(""); verdict = null; showVerdict(null); show(r.data); }
  else { const s = await kgrl.api("/api/state"); if (s.ok) show(s.data); }
}
async function send(done) {  // the take so far: one request at a time
  if (inflight) { wantDone = wantDone || done; return; }
  if (!take.length) { kgrl.message("draw the drawing first", "error"); return; }
  inflight = true;
  const n = take.length;
  const body = {strokes: take.slice(0, n), device, done};
  const r = await kgrl.api(state.need_template ? "/api/template" : "/api/take", body);
  inflight = false;
  if (r.ok) {
    kgrl.message("");
    if (state.need_template || r.data.result) {
      take = take.slice(n);
      verdict = r.data.result || null;
      showVerdict(verdict);
      pending = null;
    } else pending = {n, a: r.data.pending.assignment};
    show(r.data);
  } else if (done) { pending = null; redraw(); }
  if (wantDone) { wantDone = false; if (take.length) send(true); }
  else if (take.length > n && !state.need_template) send(false);
}

kgrl.pointer({
  start(p, kind) {
    if (!state) return false;
    if (verdict && !take.length) { verdict = null; showVerdict(null); }
    device = kind; current = [p];
    return true;
  },
  add(p) { current.push(p); redraw(); },
  end() {
    take.push(current); current = null;
    progress(); redraw();
    if (!state.need_template) send(false);
  },
  cancel() { current = null; redraw(); },
});
document.getElementById("done-take").onclick = () => send(true);
document.getElementById("clear").onclick = () => {
  take = []; current = null; pending = null; verdict = null; showVerdict(null); kgrl.message(""); progress(); redraw();
};
document.getElementById("undo").onclick = () => act("/api/undo", {});
document.getElementById("learn").onclick = () => act("/api/learn", {});
document.addEventListener("keydown", ev => {
  if (ev.key === "Enter") send(true);
  if (ev.key === "Escape") document.getElementById("clear").click();
});
kgrl.api("/api/state").then(r => { if (r.ok) show(r.data); });
