// Small canvas line plots: axes, ticks, a legend. No library.
"use strict";

const Plot = (() => {
  function niceStep(span, n) {
    const raw = span / Math.max(1, n);
    const mag = Math.pow(10, Math.floor(Math.log10(raw || 1)));
    const f = raw / mag;
    return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
  }

  function fmt(v) {
    const a = Math.abs(v);
    if (a >= 10000) return (v / 1000).toFixed(0) + "k";
    if (a >= 100 || Number.isInteger(v)) return String(Math.round(v));
    return v.toFixed(a >= 10 ? 1 : 2);
  }

  // series: [{name, color, points: [[x, y], ...], step: bool}]
  function draw(canvas, series, opts = {}) {
    const ctx = canvas.getContext("2d");
    const W = canvas.width, H = canvas.height;
    const pad = { l: 44, r: 10, t: 18, b: 24 };
    ctx.clearRect(0, 0, W, H);
    let xmin = Infinity, xmax = -Infinity, ymin = Infinity, ymax = -Infinity, count = 0;
    for (const s of series) {
      for (const [x, y] of s.points) {
        if (y === null || y === undefined || !isFinite(y)) continue;
        xmin = Math.min(xmin, x); xmax = Math.max(xmax, x);
        ymin = Math.min(ymin, y); ymax = Math.max(ymax, y);
        count++;
      }
    }
    canvas.dataset.points = String(count);
    ctx.font = "11px system-ui, sans-serif";
    if (!count) {
      ctx.fillStyle = "#9ca3af";
      ctx.fillText(opts.empty || "no data yet", pad.l, H / 2);
      return;
    }
    if (opts.ymin !== undefined) ymin = Math.min(ymin, opts.ymin);
    if (opts.ymax !== undefined) ymax = Math.max(ymax, opts.ymax);
    if (opts.xmin !== undefined) xmin = Math.min(xmin, opts.xmin);
    if (xmax === xmin) xmax = xmin + 1;
    if (opts.integer) { ymax = Math.max(ymax, ymin + 1); xmax = Math.max(xmax, xmin + 1); }
    if (ymax === ymin) { if (opts.ymin !== undefined && ymin === opts.ymin) ymax = ymin + 1; else { ymax += 0.5; ymin -= 0.5; } }
    const px = (x) => pad.l + 4 + (x - xmin) / (xmax - xmin) * (W - pad.l - pad.r - 8);
    const py = (y) => H - pad.b - 4 - (y - ymin) / (ymax - ymin) * (H - pad.t - pad.b - 8);
    // grid and ticks
    ctx.strokeStyle = "#eceef1"; ctx.fillStyle = "#6b7280"; ctx.lineWidth = 1;
    const ys = Math.max(opts.integer ? 1 : 0, niceStep(ymax - ymin, 4));
    for (let y = Math.ceil(ymin / ys) * ys; y <= ymax + 1e-9; y += ys) {
      ctx.beginPath(); ctx.moveTo(pad.l, py(y)); ctx.lineTo(W - pad.r, py(y)); ctx.stroke();
      ctx.fillText(fmt(y), 4, py(y) + 4);
    }
    const xs = Math.max(opts.integer ? 1 : 0, niceStep(xmax - xmin, 5));
    for (let x = Math.ceil(xmin / xs) * xs; x <= xmax + 1e-9; x += xs) {
      ctx.beginPath(); ctx.moveTo(px(x), pad.t); ctx.lineTo(px(x), H - pad.b); ctx.stroke();
      ctx.fillText(fmt(x), px(x) - 8, H - 8);
    }
    ctx.strokeStyle = "#9ca3af";
    ctx.strokeRect(pad.l, pad.t, W - pad.l - pad.r, H - pad.t - pad.b);
    if (opts.xlabel) ctx.fillText(opts.xlabel, W - pad.r - ctx.measureText(opts.xlabel).width, H - 8);
    // lines
    let lx = pad.l + 4;
    for (const s of series) {
      ctx.strokeStyle = s.color; ctx.lineWidth = 1.6; ctx.beginPath();
      let pen = false, prevY = null;
      for (const [x, y] of s.points) {
        if (y === null || y === undefined || !isFinite(y)) { pen = false; continue; }
        if (!pen) { ctx.moveTo(px(x), py(y)); pen = true; }
        else if (s.step) { ctx.lineTo(px(x), py(prevY)); ctx.lineTo(px(x), py(y)); }
        else ctx.lineTo(px(x), py(y));
        prevY = y;
      }
      ctx.stroke();
      if (s.dots) {
        ctx.fillStyle = s.color;
        for (const [x, y] of s.points) { ctx.beginPath(); ctx.arc(px(x), py(y), 2.2, 0, 7); ctx.fill(); }
      }
      ctx.fillStyle = s.color; ctx.fillRect(lx, 5, 10, 3);
      ctx.fillStyle = "#374151"; ctx.fillText(s.name, lx + 13, 11);
      lx += 22 + ctx.measureText(s.name).width;
    }
  }

  return { draw };
})();
