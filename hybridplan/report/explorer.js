// front.html and ablation.html: the page's own script. The data is the JSON in #page-data, written by
// hybridplan/report/explorer.py; plotly.js is inlined before this script. Nothing is fetched.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("page-data").textContent);
  const app = document.getElementById("app");
  const SYMBOLS = {nsga2: "circle", refined: "star", seed: "triangle-up", perturbed: "triangle-down", random: "square"};
  const CONFIG = {displaylogo: false, responsive: true};

  function fmt(v, digits) {
    if (v === null || v === undefined) return "–";
    return Number(v).toFixed(digits === undefined ? 4 : digits);
  }

  function html(text) {
    return String(text).replace(/[&<>"]/g, c => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
  }

  if (document.body.dataset.page === "ablation") {
    ablationPage();
  } else {
    frontPage();
  }

  function frontPage() {
    const S = D.solutions, N = S.length, M = D.names.length;
    const lo = D.names.map((_, i) => Math.min(...S.map(s => s.objectives[i])));
    const hi = D.names.map((_, i) => Math.max(...S.map(s => s.objectives[i])));
    const STEPS = 1000;
    const state = {
      selected: null, hovered: null, axes: [0, 1],
      ranges: lo.map((l, i) => [l, hi[i]]), classes: new Set(D.classes),
    };
    const unit = D.units === "m" ? "m, map frame" : "cells";
    const reps = D.representatives;
    const repOf = {};
    for (const [name, k] of Object.entries(reps)) (repOf[k] = repOf[k] || []).push(name);

    app.innerHTML = `
      <h1>${html(D.title)}: ${N} solutions, ${D.classes.length} homotopy class${D.classes.length === 1 ? "" : "es"}</h1>
      <div id="layout">
        <div id="map"></div>
        <div id="side">
          <div class="controls" id="axes"></div>
          <div id="front"></div>
          <div class="controls" id="filters"></div>
          <div class="controls" id="class-toggles"></div>
          <div id="details"><em>Hover or click a point of the front, or a path on the map.</em></div>
          <div class="controls">
            <button id="download-yaml" disabled>Download nav_msgs/Path YAML</button>
            <button id="download-csv" disabled>Download CSV</button>
            <div id="export-note">${html(D.export_note)}</div>
          </div>
        </div>
      </div>`;
    const mapDiv = document.getElementById("map"), frontDiv = document.getElementById("front");

    // Axis choice, for three objectives: the third is the points' colour.
    if (M > 2) {
      const options = D.names.map((n, i) => `<option value="${i}">${html(n)}</option>`).join("");
      document.getElementById("axes").innerHTML =
        `<label>x <select id="axis-x">${options}</select></label>` +
        `<label>y <select id="axis-y">${options}</select></label> (colour: the third objective)`;
      const ax = document.getElementById("axis-x"), ay = document.getElementById("axis-y");
      ax.value = "0"; ay.value = "1";
      const changed = () => {
        state.axes = [Number(ax.value), Number(ay.value)];
        drawFront();
      };
      ax.addEventListener("change", changed);
      ay.addEventListener("change", changed);
    }

    // Filters: one pair of sliders per objective (steps of 1/1000 of the front's span; the ends are the
    // front's own extremes, so nothing is lost to rounding), and one toggle per homotopy class.
    const filters = document.getElementById("filters");
    filters.innerHTML = D.names.map((n, i) => `
      <div class="range-row"><span>${html(n)}</span>
        <input type="range" id="min-${i}" min="0" max="${STEPS}" step="1" value="0" aria-label="${html(n)} from">
        <input type="range" id="max-${i}" min="0" max="${STEPS}" step="1" value="${STEPS}" aria-label="${html(n)} to">
      </div><div class="range-row"><span></span><span id="range-text-${i}"></span></div>`).join("");
    const sliderValue = (i, s) => (s <= 0 ? lo[i] : s >= STEPS ? hi[i] : lo[i] + (hi[i] - lo[i]) * s / STEPS);
    D.names.forEach((_, i) => {
      const a = document.getElementById(`min-${i}`), b = document.getElementById(`max-${i}`);
      const update = () => {
        const sa = Number(a.value), sb = Number(b.value);
        state.ranges[i] = [sliderValue(i, Math.min(sa, sb)), sliderValue(i, Math.max(sa, sb))];
        showRange(i);
        filtered();
      };
      a.addEventListener("input", update);
      b.addEventListener("input", update);
      showRange(i);
    });
    function showRange(i) {
      document.getElementById(`range-text-${i}`).textContent =
        `${fmt(state.ranges[i][0], 3)} to ${fmt(state.ranges[i][1], 3)}`;
    }
    document.getElementById("class-toggles").innerHTML = "classes: " + D.classes.map(c =>
      `<label><input type="checkbox" class="class-toggle" value="${html(c)}" checked>` +
      `<span class="swatch" style="background:${D.class_colours[c]}"></span>${html(c)}</label>`).join("");
    for (const box of document.querySelectorAll(".class-toggle")) {
      box.addEventListener("change", () => {
        if (box.checked) state.classes.add(box.value); else state.classes.delete(box.value);
        filtered();
      });
    }

    function isVisible(k) {
      const s = S[k];
      return state.classes.has(s.class) &&
        s.objectives.every((v, i) => v >= state.ranges[i][0] && v <= state.ranges[i][1]);
    }
    function visibleSolutions() {
      return S.map((_, k) => k).filter(isVisible);
    }

    // The map: the image (obstacles over the faint field), one line trace per class holding its visible
    // paths (separated by gaps; each vertex carries its solution's index), then start and goal. The
    // hovered and the selected path are layout shapes: redrawing a shape leaves the traces alone, where a
    // restyle would redraw every path (a second or more with 200 paths of 2,000 points).
    function classTraces() {
      const visible = visibleSolutions();
      return D.classes.map(c => {
        const x = [], y = [], ids = [];
        for (const k of visible) {
          if (S[k].class !== c) continue;
          for (const [px, py] of S[k].path) { x.push(px); y.push(py); ids.push(k); }
          x.push(null); y.push(null); ids.push(null);
        }
        return {type: "scatter", mode: "lines", name: `class ${c}`, x, y, customdata: ids,
                line: {color: D.class_colours[c], width: 1}, opacity: 0.75,
                hovertemplate: `solution %{customdata}<extra>class ${html(c)}</extra>`};
      });
    }
    function pathShape(name, k, colour, width) {
      return {type: "path", name, xref: "x", yref: "y", layer: "above", line: {color: colour, width},
              path: "M" + S[k].path.map(p => `${p[0]},${p[1]}`).join("L")};
    }
    function highlightShapes() {
      const shapes = [];
      if (state.hovered !== null && state.hovered !== state.selected) {
        shapes.push(pathShape("hovered", state.hovered, "#555555", 2.5));
      }
      if (state.selected !== null) shapes.push(pathShape("selected", state.selected, "#D55E00", 3.5));
      return shapes;
    }
    const image = D.image;
    const mapLayout = {
      margin: {l: 60, r: 10, t: 30, b: 50}, showlegend: false, hovermode: "closest",
      title: {text: `paths on the map (${html(D.field_label)}, faint)`, font: {size: 12}},
      xaxis: {title: {text: `x (${unit})`}, range: [image.x0, image.x1], constrain: "domain"},
      yaxis: {title: {text: `y (${unit})`}, range: [image.y0, image.y1], scaleanchor: "x", constrain: "domain"},
      images: [{source: image.source, xref: "x", yref: "y", x: image.x0, y: image.y1, sizex: image.x1 - image.x0,
                sizey: image.y1 - image.y0, sizing: "stretch", layer: "below"}],
    };
    function mapTraces() {
      return classTraces().concat([
        {type: "scatter", mode: "markers+text", name: "start and goal", x: [D.start[0], D.goal[0]],
         y: [D.start[1], D.goal[1]], text: ["start", "goal"], textposition: "top center", hoverinfo: "skip",
         marker: {symbol: ["circle", "star"], size: [11, 15], color: "white", line: {color: "black", width: 1.5}}},
      ]);
    }

    // The front: the visible solutions at their objective values, the representatives, the hovered and
    // the selected point.
    function frontTraces() {
      const [i, j] = state.axes;
      const visible = visibleSolutions();
      const third = D.names.findIndex((_, t) => t !== i && t !== j);
      const marker = {size: 8, symbol: visible.map(k => SYMBOLS[S[k].kind] || "circle"),
                      line: {color: "black", width: 0.5}};
      if (M > 2 && third >= 0) {
        Object.assign(marker, {color: visible.map(k => S[k].objectives[third]), colorscale: "Viridis",
                               colorbar: {title: {text: D.names[third]}, thickness: 12}});
      } else {
        marker.color = visible.map(k => D.class_colours[S[k].class]);
      }
      const text = visible.map(k => describe(k).replace(/\n/g, "<br>"));
      const repKs = Object.values(reps).filter((k, n, all) => all.indexOf(k) === n && isVisible(k));
      const ring = (name, k, colour) => ({
        type: "scatter", mode: "markers", name, x: k === null ? [] : [S[k].objectives[i]],
        y: k === null ? [] : [S[k].objectives[j]], customdata: k === null ? [] : [k], hoverinfo: "skip",
        marker: {size: 17, color: "rgba(0,0,0,0)", line: {color: colour, width: 2.5}}});
      return [
        {type: "scatter", mode: "markers", name: "solutions", x: visible.map(k => S[k].objectives[i]),
         y: visible.map(k => S[k].objectives[j]), customdata: visible, text, hovertemplate: "%{text}<extra></extra>",
         marker},
        {type: "scatter", mode: "text", name: "representatives", x: repKs.map(k => S[k].objectives[i]),
         y: repKs.map(k => S[k].objectives[j]), customdata: repKs, text: repKs.map(k => repOf[k].join(", ")),
         textposition: "top right", hoverinfo: "skip", textfont: {size: 11}},
        ring("hovered", state.hovered, "#555555"),
        ring("selected", state.selected, "#D55E00"),
      ];
    }
    // Fixed axis ranges (the visible solutions' span, padded): plotly's autorange would move every point
    // when a highlight ring appears at an end of the front.
    function span(i) {
      const v = visibleSolutions().map(k => S[k].objectives[i]);
      const a = v.length ? Math.min(...v) : lo[i], b = v.length ? Math.max(...v) : hi[i];
      const pad = b > a ? 0.06 * (b - a) : Math.max(Math.abs(a) * 0.05, 1e-3);
      return [a - pad, b + pad];
    }
    function frontLayout() {
      const [i, j] = state.axes;
      return {margin: {l: 60, r: 10, t: 30, b: 50}, showlegend: false, hovermode: "closest",
              title: {text: `the front (colour: ${M > 2 ? "the third objective" : "homotopy class"}; shape: source)`,
                      font: {size: 12}},
              xaxis: {title: {text: `${D.names[i]} (${D.senses[i]}imise)`}, range: span(i)},
              yaxis: {title: {text: `${D.names[j]} (${D.senses[j]}imise)`}, range: span(j)}};
    }

    function describe(k) {
      const s = S[k];
      const lines = [`solution ${k}${repOf[k] ? " (" + repOf[k].join(", ") + ")" : ""}`];
      D.names.forEach((n, i) => lines.push(`${n}: ${fmt(s.objectives[i])}`));
      lines.push(`class ${s.class}, source ${s.source}`);
      return lines.join("\n");
    }
    function drawDetails() {
      const k = state.selected;
      const box = document.getElementById("details");
      if (k === null) {
        box.innerHTML = "<em>Hover or click a point of the front, or a path on the map.</em>";
      } else {
        const s = S[k];
        const rows = [["solution", `${k}${repOf[k] ? " (" + repOf[k].join(", ") + ")" : ""}`]]
          .concat(D.names.map((n, i) => [n, fmt(s.objectives[i])]))
          .concat([["homotopy class", s.class], ["source", s.source], ["feasible", s.feasible ? "yes" : `no (${s.crossings} crossings)`],
                   ["clearance", s.clearance === null ? "–" : `${fmt(s.clearance)} cells` +
                     (s.clearance_m === null ? "" : ` (${fmt(s.clearance_m)} m)`)],
                   ["max curvature", s.max_curvature === null ? "–" : `${fmt(s.max_curvature)} 1/cell`]]);
        box.innerHTML = "<table>" + rows.map(([a, b]) => `<tr><td>${html(a)}</td><td>${html(b)}</td></tr>`).join("") +
          "</table>";
      }
      const exportable = k !== null && D.exports !== null;
      document.getElementById("download-yaml").disabled = !exportable;
      document.getElementById("download-csv").disabled = !exportable;
    }

    function drawHighlights() {
      Plotly.relayout(mapDiv, {shapes: highlightShapes()});
      const traces = frontTraces();
      Plotly.restyle(frontDiv, {x: [traces[2].x, traces[3].x], y: [traces[2].y, traces[3].y],
                                customdata: [traces[2].customdata, traces[3].customdata]}, [2, 3]);
    }
    function drawFront() {
      Plotly.react(frontDiv, frontTraces(), frontLayout(), CONFIG);
    }
    function filtered() {
      if (state.selected !== null && !isVisible(state.selected)) state.selected = null;
      if (state.hovered !== null && !isVisible(state.hovered)) state.hovered = null;
      Plotly.react(mapDiv, mapTraces(), {...mapLayout, shapes: highlightShapes()}, CONFIG);
      drawFront();
      drawDetails();
    }
    function select(k) {
      state.selected = k;
      drawHighlights();
      drawDetails();
    }
    function hover(k) {
      if (state.hovered === k) return;
      state.hovered = k;
      drawHighlights();
    }
    const solutionOf = ev => {
      const p = ev && ev.points && ev.points[0];
      return p && typeof p.customdata === "number" ? p.customdata : null;
    };

    function download(name, text, type) {
      const link = document.createElement("a");
      link.href = URL.createObjectURL(new Blob([text], {type}));
      link.download = name;
      document.body.appendChild(link);
      link.click();
      link.remove();
    }
    // The same text as hybridplan export (hybridplan/export.py: nav_path_yaml, poses_csv), built from the
    // same formatted numbers.
    function navPathYaml(fields) {
      const stamp = "{sec: 0, nanosec: 0}";
      const lines = ["header:", `  stamp: ${stamp}`, "  frame_id: map", "poses:"];
      for (const [x, y, , qz, qw] of fields) {
        lines.push(`  - header: {stamp: ${stamp}, frame_id: map}`, "    pose:",
                   `      position: {x: ${x}, y: ${y}, z: 0.0}`,
                   `      orientation: {x: 0.0, y: 0.0, z: ${qz}, w: ${qw}}`);
      }
      return lines.join("\n") + "\n";
    }
    function posesCsv(k, fields) {
      return "solution,x,y,yaw\n" + fields.map(([x, y, a]) => `${k},${x},${y},${a}\n`).join("");
    }
    document.getElementById("download-yaml").addEventListener("click", () => {
      const k = state.selected;
      if (k !== null && D.exports) download(`solution-${k}.yaml`, navPathYaml(D.exports[k]), "application/yaml");
    });
    document.getElementById("download-csv").addEventListener("click", () => {
      const k = state.selected;
      if (k !== null && D.exports) download(`solution-${k}.csv`, posesCsv(k, D.exports[k]), "text/csv");
    });

    Plotly.newPlot(mapDiv, mapTraces(), mapLayout, CONFIG);
    Plotly.newPlot(frontDiv, frontTraces(), frontLayout(), CONFIG);
    for (const div of [mapDiv, frontDiv]) {
      div.on("plotly_click", ev => { const k = solutionOf(ev); if (k !== null) select(k); });
      div.on("plotly_hover", ev => { const k = solutionOf(ev); if (k !== null) hover(k); });
      div.on("plotly_unhover", () => hover(null));
    }
    // For scripts and the browser tests: the page's state and what it shows.
    window.hybridplan = {data: D, state, visibleSolutions, select, ready: true};
  }

  function ablationPage() {
    app.innerHTML = `<h1>${html(D.title)}</h1><div id="attainment" style="height:640px"></div>
      <p class="controls">Lines: each arm's median attainment surface (what at least half of its runs attain).
      Points: each run's final front; hover one for its run, seed and hypervolume (at the study's reference
      point ${html(JSON.stringify(D.reference_point))}).</p>`;
    const traces = [];
    for (const arm of D.arms) {
      const colour = D.colours[arm];
      for (const run of D.runs[arm]) {
        const text = `${arm}, run ${run.run}<br>seed ${run.seed}<br>hypervolume ${fmt(run.hypervolume)}`;
        traces.push({type: "scatter", mode: "markers", name: `${arm} run ${run.run}`, legendgroup: arm,
                     showlegend: false, x: run.values.map(v => v[0]), y: run.values.map(v => v[1]),
                     text: run.values.map(() => text), hovertemplate: "%{text}<extra></extra>",
                     customdata: run.values.map(() => [arm, run.run, run.seed, run.hypervolume]),
                     marker: {size: 5, color: colour, opacity: 0.45}});
      }
      const surface = D.surfaces[arm];
      traces.push({type: "scatter", mode: "lines", name: `${arm} (median attainment)`, legendgroup: arm,
                   x: surface.map(v => v[0]), y: surface.map(v => v[1]), line: {color: colour, width: 2.5, shape: "hv"},
                   hoverinfo: "skip"});
    }
    if (D.exact_front) {
      traces.push({type: "scatter", mode: "lines", name: "exact lattice front", x: D.exact_front.map(v => v[0]),
                   y: D.exact_front.map(v => v[1]), line: {color: "black", width: 1, dash: "dot", shape: "hv"},
                   hoverinfo: "skip"});
    }
    Plotly.newPlot("attainment", traces, {
      hovermode: "closest", margin: {l: 60, r: 10, t: 20, b: 50},
      xaxis: {title: {text: `${D.names[0]} (${D.senses[0]}imise)`}},
      yaxis: {title: {text: `${D.names[1]} (${D.senses[1]}imise)`}}}, CONFIG);
    window.hybridplan = {data: D, ready: true};
  }
})();
