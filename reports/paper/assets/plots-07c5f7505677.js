/* shaketable-pipeline: draws the page's plots (pipeline/report/interactive.py) with
 * plotly.js from the JSON blocks beside them. Arrays come as {"f4": base64} (float32).
 * The page's address may zoom them: #t=0,1 (time plots, s), #f=1,10 (frequency
 * plots, Hz), #x=1,2 (other plots). After drawing, each plot's div carries
 * data-points (points drawn) and data-xrange (its x range, in the axis's units). */
"use strict";
(function () {
  function decode(v) {
    if (Array.isArray(v)) { return v.map(decode); }
    if (v && typeof v === "object") {
      if (typeof v.f4 === "string" && Object.keys(v).length === 1) {
        var raw = atob(v.f4), bytes = new Uint8Array(raw.length);
        for (var i = 0; i < raw.length; i++) { bytes[i] = raw.charCodeAt(i); }
        return new Float32Array(bytes.buffer);
      }
      var out = {};
      for (var k in v) { if (Object.prototype.hasOwnProperty.call(v, k)) { out[k] = decode(v[k]); } }
      return out;
    }
    return v;
  }

  function zoomOfAddress(kind) {
    var key = {time: "t", frequency: "f", value: "x"}[kind];
    var m = new RegExp("(?:^#|&)" + key + "=([-+0-9.eE]+),([-+0-9.eE]+)").exec(location.hash);
    return m ? [parseFloat(m[1]), parseFloat(m[2])] : null;
  }

  function axisRange(ax, range) { /* user units -> the axis's units (log10 on log axes) */
    return ax.type === "log" ? range.map(function (v) { return Math.log10(v); }) : range;
  }

  function userRange(ax) {
    var r = ax.range.slice();
    return ax.type === "log" ? r.map(function (v) { return Math.pow(10, v); }) : r;
  }

  /* time plots: after a zoom in x, the y axes fit the curves shown in the window */
  function fitY(div) {
    var xr = div.layout.xaxis.range, update = {};
    var spans = {};
    div.data.forEach(function (tr) {
      if (tr.visible === false || tr.visible === "legendonly" || !tr.x) { return; }
      var axis = "yaxis" + (tr.yaxis && tr.yaxis !== "y" ? tr.yaxis.slice(1) : "");
      var s = spans[axis] || (spans[axis] = [Infinity, -Infinity]);
      for (var i = 0; i < tr.x.length; i++) {
        var x = tr.x[i], y = tr.y[i];
        if (x >= xr[0] && x <= xr[1] && isFinite(y)) {
          if (y < s[0]) { s[0] = y; }
          if (y > s[1]) { s[1] = y; }
        }
      }
    });
    Object.keys(spans).forEach(function (axis) {
      var s = spans[axis];
      if (s[0] <= s[1]) {
        var pad = 0.05 * (s[1] - s[0] || Math.abs(s[0]) || 1);
        update[axis + ".range"] = [s[0] - pad, s[1] + pad];
      }
    });
    return Plotly.relayout(div, update);
  }

  function mark(div) {
    var n = 0;
    div.data.forEach(function (tr) { n += tr.x ? tr.x.length : 0; });
    div.setAttribute("data-points", String(n));
    div.setAttribute("data-xrange", userRange(div.layout.xaxis).map(function (v) {
      return Number(v).toPrecision(6);
    }).join(","));
  }

  function draw(block) {
    var div = document.getElementById(block.getAttribute("data-for"));
    if (!div) { return Promise.resolve(); }
    var fig = decode(JSON.parse(block.textContent));
    var kind = div.getAttribute("data-xkind");
    var config = {responsive: true, displaylogo: false, scrollZoom: false};
    return Plotly.newPlot(div, fig.data, fig.layout, config).then(function () {
      if (kind === "time") {
        div.on("plotly_relayout", function (ev) {
          if (ev && (ev["xaxis.range[0]"] !== undefined || ev["xaxis.range"] !== undefined)) {
            fitY(div).then(function () { mark(div); });
          }
        });
      }
      var zoom = zoomOfAddress(kind);
      if (zoom) {
        return Plotly.relayout(div, {"xaxis.range": axisRange(div.layout.xaxis, zoom)})
          .then(function () { return kind === "time" ? fitY(div) : null; });
      }
      return null;
    }).then(function () { mark(div); });
  }

  function drawAll() {
    var blocks = document.querySelectorAll("script.plot-data");
    var done = [];
    for (var i = 0; i < blocks.length; i++) { done.push(draw(blocks[i])); }
    Promise.all(done).then(function () {
      document.body.setAttribute("data-plots-drawn", String(blocks.length));
    });
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", drawAll);
  } else {
    drawAll();
  }
}());
