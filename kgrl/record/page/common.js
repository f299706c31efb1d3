// kgrl record, shared by both pages: the canvas (canvas units, x right, y up), drawing on it,
// the pointer (mouse, pen, touch: PointerEvents) and the calls to the local server.
"use strict";
const kgrl = (() => {
  const canvas = document.getElementById("canvas");
  const ctx = canvas.getContext("2d");
  const size = {W: 600, H: 500};

  function setCanvas([W, H]) {
    size.W = W; size.H = H;
    if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
    canvas.style.aspectRatio = `${W} / ${H}`;
  }
  function toCanvas(ev) {  // page pixels -> canvas units, y up
    const r = canvas.getBoundingClientRect();
    return [(ev.clientX - r.left) / r.width * size.W, (1 - (ev.clientY - r.top) / r.height) * size.H];
  }
  function toPixels([x, y]) { return [x / size.W * canvas.width, (1 - y / size.H) * canvas.height]; }
  function polyline(points, style, width, dash) {
    if (!points || points.length < 1) return;
    ctx.save();
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.lineJoin = ctx.lineCap = "round";
    ctx.setLineDash(dash || []);
    ctx.beginPath();
    points.forEach((p, i) => { const [u, v] = toPixels(p); i ? ctx.lineTo(u, v) : ctx.moveTo(u, v); });
    if (points.length === 1) { const [u, v] = toPixels(points[0]); ctx.lineTo(u + 0.1, v); }
    ctx.stroke();
    ctx.restore();
  }
  function dot(p, r, style) {
    const [u, v] = toPixels(p);
    ctx.save(); ctx.fillStyle = style; ctx.beginPath(); ctx.arc(u, v, r, 0, 2 * Math.PI); ctx.fill(); ctx.restore();
  }
  function arrow(points, style, len) {  // an arrowhead at the end, along the last stretch
    if (!points || points.length < 2) return;
    const [u1, v1] = toPixels(points[points.length - 1]);
    let k = points.length - 2, u0, v0;
    do { [u0, v0] = toPixels(points[k]); k--; } while (k >= 0 && Math.hypot(u1 - u0, v1 - v0) < len);
    const a = Math.atan2(v1 - v0, u1 - u0);
    ctx.save(); ctx.fillStyle = style; ctx.beginPath(); ctx.moveTo(u1, v1);
    ctx.lineTo(u1 - len * Math.cos(a - 0.45), v1 - len * Math.sin(a - 0.45));
    ctx.lineTo(u1 - len * Math.cos(a + 0.45), v1 - len * Math.sin(a + 0.45));
    ctx.closePath(); ctx.fill(); ctx.restore();
  }
  function label(p, text, style) {  // beside p, kept inside the canvas
    const [u, v] = toPixels(p);
    ctx.save(); ctx.font = "bold 15px system-ui, sans-serif"; ctx.lineWidth = 4;
    const w = ctx.measureText(text).width;
    const x = Math.max(2, Math.min(u + 8, canvas.width - w - 4)), y = Math.max(16, Math.min(v - 8, canvas.height - 4));
    ctx.strokeStyle = "white"; ctx.strokeText(text, x, y);
    ctx.fillStyle = style; ctx.fillText(text, x, y); ctx.restore();
  }
  function clear() { ctx.clearRect(0, 0, canvas.width, canvas.height); }
  function message(text, kind) {
    const m = document.getElementById("message");
    m.textContent = text || "";
    m.className = kind || "";
  }
  async function api(path, body) {  // {ok, data}: the server's JSON answer, or an error shown
    try {
      const r = await fetch(path, body === undefined ? {} : {
        method: "POST", headers: {"Content-Type": "application/json"}, body: JSON.stringify(body)});
      let data;
      try { data = await r.json(); } catch (e) { data = {error: `the server answered ${r.status} ${r.statusText}`}; }
      if (!r.ok) message(data.error || `the server answered ${r.status}`, "error");
      return {ok: r.ok, data};
    } catch (e) {
      message("the recording server does not answer: " + e, "error");
      return {ok: false, data: {}};
    }
  }
  // The pointer: start(point, device) on a press, add(point) while it moves, end() on a lift.
  function pointer({start, add, end, cancel}) {
    let id = null;
    const pt = ev => {
      const [x, y] = toCanvas(ev);
      return [x, y, ev.timeStamp / 1000, ev.pointerType === "mouse" ? 0.5 : (ev.pressure || 0.5)];
    };
    canvas.addEventListener("pointerdown", ev => {
      if (id !== null || !start(pt(ev), ev.pointerType || "mouse")) return;
      id = ev.pointerId;
      canvas.setPointerCapture(ev.pointerId);
      ev.preventDefault();
    });
    canvas.addEventListener("pointermove", ev => {
      if (ev.pointerId !== id) return;
      const events = ev.getCoalescedEvents ? ev.getCoalescedEvents() : [];
      (events.length ? events : [ev]).forEach(e => add(pt(e)));
    });
    canvas.addEventListener("pointerup", ev => { if (ev.pointerId === id) { id = null; end(); } });
    canvas.addEventListener("pointercancel", ev => { if (ev.pointerId === id) { id = null; cancel(); } });
  }
  return {canvas, ctx, setCanvas, toCanvas, toPixels, polyline, dot, arrow, label, clear, message, api, pointer};
})();
