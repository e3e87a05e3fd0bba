(function () {
  "use strict";
  var D = MPT_ANIM, n = D.t.length;
  var svg = document.getElementById("mpt-anim");
  var host = document.getElementById("mpt-anim-host");
  var hostLabel = document.getElementById("mpt-anim-host-label");
  var btn = document.getElementById("mpt-anim-play");
  var slider = document.getElementById("mpt-anim-slider");
  var speedSel = document.getElementById("mpt-anim-speed");
  var timeOut = document.getElementById("mpt-anim-time");
  var readout = document.getElementById("mpt-anim-readout");
  var actors = D.actors.map(function (a, i) {
    return { a: a, r: document.getElementById("mpt-anim-actor-" + i),
             l: document.getElementById("mpt-anim-actor-label-" + i) };
  });
  var vb = svg.getAttribute("viewBox").split(" ").map(Number);
  // The s tick labels, and half the width of the widest ("-1230 m" at font size 1.05) [m].
  var ticks = Array.prototype.slice.call(svg.querySelectorAll("text.mpt-anim-tick"));
  var TICK_HALF = 2.6;
  var T0 = D.t[0], T1 = D.t[n - 1], t = T0, playing = false, last = null;
  function at(a, t) {
    if (t <= T0) return a[0];
    if (t >= T1) return a[n - 1];
    var lo = 0, hi = n - 1;
    while (hi - lo > 1) { var m = (lo + hi) >> 1; if (D.t[m] <= t) lo = m; else hi = m; }
    var f = (t - D.t[lo]) / (D.t[hi] - D.t[lo] || 1);
    return a[lo] + (a[hi] - a[lo]) * f;
  }
  function place(el, label, x, y, th) {
    el.setAttribute("transform", "translate(" + x.toFixed(3) + " " + (-y).toFixed(3) +
      ") rotate(" + (-th * 180 / Math.PI).toFixed(3) + ")");
    label.setAttribute("x", x.toFixed(2));
    label.setAttribute("y", (-y + 0.38).toFixed(2));
  }
  function draw() {
    var cx = at(D.cx, t), cy = at(D.cy, t);
    place(host, hostLabel, cx, cy, at(D.th, t));
    actors.forEach(function (o) {
      var a = o.a, d = a.v * t;
      if (a.cx) { place(o.r, o.l, at(a.cx, t), at(a.cy, t), at(a.th, t)); return; }
      place(o.r, o.l, a.s + d * Math.cos(a.psi), a.y + d * Math.sin(a.psi), a.psi);
    });
    vb[0] = cx - D.at * D.win;
    svg.setAttribute("viewBox", vb.map(function (v) { return v.toFixed(2); }).join(" "));
    // A label the window's edge would cut is hidden, not shown in part.
    ticks.forEach(function (el) {
      var x = Number(el.getAttribute("x"));
      var inside = x - TICK_HALF >= vb[0] && x + TICK_HALF <= vb[0] + vb[2];
      el.setAttribute("visibility", inside ? "visible" : "hidden");
    });
    slider.value = t;
    timeOut.textContent = "t = " + t.toFixed(2) + " s";
    readout.textContent = "host rear axle: s = " + at(D.s, t).toFixed(1) + " m, y = " +
      at(D.y, t).toFixed(2) + " m, v = " + at(D.v, t).toFixed(2) + " m/s";
  }
  function frame(ts) {
    if (!playing) return;
    if (last !== null) t += (ts - last) / 1000 * Number(speedSel.value);
    last = ts;
    if (t >= T1) { t = T1; setPlaying(false); }
    draw();
    if (playing) requestAnimationFrame(frame);
  }
  function setPlaying(p) {
    playing = p;
    btn.textContent = p ? "Pause" : "Play";
    if (p) { last = null; requestAnimationFrame(frame); }
  }
  btn.addEventListener("click", function () {
    if (!playing && t >= T1) t = T0;
    setPlaying(!playing);
  });
  slider.addEventListener("input", function () { t = Number(slider.value); draw(); });
  draw();
})();
