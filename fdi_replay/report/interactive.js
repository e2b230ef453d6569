/* fdi-replay report: interactive charts (uPlot) with one linked time axis.
 * Reads the JSON data element #fdi-data (never executed); every text
 * from it goes into the page through textContent only.
 * Zoom: drag over a chart (box), or the mouse wheel (around the pointer);
 * pan: shift + wheel, or shift + drag; reset: double-click or the button. */
(function () {
  "use strict";
  var holder = document.getElementById("fdi-data");
  var root = document.getElementById("fdi-charts");
  if (!holder || !root || typeof uPlot === "undefined") { return; }
  var doc = JSON.parse(holder.textContent);
  var XR = doc.xr;
  var charts = [];
  var syncing = false;
  window.fdiCharts = charts;

  function setAll(min, max, except) {
    if (!(max > min)) { return; }
    var span = XR[1] - XR[0];
    if (max - min > span) { min = XR[0]; max = XR[1]; }
    if (min < XR[0]) { max += XR[0] - min; min = XR[0]; }
    if (max > XR[1]) { min -= max - XR[1]; max = XR[1]; }
    syncing = true;
    charts.forEach(function (u) {
      if (u !== except) { u.setScale("x", { min: min, max: max }); }
    });
    syncing = false;
    var out = document.getElementById("fdi-range");
    if (out) { out.textContent = min.toFixed(3) + " … " + max.toFixed(3) + " s"; }
  }
  window.fdiSetRange = function (min, max) { setAll(min, max, null); };

  function drawSpans(u, spans) {
    var ctx = u.ctx, b = u.bbox;
    ctx.save();
    spans.forEach(function (s) {
      var x0 = u.valToPos(s[0], "x", true), x1 = u.valToPos(s[1], "x", true);
      if (x1 < b.left || x0 > b.left + b.width) { return; }
      x0 = Math.max(x0, b.left); x1 = Math.min(x1, b.left + b.width);
      var w = Math.max(x1 - x0, 1);
      if (s[2] === "truth") {
        ctx.globalAlpha = 0.22; ctx.fillStyle = doc.colors.truth;
        ctx.fillRect(x0, b.top, w, b.height);
      } else {
        var h = b.height * (s[2] === "fault" ? 0.08 : 0.04);
        ctx.globalAlpha = s.length > 3 ? 0.45 : 0.9;  // paler: a bar joining several events
        ctx.fillStyle = doc.colors[s[2]];
        ctx.fillRect(x0, b.top + b.height - h, w, h);
      }
    });
    ctx.restore();
  }

  function fmt(v) {
    if (v == null) { return "—"; }
    var a = Math.abs(v);
    return (a !== 0 && (a < 1e-3 || a >= 1e5)) ? v.toExponential(3) : v.toPrecision(4);
  }

  function addWheel(u) {
    u.over.addEventListener("wheel", function (e) {
      e.preventDefault();
      var min = u.scales.x.min, max = u.scales.x.max, span = max - min;
      if (e.shiftKey || Math.abs(e.deltaX) > Math.abs(e.deltaY)) {
        var d = (e.shiftKey ? e.deltaY || e.deltaX : e.deltaX) > 0 ? 0.1 : -0.1;
        setAll(min + d * span, max + d * span, null);
        return;
      }
      var c = u.posToVal(e.offsetX, "x");
      var f = e.deltaY < 0 ? 0.8 : 1.25;
      setAll(c - (c - min) * f, c + (max - c) * f, null);
    }, { passive: false });
    var start = null;
    u.over.addEventListener("mousedown", function (e) {
      if (!e.shiftKey) { return; }
      e.stopPropagation();
      start = { x: e.clientX, min: u.scales.x.min, max: u.scales.x.max };
    }, true);
    window.addEventListener("mousemove", function (e) {
      if (!start) { return; }
      var per = (start.max - start.min) / u.bbox.width * devicePixelRatio;
      var d = -(e.clientX - start.x) * per;
      setAll(start.min + d, start.max + d, null);
    });
    window.addEventListener("mouseup", function () { start = null; });
    u.over.addEventListener("dblclick", function () { setAll(XR[0], XR[1], null); });
  }

  function make(chart, parent, width) {
    var box = document.createElement("div");
    box.className = "chart";
    var title = document.createElement("div");
    title.className = "chart-title";
    title.textContent = chart.title;
    box.appendChild(title);
    if (chart.note) {
      var note = document.createElement("div");
      note.className = "chart-note";
      note.textContent = chart.note;
      box.appendChild(note);
    }
    parent.appendChild(box);
    var series = [{ label: "t [s]", value: function (u, v) { return v == null ? "—" : v.toFixed(4); } }];
    var data = [chart.x];
    chart.series.forEach(function (s) {
      data.push(s.y);
      if (s.mirror) { data.push(s.y.map(function (v) { return v == null ? null : -v; })); }
    });
    var hidden = [];
    chart.series.forEach(function (s) {
      var o = { label: s.label, stroke: s.color, width: s.width || 1, alpha: s.alpha || 1,
                value: function (u, v) { return fmt(v); }, points: { show: false } };
      if (s.dash) { o.dash = s.dash; }
      series.push(o);
      if (s.mirror) {
        var m = Object.assign({}, o, { label: "" });
        m.value = function () { return ""; };
        series.push(m);
        hidden.push(series.length - 1);
      }
    });
    var opts = {
      width: width, height: chart.series.length > 1 ? 200 : 150,
      series: series,
      scales: chart.yr
        ? { x: { time: false, min: XR[0], max: XR[1] }, y: { range: chart.yr } }
        : { x: { time: false, min: XR[0], max: XR[1] } },
      axes: [{ label: "time [s]", size: 36, labelSize: 16 }, { label: chart.unit, size: 64, labelSize: 18 }],
      cursor: { sync: { key: "fdi-t", setSeries: false }, drag: { x: true, y: false, setScale: true } },
      legend: { live: true },
      hooks: {
        drawClear: [function (u) { drawSpans(u, chart.spans); }],
        setScale: [function (u, key) {
          if (key === "x" && !syncing) { setAll(u.scales.x.min, u.scales.x.max, u); }
        }]
      }
    };
    var u = new uPlot(opts, data, box);
    var items = u.root.querySelectorAll(".u-legend .u-series");
    hidden.forEach(function (k) { if (items[k]) { items[k].style.display = "none"; } });
    charts.push(u);
    addWheel(u);
    return u;
  }

  var width = Math.max(320, root.clientWidth - 8);
  doc.groups.forEach(function (g) {
    var sec = document.createElement("div");
    sec.className = "chart-group";
    var h = document.createElement("h3");
    h.textContent = g.title;
    sec.appendChild(h);
    root.appendChild(sec);
    g.charts.forEach(function (c) { make(c, sec, width); });
  });
  var reset = document.getElementById("fdi-reset");
  if (reset) {
    reset.hidden = false;
    reset.addEventListener("click", function () { setAll(XR[0], XR[1], null); });
  }
  window.addEventListener("resize", function () {
    var w = Math.max(320, root.clientWidth - 8);
    charts.forEach(function (u) { u.setSize({ width: w, height: u.height }); });
  });
  setAll(XR[0], XR[1], null);
  window.fdiReady = true;
})();
