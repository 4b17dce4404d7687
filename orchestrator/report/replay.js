// The replay of the fleet in auvsync's report: draws frame k of the embedded run (see orchestrator/report/replay.py).
//
// World (x right, y up, metres) to the SVG's pixels: px = pad + (x - xmin) * scale, py = height - pad - (y - ymin) * scale;
// the four numbers are on the SVG as data-xmin, data-ymin, data-scale, data-pad (and its height), so a reader of the
// page (the browser test) can turn what is drawn back into metres.  A vehicle is a triangle drawn about the origin and
// placed with transform="translate(px py) rotate(-psi in degrees)".
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("run-data").textContent);
  var svg = document.getElementById("fleet");
  var strip = document.getElementById("error-strip");
  var slider = document.getElementById("time-slider");
  var clock = document.getElementById("clock");
  var button = document.getElementById("play");
  var n = data.t.length;
  var WIDTH = 640, MAX_HEIGHT = 520, PAD = 24, HULL = 13, PLAY_SECONDS = 20;

  var b = data.bounds;
  var dx = Math.max(b[1] - b[0], 1e-6), dy = Math.max(b[3] - b[2], 1e-6);
  var scale = Math.min((WIDTH - 2 * PAD) / dx, (MAX_HEIGHT - 2 * PAD) / dy);
  var height = Math.round(dy * scale + 2 * PAD);
  function px(x) { return PAD + (x - b[0]) * scale; }
  function py(y) { return height - PAD - (y - b[2]) * scale; }
  function f2(v) { return v.toFixed(2); }

  svg.setAttribute("width", WIDTH);
  svg.setAttribute("height", height);
  svg.setAttribute("viewBox", "0 0 " + WIDTH + " " + height);
  svg.setAttribute("data-xmin", b[0]);
  svg.setAttribute("data-ymin", b[2]);
  svg.setAttribute("data-scale", scale);
  svg.setAttribute("data-pad", PAD);

  function points(xs, ys, end) {
    var out = [];
    for (var i = 0; i < end; i++) { out.push(f2(px(xs[i])) + "," + f2(py(ys[i]))); }
    return out.join(" ");
  }
  // every element is made here and given its attributes and text one by one: data from the run's folder
  // (vehicle names, packet outcomes, labels) is only ever an attribute's value or a text node, never markup
  var NS = svg.namespaceURI;
  function el(parent, tag, attrs, text) {
    var e = document.createElementNS(parent.namespaceURI || NS, tag);
    Object.keys(attrs).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (text !== undefined) { e.textContent = text; }
    parent.appendChild(e);
    return e;
  }
  function clear(node) { while (node.firstChild) { node.removeChild(node.firstChild); } }
  // the outcomes the stylesheet colours; any other is drawn as "other" (its text kept in data-outcome)
  var OUTCOMES = { delivered: 1, lost_channel: 1, lost_collision: 1, lost_half_duplex: 1 };
  function colour(c) { return /^#[0-9a-f]{6}$/i.test(c) ? c : "#000000"; }

  // the static part: a grid every "nice" number of metres, the paths; then the moving parts, empty
  var step = Math.pow(10, Math.floor(Math.log10(Math.max(dx, dy) / 4)));
  if (Math.max(dx, dy) / step > 10) { step *= 2; }
  for (var gx = Math.ceil(b[0] / step) * step; gx <= b[1]; gx += step) {
    el(svg, "line", { "class": "grid", x1: f2(px(gx)), y1: 0, x2: f2(px(gx)), y2: height });
    el(svg, "text", { "class": "axis", x: f2(px(gx) + 2), y: height - 4 }, String(+gx.toFixed(6)));
  }
  for (var gy = Math.ceil(b[2] / step) * step; gy <= b[3]; gy += step) {
    el(svg, "line", { "class": "grid", x1: 0, y1: f2(py(gy)), x2: WIDTH, y2: f2(py(gy)) });
    el(svg, "text", { "class": "axis", x: 2, y: f2(py(gy) - 2) }, String(+gy.toFixed(6)));
  }
  data.vehicles.forEach(function (v) {
    if (v.path_x.length) {
      el(svg, "polyline", { "class": "path", stroke: colour(v.colour), points: points(v.path_x, v.path_y, v.path_x.length) });
    }
  });
  var formation = el(svg, "g", { id: "formation", "class": "formation" });
  var packets = el(svg, "g", { id: "packets" });
  var trails = data.vehicles.map(function (v, i) {
    return el(svg, "polyline", { "class": "trail", id: "trail-" + i, stroke: colour(v.colour), points: "" });
  });
  var hull = [[HULL, 0], [-0.55 * HULL, 0.4 * HULL], [-0.55 * HULL, -0.4 * HULL]].map(function (p) { return p.join(","); }).join(" ");
  var hulls = data.vehicles.map(function (v, i) {
    return el(svg, "polygon", { "class": "vehicle", id: "vehicle-" + i, "data-name": v.name, fill: colour(v.colour), points: hull });
  });
  var legend = document.getElementById("legend");
  data.vehicles.forEach(function (v) {
    var span = el(legend, "span", {});
    el(span, "i", {}).style.background = colour(v.colour);
    span.appendChild(document.createTextNode(v.name));
  });

  // the strip: the error on a logarithmic scale, all of it faint, up to the frame dark, a cursor at the frame
  var SW = WIDTH, SH = 90, SP = 6;
  var e = data.error.values.map(function (v) { return v > 0 ? Math.log10(v) : NaN; });
  var finite = e.filter(function (v) { return isFinite(v); });
  var lo = finite.length ? Math.min.apply(null, finite) : 0, hi = finite.length ? Math.max.apply(null, finite) : 1;
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  var t0 = data.t[0], t1 = data.t[n - 1] > t0 ? data.t[n - 1] : t0 + 1;
  function sx(t) { return SP + (t - t0) / (t1 - t0) * (SW - 2 * SP); }
  function sy(v) { return SH - SP - (isFinite(v) ? (v - lo) / (hi - lo) : 0) * (SH - 2 * SP - 12); }
  var whole = [];
  for (var k = 0; k < n; k++) { whole.push(f2(sx(data.t[k])) + "," + f2(sy(e[k]))); }
  strip.setAttribute("width", SW);
  strip.setAttribute("height", SH);
  strip.setAttribute("viewBox", "0 0 " + SW + " " + SH);
  el(strip, "text", { "class": "axis", x: SP, y: 11 }, data.error.label + " (logarithmic, " + Math.pow(10, lo).toPrecision(2) + " to " +
    Math.pow(10, hi).toPrecision(2) + ")");
  el(strip, "polyline", { fill: "none", stroke: "#bbb", "stroke-width": 1, points: whole.join(" ") });
  var errorNow = el(strip, "polyline", { id: "error-now", fill: "none", stroke: "#111", "stroke-width": 1.5, points: "" });
  var cursor = el(strip, "line", { id: "cursor", stroke: "#d62728", "stroke-width": 1, y1: 0, y2: SH });

  function line(parent, cls, x1, y1, x2, y2) {
    return el(parent, "line", { "class": cls, x1: f2(x1), y1: f2(y1), x2: f2(x2), y2: f2(y2) });
  }

  function draw(k) {
    var t = data.t[k];
    var X = data.vehicles.map(function (v) { return px(v.x[k]); });
    var Y = data.vehicles.map(function (v) { return py(v.y[k]); });
    data.vehicles.forEach(function (v, i) {
      trails[i].setAttribute("points", points(v.x, v.y, k + 1));
      var deg = -v.psi[k] * 180 / Math.PI;
      hulls[i].setAttribute("transform", "translate(" + X[i].toFixed(3) + " " + Y[i].toFixed(3) + ") rotate(" + deg.toFixed(3) + ")");
    });
    clear(formation);
    data.links.forEach(function (l) {
      if ((l[2] === null || l[2] <= t) && (l[3] === null || t < l[3])) { line(formation, "link", X[l[0]], Y[l[0]], X[l[1]], Y[l[1]]); }
    });
    clear(packets);
    data.packets.forEach(function (p) {
      if (!(p[0] <= t && t < p[1])) { return; }
      var outcome = String(p[4]);
      var drawn = line(packets, "packet " + (OUTCOMES.hasOwnProperty(outcome) ? outcome : "other"), X[p[2]], Y[p[2]], X[p[3]], Y[p[3]]);
      drawn.setAttribute("data-sender", p[2]);
      drawn.setAttribute("data-receiver", p[3]);
      drawn.setAttribute("data-outcome", outcome);
    });
    errorNow.setAttribute("points", whole.slice(0, k + 1).join(" "));
    cursor.setAttribute("x1", f2(sx(t)));
    cursor.setAttribute("x2", f2(sx(t)));
    svg.setAttribute("data-frame", k);
    svg.setAttribute("data-t", t);
    clock.textContent = "t = " + t.toFixed(2) + " s";
  }

  // playing: the whole run in PLAY_SECONDS, from the slider's frame (from the start when it is at the end)
  var playing = false, last = null, position = 0;
  function tick(now) {
    if (!playing) { return; }
    if (last !== null) { position = Math.min(n - 1, position + (now - last) / 1000 * (n - 1) / PLAY_SECONDS); }
    last = now;
    slider.value = Math.floor(position);
    draw(Math.floor(position));
    if (position >= n - 1) { stop(); return; }
    window.requestAnimationFrame(tick);
  }
  function stop() { playing = false; last = null; button.textContent = "Play"; }
  function play() {
    position = +slider.value >= n - 1 ? 0 : +slider.value;
    playing = true;
    button.textContent = "Pause";
    window.requestAnimationFrame(tick);
  }
  button.addEventListener("click", function () { if (playing) { stop(); } else { play(); } });
  slider.addEventListener("input", function () { if (playing) { stop(); } draw(+slider.value); });
  document.addEventListener("keydown", function (ev) {
    if (ev.key === " " && ev.target !== button) { ev.preventDefault(); button.click(); }
  });
  slider.max = n - 1;
  slider.value = 0;
  draw(0);
})();
