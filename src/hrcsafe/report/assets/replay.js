(function () {
  "use strict";
  var DATA = JSON.parse(document.getElementById("hrcsafe-data").textContent);
  var SK = DATA.skeleton;
  var canvas = document.getElementById("replay-canvas");
  var ctx = canvas.getContext("2d");
  var tl = document.getElementById("timeline");
  var tctx = tl.getContext("2d");
  var hud = document.getElementById("hud");
  var slider = document.getElementById("slider");
  var playBtn = document.getElementById("play");
  var speedSel = document.getElementById("speed");
  var loopBox = document.getElementById("loop");
  var MODES = { q: "qp", f: "fallback", b: "brake" };

  function toM(v) { return v === null ? null : v / 1000; }
  function pts(flat) {
    var out = [];
    for (var i = 0; i + 2 < flat.length; i += 3) {
      if (flat[i] === null || flat[i + 1] === null || flat[i + 2] === null) out.push(null);
      else out.push([flat[i] / 1000, flat[i + 1] / 1000, flat[i + 2] / 1000]);
    }
    return out;
  }

  var RUNS = DATA.runs.map(function (r) {
    var n = r.t.length;
    var frames = [];
    for (var k = 0; k < n; k++) {
      var p = r.pair[k];
      frames.push({
        ra: pts(r.ra[k]), rb: pts(r.rb[k]), human: pts(r.human[k]), ee: pts(r.ee[k])[0],
        pair: p ? { d: p[0] / 1000, i: p[1], j: p[2], a: [p[3] / 1000, p[4] / 1000, p[5] / 1000],
                    b: [p[6] / 1000, p[7] / 1000, p[8] / 1000] } : null,
        sep: toM(r.sep[k]), mode: MODES[r.mode.charAt(k)] || "qp"
      });
    }
    return { name: r.name, t: r.t, frames: frames, ds: r.ds / 1000, contact: r.contact,
             names: r.robotNames, radius: r.robotRadius.map(toM), nominal: pts(r.nominal),
             duration: r.duration };
  });
  var HR = SK.radius.map(toM);

  // ---- scene bounds and camera ------------------------------------------------------------
  var lo = [1e9, 1e9, 1e9], hi = [-1e9, -1e9, -1e9], floorZ = 0;
  function grow(p) {
    if (!p) return;
    for (var a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], p[a]); hi[a] = Math.max(hi[a], p[a]); }
  }
  RUNS.forEach(function (r) {
    r.frames.forEach(function (f, k) {
      if (k % 5 === 0) { f.ra.forEach(grow); f.rb.forEach(grow); f.human.forEach(grow); }
    });
    r.nominal.forEach(grow);
  });
  if (lo[0] > hi[0]) { lo = [-0.5, -0.5, 0]; hi = [0.5, 0.5, 1]; }
  floorZ = Math.min(0, lo[2]);
  var center = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var extent = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 0.5);
  var VIEW0 = { yaw: -2.1, pitch: 0.38, dist: 1.55 * extent + 0.3 };
  var cam = { yaw: VIEW0.yaw, pitch: VIEW0.pitch, dist: VIEW0.dist, target: center.slice() };
  var basis = null;

  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) {
    var l = Math.hypot(a[0], a[1], a[2]) || 1;
    return [a[0] / l, a[1] / l, a[2] / l];
  }

  var W = 960, H = 540, F = 800;
  function setupCamera() {
    var cp = Math.cos(cam.pitch);
    var eye = [cam.target[0] + cam.dist * cp * Math.cos(cam.yaw),
               cam.target[1] + cam.dist * cp * Math.sin(cam.yaw),
               cam.target[2] + cam.dist * Math.sin(cam.pitch)];
    var fwd = norm(sub(cam.target, eye));
    var right = norm(cross(fwd, [0, 0, 1]));
    var up = cross(right, fwd);
    basis = { eye: eye, f: fwd, r: right, u: up };
    F = 0.5 * H / Math.tan(0.5 * 40 * Math.PI / 180);
  }
  function proj(p) {
    var d = sub(p, basis.eye);
    var z = dot(d, basis.f);
    if (z < 0.05) return null;
    return { x: W / 2 + F * dot(d, basis.r) / z, y: H / 2 - F * dot(d, basis.u) / z, z: z };
  }

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(200, canvas.clientWidth || 960), h = Math.max(120, canvas.clientHeight || 540);
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    W = w; H = h;
    var tw = Math.max(200, tl.clientWidth || 960), th = Math.max(40, tl.clientHeight || 90);
    tl.width = Math.round(tw * dpr); tl.height = Math.round(th * dpr);
    tctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    tl._w = tw; tl._h = th;
  }

  // ---- drawing -----------------------------------------------------------------------------
  function shade(hex, f) {
    var n = parseInt(hex.slice(1), 16);
    var c = [(n >> 16) & 255, (n >> 8) & 255, n & 255].map(function (v) {
      v = f >= 0 ? v + (255 - v) * f : v * (1 + f);
      return Math.max(0, Math.min(255, Math.round(v)));
    });
    return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")";
  }
  function drawCapsule(a, b, r, color) {
    var w = Math.max(2, F * r / a.z + F * r / b.z);
    ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(a.x, a.y); ctx.lineTo(b.x, b.y);
    ctx.strokeStyle = shade(color, -0.35); ctx.lineWidth = w; ctx.stroke();
    ctx.strokeStyle = color; ctx.lineWidth = Math.max(1, w - 3); ctx.stroke();
    var o = w * 0.14;
    ctx.beginPath(); ctx.moveTo(a.x - o, a.y - o); ctx.lineTo(b.x - o, b.y - o);
    ctx.strokeStyle = shade(color, 0.45); ctx.lineWidth = w * 0.25; ctx.stroke();
  }
  function polyline(points, color, width, dash) {
    ctx.beginPath();
    var pen = false;
    for (var i = 0; i < points.length; i++) {
      var q = points[i] ? proj(points[i]) : null;
      if (!q) { pen = false; continue; }
      if (pen) ctx.lineTo(q.x, q.y); else ctx.moveTo(q.x, q.y);
      pen = true;
    }
    ctx.setLineDash(dash || []); ctx.strokeStyle = color; ctx.lineWidth = width;
    ctx.lineCap = "round";
    ctx.stroke(); ctx.setLineDash([]);
  }
  function drawGrid() {
    var s = 0.25;
    var x0 = Math.floor((lo[0] - 0.5) / s) * s, x1 = Math.ceil((hi[0] + 0.5) / s) * s;
    var y0 = Math.floor((lo[1] - 0.5) / s) * s, y1 = Math.ceil((hi[1] + 0.5) / s) * s;
    var gc = "#cfd6de";
    for (var x = x0; x <= x1 + 1e-9; x += s) polyline([[x, y0, floorZ], [x, y1, floorZ]], gc, 1);
    for (var y = y0; y <= y1 + 1e-9; y += s) polyline([[x0, y, floorZ], [x1, y, floorZ]], gc, 1);
    // robot base frame axes
    polyline([[0, 0, 0], [0.2, 0, 0]], "#d62728", 2);
    polyline([[0, 0, 0], [0, 0.2, 0]], "#2ca02c", 2);
    polyline([[0, 0, 0], [0, 0, 0.2]], "#1f77b4", 2);
    // pedestal from the floor to the robot base
    if (floorZ < -0.05) polyline([[0, 0, floorZ], [0, 0, 0]], "#b7c0ca", 10);
  }

  var state = { run: 0, frame: 0, playing: false, simT: 0, last: null };
  function run() { return RUNS[state.run]; }

  function fmt(v, d) { return v === null || v === undefined ? "–" : v.toFixed(d); }

  function draw() {
    if (!RUNS.length) return;
    setupCamera();
    var r = run(), f = r.frames[state.frame];
    ctx.clearRect(0, 0, W, H);
    var g = ctx.createLinearGradient(0, 0, 0, H);
    g.addColorStop(0, "#f7f9fb"); g.addColorStop(1, "#e3e9ef");
    ctx.fillStyle = g; ctx.fillRect(0, 0, W, H);
    drawGrid();
    polyline(r.nominal, "#8c8c8c", 1.5, [6, 4]);
    var trace = [];
    for (var k = 0; k <= state.frame; k++) trace.push(r.frames[k].ee);
    polyline(trace, "#2ca02c", 2);

    var prims = [];
    var closeI = f.pair ? f.pair.i : -1, closeJ = f.pair ? f.pair.j : -1;
    var hit = f.pair && f.pair.d <= 0;
    for (var i = 0; i < f.ra.length; i++) {
      var a = f.ra[i] && proj(f.ra[i]), b = f.rb[i] && proj(f.rb[i]);
      if (!a || !b) continue;
      var col = i === closeI ? "#6f96c8" : "#4f78a8";
      if (i === closeI && hit) col = "#d62728";
      prims.push({ z: (a.z + b.z) / 2, a: a, b: b, r: r.radius[i], c: col });
    }
    for (var j = 0; j < SK.proximal.length; j++) {
      var pa = f.human[SK.proximal[j]], pb = f.human[SK.distal[j]];
      if (!pa || !pb) continue;
      var qa = proj(pa), qb = proj(pb);
      if (!qa || !qb) continue;
      var hc = j === closeJ ? (hit ? "#d62728" : "#eb9a55") : "#e0a96d";
      prims.push({ z: (qa.z + qb.z) / 2, a: qa, b: qb, r: HR[j], c: hc });
    }
    prims.sort(function (u, v) { return v.z - u.z; });
    prims.forEach(function (p) { drawCapsule(p.a, p.b, p.r, p.c); });

    if (f.pair) {
      var A = proj(f.pair.a), B = proj(f.pair.b);
      if (A && B) {
        ctx.beginPath(); ctx.moveTo(A.x, A.y); ctx.lineTo(B.x, B.y);
        ctx.strokeStyle = "#d62728"; ctx.lineWidth = 2.5; ctx.setLineDash([]); ctx.stroke();
        [A, B].forEach(function (P) {
          ctx.beginPath(); ctx.arc(P.x, P.y, 4, 0, 2 * Math.PI);
          ctx.fillStyle = "#d62728"; ctx.fill();
        });
        var mx = (A.x + B.x) / 2 + 8, my = (A.y + B.y) / 2 - 8;
        var label = (f.pair.d * 1000).toFixed(0) + " mm";
        ctx.font = "bold 13px system-ui, sans-serif";
        var tw = ctx.measureText(label).width;
        ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(mx - 3, my - 13, tw + 6, 17);
        ctx.fillStyle = "#b71c1c"; ctx.fillText(label, mx, my);
      }
    }
    updateHud(r, f);
    drawTimeline();
  }

  function updateHud(r, f) {
    var t = r.t[state.frame];
    var sepCls = f.sep === null ? "" : f.sep <= 0 ? "bad" : f.sep < r.ds ? "warn" : "ok";
    var s = "<div class='big'>t = " + t.toFixed(3) + " s " +
      "<span class='muted' style='font-size:13px'>/ " + r.duration.toFixed(2) + " s</span></div>";
    s += "<div>true separation: <span class='" + sepCls + "'>" +
      (f.sep === null ? "no human" : fmt(f.sep, 3) + " m") + "</span>" +
      (f.sep !== null && f.sep <= 0 ? " <span class='bad'>CONTACT</span>" : "") + "</div>";
    if (f.pair) {
      s += "<div>closest: " + esc(r.names[f.pair.i] || "?") + " &harr; " +
        esc(SK.names[f.pair.j] || "?") + " (" + fmt(f.pair.d, 3) + " m)</div>";
    } else {
      s += "<div>closest: –</div>";
    }
    var mc = f.mode === "qp" ? "ok" : f.mode === "fallback" ? "bad" : "warn";
    s += "<div>run <b>" + esc(r.name) + "</b> &middot; mode <span class='" + mc + "'>" + f.mode +
      "</span> &middot; frame " + (state.frame + 1) + "/" + r.frames.length + "</div>";
    hud.innerHTML = s;
  }
  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", "\"": "&quot;", "'": "&#39;" }[c];
    });
  }

  function drawTimeline() {
    var r = run(), w = tl._w || 960, h = tl._h || 90;
    tctx.clearRect(0, 0, w, h);
    tctx.fillStyle = "#fff"; tctx.fillRect(0, 0, w, h);
    var n = r.frames.length, T = Math.max(r.t[n - 1] || 1, 1e-6);
    var vals = r.frames.map(function (f) { return f.sep; });
    var fin = vals.filter(function (v) { return v !== null; });
    var ymax = Math.min(1.5, Math.max(3 * r.ds, fin.length ? Math.max.apply(null, fin) : 1));
    var ymin = Math.min(-0.02, fin.length ? Math.min.apply(null, fin) : 0);
    var L = 44, R = 8, Tp = 6, B = 16;
    function X(t) { return L + (w - L - R) * t / T; }
    function Y(v) { return Tp + (h - Tp - B) * (ymax - Math.min(ymax, v)) / (ymax - ymin); }
    var k = 0;
    while (k < n) {  // merged spans of non-QP modes
      var m = r.frames[k].mode, k1 = k;
      while (k1 + 1 < n && r.frames[k1 + 1].mode === m) k1++;
      if (m !== "qp") {
        var xa = X(r.t[k]), xb = k1 + 1 < n ? X(r.t[k1 + 1]) : w - R;
        tctx.fillStyle = m === "fallback" ? "rgba(214,39,40,0.18)" : "rgba(0,0,0,0.12)";
        tctx.fillRect(xa, Tp, Math.max(1, xb - xa), h - Tp - B);
      }
      k = k1 + 1;
    }
    tctx.strokeStyle = "#ccc"; tctx.lineWidth = 1; tctx.beginPath();
    tctx.moveTo(L, Y(0)); tctx.lineTo(w - R, Y(0)); tctx.stroke();
    tctx.setLineDash([5, 4]); tctx.strokeStyle = "#c62828"; tctx.beginPath();
    tctx.moveTo(L, Y(r.ds)); tctx.lineTo(w - R, Y(r.ds)); tctx.stroke(); tctx.setLineDash([]);
    tctx.strokeStyle = "#1d232b"; tctx.lineWidth = 1.5; tctx.beginPath();
    var pen = false;
    for (k = 0; k < n; k++) {
      var v = vals[k];
      if (v === null) { pen = false; continue; }
      if (pen) tctx.lineTo(X(r.t[k]), Y(v)); else tctx.moveTo(X(r.t[k]), Y(v));
      pen = true;
    }
    tctx.stroke();
    for (k = 0; k < n; k++) {
      if (vals[k] !== null && vals[k] <= 0) {
        tctx.fillStyle = "#d62728"; tctx.fillRect(X(r.t[k]) - 1, Y(vals[k]) - 1, 3, 3);
      }
    }
    tctx.fillStyle = "#66707c"; tctx.font = "11px system-ui, sans-serif";
    tctx.fillText(ymax.toFixed(2) + " m", 2, Tp + 9);
    tctx.fillText("0", 2, Y(0) + 4);
    if (Y(0) - Y(r.ds) > 11) tctx.fillText("Ds", 2, Y(r.ds) + 4);
    else tctx.fillText("Ds", 14, Y(r.ds) + 1);
    for (var s = 0; s <= T + 1e-9; s += T > 12 ? 2 : 1) {
      tctx.fillText(s.toFixed(0) + " s", X(s) - 6, h - 3);
    }
    var cx = X(r.t[state.frame]);
    tctx.strokeStyle = "#2f6db5"; tctx.lineWidth = 2; tctx.beginPath();
    tctx.moveTo(cx, 0); tctx.lineTo(cx, h - B + 2); tctx.stroke();
    tl._X = X; tl._L = L; tl._R = R; tl._T = T;
  }

  // ---- playback ----------------------------------------------------------------------------
  function setFrame(i) {
    if (!RUNS.length) return;
    var n = run().frames.length;
    i = Math.max(0, Math.min(n - 1, Math.round(Number(i) || 0)));
    state.frame = i; state.simT = run().t[i];
    slider.value = String(i);
    draw();
  }
  function frameAt(t) {
    var ts = run().t, lo_ = 0, hi_ = ts.length - 1;
    while (lo_ < hi_) {
      var mid = (lo_ + hi_ + 1) >> 1;
      if (ts[mid] <= t) lo_ = mid; else hi_ = mid - 1;
    }
    return lo_;
  }
  function tick(now) {
    if (!state.playing) return;
    if (state.last === null) state.last = now;
    var dt = Math.min(0.1, (now - state.last) / 1000);
    state.last = now;
    var r = run(), tEnd = r.t[r.t.length - 1];
    state.simT += dt * parseFloat(speedSel.value || "1");
    if (state.simT > tEnd) {
      if (loopBox.checked) state.simT = 0;
      else {
        state.simT = tEnd; state.frame = r.t.length - 1; slider.value = String(state.frame);
        draw(); pause(); return;
      }
    }
    var k = frameAt(state.simT);
    if (k !== state.frame) { state.frame = k; slider.value = String(k); draw(); }
    window.requestAnimationFrame(tick);
  }
  function play() {
    if (!RUNS.length || state.playing) return;
    var r = run();
    if (state.frame >= r.t.length - 1) { state.frame = 0; state.simT = 0; }
    state.simT = r.t[state.frame];
    state.playing = true; state.last = null;
    playBtn.innerHTML = "&#10074;&#10074; pause";
    window.requestAnimationFrame(tick);
  }
  function pause() {
    state.playing = false;
    playBtn.innerHTML = "&#9654; play";
  }
  function selectRun(which) {
    var i = typeof which === "number" ? which
      : RUNS.map(function (r) { return r.name; }).indexOf(String(which));
    if (i < 0 || i >= RUNS.length) return;
    var t = RUNS.length ? run().t[state.frame] : 0;
    state.run = i;
    slider.max = String(run().frames.length - 1);
    var btns = document.querySelectorAll("#run-buttons button");
    for (var b = 0; b < btns.length; b++) btns[b].classList.toggle("active", b === i);
    setFrame(frameAt(t || 0));
    state.simT = run().t[state.frame];
  }

  // ---- UI wiring ---------------------------------------------------------------------------
  var rb = document.getElementById("run-buttons");
  RUNS.forEach(function (r, i) {
    var b = document.createElement("button");
    b.type = "button"; b.textContent = r.name;
    if (r.contact) { b.classList.add("contact"); b.title = "this run has contacts"; }
    b.addEventListener("click", function () { selectRun(i); });
    rb.appendChild(b);
  });
  playBtn.addEventListener("click", function () { if (state.playing) pause(); else play(); });
  document.getElementById("restart").addEventListener("click", function () { setFrame(0); });
  slider.addEventListener("input", function () { setFrame(parseInt(slider.value, 10)); });
  function setView(y, p, d) {
    cam.yaw = y; cam.pitch = p; cam.dist = d; cam.target = center.slice(); draw();
  }
  function onClick(id, fn) { document.getElementById(id).addEventListener("click", fn); }
  onClick("view-reset", function () { setView(VIEW0.yaw, VIEW0.pitch, VIEW0.dist); });
  onClick("view-top", function () { setView(-Math.PI / 2, 1.5, VIEW0.dist); });
  onClick("view-side", function () { setView(-Math.PI / 2, 0.05, VIEW0.dist); });

  var drag = null;
  canvas.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, yaw: cam.yaw, pitch: cam.pitch };
    if (canvas.setPointerCapture) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", function (e) {
    if (!drag) return;
    cam.yaw = drag.yaw - (e.clientX - drag.x) * 0.008;
    cam.pitch = Math.max(-0.2, Math.min(1.55, drag.pitch + (e.clientY - drag.y) * 0.008));
    draw();
  });
  function endDrag() { drag = null; }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("dblclick", function () { setView(VIEW0.yaw, VIEW0.pitch, VIEW0.dist); });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    cam.dist = Math.max(0.5, Math.min(20, cam.dist * Math.exp(e.deltaY * 0.001)));
    draw();
  }, { passive: false });
  function seek(e) {
    if (!tl._X) return;
    var rect = tl.getBoundingClientRect();
    var x = e.clientX - rect.left;
    var t = (x - tl._L) / ((tl._w || 960) - tl._L - tl._R) * tl._T;
    setFrame(frameAt(Math.max(0, t)));
  }
  var tlDrag = false;
  tl.addEventListener("pointerdown", function (e) { tlDrag = true; seek(e); });
  tl.addEventListener("pointermove", function (e) { if (tlDrag) seek(e); });
  window.addEventListener("pointerup", function () { tlDrag = false; });
  document.addEventListener("keydown", function (e) {
    var tag = (e.target && e.target.tagName) || "";
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || tag === "BUTTON") return;
    if (e.key === " ") { e.preventDefault(); if (state.playing) pause(); else play(); }
    else if (e.key === "ArrowRight") setFrame(state.frame + 1);
    else if (e.key === "ArrowLeft") setFrame(state.frame - 1);
  });
  window.addEventListener("resize", function () { resize(); draw(); });

  window.hrcsafeReplay = {
    play: play, pause: pause, setFrame: setFrame, selectRun: selectRun,
    get frame() { return state.frame; },
    get nFrames() { return RUNS.length ? run().frames.length : 0; },
    get playing() { return state.playing; },
    get run() { return RUNS.length ? run().name : null; },
    runs: RUNS.map(function (r) { return r.name; })
  };
  resize();
  if (RUNS.length) selectRun(0);
  else hud.textContent = "no runs";
  document.body.dataset.replayReady = "1";
})();
