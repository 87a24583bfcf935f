// rsk view: choose a clip (timeline, strip, slider, keys) and light what it asserts in the one layout.
(function () {
  "use strict";
  var timings = { start: performance.now() };  // ms since navigation start, for the browser test
  var data = JSON.parse(document.getElementById("rsk-data").textContent);
  timings.parsed = performance.now();
  var clips = data.clips;
  var first = data.first;
  var graph = document.getElementById("graph");
  var timeline = document.getElementById("timeline");
  var slider = document.getElementById("slider");
  var strip = document.getElementById("strip");
  var detail = document.getElementById("detail");
  var SVGNS = "http://www.w3.org/2000/svg";
  var current = -1;

  function el(tag, cls, text) {
    var e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = text;
    return e;
  }
  function fmt(t) { return (Math.round(t * 100) / 100).toFixed(2); }
  function isLow(c) { return c.conf !== null && c.conf < 0.5; }

  // Graph elements that change with the moment: every node and edge Graphviz drew with our ids.
  var parts = [];
  Object.keys(first).forEach(function (id) {
    var node = document.getElementById(id);
    if (node) parts.push({ id: id, el: node, first: first[id], state: "" });
  });
  graph.querySelectorAll("g.node, g.edge").forEach(function (g) {
    if (!(g.id in first)) g.classList.add("future");
  });

  // Timeline: one entry per clip, built in one fragment.
  var frag = document.createDocumentFragment();
  clips.forEach(function (c, k) {
    var li = el("li");
    li.dataset.k = k;
    li.className = "clip";
    li.appendChild(el("span", "k", "#" + c.i));
    li.appendChild(el("span", "t", fmt(c.s) + "–" + fmt(c.e)));
    var cap = el("span", "c" + (c.att !== null ? " att" : ""), c.cap || "(no caption)");
    cap.title = c.cap;
    li.appendChild(cap);
    li.appendChild(el("span", "p" + (isLow(c) ? " low" : ""), c.conf === null ? "–" : c.conf.toFixed(2)));
    frag.appendChild(li);
  });
  timeline.appendChild(frag);
  timings.timeline = performance.now();
  timeline.addEventListener("click", function (ev) {
    var li = ev.target.closest("li.clip");
    if (li) select(+li.dataset.k);
  });

  // Confidence strip: one bar per clip, its height the confidence.
  var n = clips.length;
  strip.setAttribute("viewBox", "0 0 " + Math.max(n, 1) + " 1");
  strip.setAttribute("preserveAspectRatio", "none");
  clips.forEach(function (c, k) {
    var r = document.createElementNS(SVGNS, "rect");
    var h = c.conf === null ? 1 : Math.max(0.04, c.conf);
    r.setAttribute("x", k + 0.08); r.setAttribute("width", 0.84);
    r.setAttribute("y", 1 - h); r.setAttribute("height", h);
    r.setAttribute("class", "bar" + (isLow(c) ? " low" : ""));
    strip.appendChild(r);
  });
  var cursor = document.createElementNS(SVGNS, "rect");
  cursor.setAttribute("class", "cursor"); cursor.setAttribute("y", 0); cursor.setAttribute("height", 1); cursor.setAttribute("width", 1);
  strip.appendChild(cursor);
  strip.addEventListener("click", function (ev) {
    var box = strip.getBoundingClientRect();
    select(Math.min(n - 1, Math.max(0, Math.floor((ev.clientX - box.left) / box.width * n))));
  });

  // Steps and tasks: bars over the clips they were derived from, in the strip's clip coordinates.
  var steps = data.steps || [], tasks = data.tasks || [];
  var stepBars = [], taskBars = [];
  var lanes = document.getElementById("lanes");
  function laneBar(lane, cls, text, title, a, b, first) {
    var bar = el("div", "bar " + cls, text);
    bar.style.left = (100 * a / Math.max(n, 1)) + "%";
    bar.style.width = (100 * (b - a + 1) / Math.max(n, 1)) + "%";
    bar.title = title;
    bar.dataset.k = first;
    lane.appendChild(bar);
    return bar;
  }
  function roleText(roles) {
    var names = { hasAgent: "agent", hasSource: "source", hasDestination: "destination", hasPatient: "patient" };
    return Object.keys(roles).map(function (r) { return (names[r] || r) + " " + roles[r]; }).join(", ");
  }
  steps.forEach(function (st) {
    var conf = st.conf === null ? "" : ", confidence " + st.conf.toFixed(2);
    stepBars.push(laneBar(document.getElementById("step-lane"), "act-" + st.act, st.text,
      "step " + st.i + " · " + fmt(st.s) + "–" + fmt(st.e) + " s: " + st.text + " (" + st.n + " clip" + (st.n === 1 ? "" : "s") + conf + ")",
      st.a, st.b, st.a));
  });
  tasks.forEach(function (t) {
    taskBars.push(laneBar(document.getElementById("task-lane"), t.type, t.label,
      t.label + " · " + fmt(t.s) + "–" + fmt(t.e) + " s · " + roleText(t.roles), t.a, t.b, t.a));
  });
  if (steps.length) {
    var note = el("div", null, steps.length + " steps, " + tasks.length + " tasks" +
      (data.derived ? " (derived from the clips here: the source has no steps; rsk episodes writes them)" : ""));
    note.id = "lanes-note";
    lanes.parentNode.insertBefore(note, lanes.nextSibling);
  } else lanes.classList.add("empty");
  lanes.addEventListener("click", function (ev) {
    var bar = ev.target.closest(".bar");
    if (bar) select(+bar.dataset.k);
  });
  var litStep = -1, litTask = -1;
  function lightLanes(k) {
    var j = data.clipStep ? data.clipStep[k] : -1;
    var t = j >= 0 && steps[j].task !== null ? steps[j].task : -1;
    if (litStep >= 0) stepBars[litStep].classList.remove("now");
    if (litTask >= 0) taskBars[litTask].classList.remove("now");
    if (j >= 0) stepBars[j].classList.add("now");
    if (t >= 0) taskBars[t].classList.add("now");
    litStep = j; litTask = t;
    return [j, t];
  }

  // Time slider: the clip shown is the latest one started at or before t.
  var starts = clips.map(function (c) { return c.s; });
  if (n) {
    slider.min = clips[0].s;
    slider.max = Math.max.apply(null, clips.map(function (c) { return c.e; }));
    slider.step = "any";
  }
  function clipAt(t) {
    var lo = 0, hi = n - 1, best = 0;
    while (lo <= hi) {
      var mid = (lo + hi) >> 1;
      if (starts[mid] <= t) { best = mid; lo = mid + 1; } else hi = mid - 1;
    }
    return best;
  }
  slider.addEventListener("input", function () { select(clipAt(+slider.value), +slider.value); });
  document.getElementById("prev").addEventListener("click", function () { select(Math.max(0, current - 1)); });
  document.getElementById("next").addEventListener("click", function () { select(Math.min(n - 1, current + 1)); });
  document.addEventListener("keydown", function (ev) {
    if (ev.target && ev.target.tagName === "INPUT" && ev.target.type !== "checkbox" && ev.target.type !== "range") return;
    var to = { ArrowLeft: current - 1, ArrowRight: current + 1, Home: 0, End: n - 1 }[ev.key];
    if (to !== undefined) { ev.preventDefault(); select(Math.min(n - 1, Math.max(0, to))); }
  });
  document.getElementById("show-ontology").addEventListener("change", function (ev) {
    graph.classList.toggle("no-ontology", !ev.target.checked);
  });
  document.getElementById("show-past").addEventListener("change", function (ev) {
    graph.classList.toggle("no-past", !ev.target.checked);
  });

  function showDetail(c) {
    detail.textContent = "";
    detail.appendChild(el("h2", null, "Clip " + c.i + " · " + fmt(c.s) + "–" + fmt(c.e) + " s"));
    detail.appendChild(el("div", "cap", c.cap || "(no caption)"));
    if (c.conf !== null) {
      var bar = el("div", "confbar" + (isLow(c) ? " low" : ""));
      var fill = el("i"); fill.style.width = (100 * c.conf).toFixed(1) + "%";
      bar.appendChild(fill);
      detail.appendChild(el("div", null, "confidence " + c.conf.toFixed(3)));
      detail.appendChild(bar);
    }
    if (c.facts.length) {
      var ul = el("ul");
      c.facts.forEach(function (f) { ul.appendChild(el("li", null, f[0] + " " + f[1] + " " + f[2])); });
      detail.appendChild(ul);
    }
    if (c.att !== null) {
      var img = el("img"); img.src = data.images[c.att]; img.alt = "attention of clip " + c.i;
      detail.appendChild(img);
    }
  }

  function showEpisode(j, t) {
    if (j >= 0) {
      var st = steps[j];
      detail.appendChild(el("div", "step", "Step " + st.i + " · " + fmt(st.s) + "–" + fmt(st.e) + " s: " + st.text));
    }
    if (t >= 0) {
      var task = tasks[t];
      detail.appendChild(el("div", "task", task.label + " · " + fmt(task.s) + "–" + fmt(task.e) + " s · " + roleText(task.roles)));
    }
  }

  function select(k, t) {
    if (!n || k < 0 || k >= n) return;
    var c = clips[k];
    var lit = {};
    c.n.forEach(function (id) { lit[id] = true; });
    c.d.forEach(function (id) { lit[id] = true; });
    var known = {};  // the classes and axioms of the entities this clip mentions
    c.n.forEach(function (id) { (data.classes[id] || []).forEach(function (x) { known[x] = true; }); });
    for (var i = 0; i < parts.length; i++) {
      var p = parts[i];
      var state = lit[p.id] ? "now" : known[p.id] ? "known" : p.first <= k ? "past" : "future";
      if (state !== p.state) {
        if (p.state) p.el.classList.remove(p.state);
        p.el.classList.add(state);
        p.state = state;
      }
    }
    if (current >= 0) timeline.children[current].classList.remove("selected");
    var row = timeline.children[k];
    row.classList.add("selected");
    if (current >= 0) row.scrollIntoView({ block: "nearest" });  // the first row is in view already
    current = k;
    if (t === undefined) slider.value = c.s;
    document.getElementById("time").textContent = "t = " + fmt(t === undefined ? c.s : t) + " s";
    document.getElementById("now").textContent = "clip " + c.i + ": " + (c.cap || "(no caption)");
    cursor.setAttribute("x", k);
    showDetail(c);
    var here = lightLanes(k);
    showEpisode(here[0], here[1]);
    document.body.dataset.selected = k;
  }

  // Legend, in the same shapes' colours as `rsk draw`.
  var legend = document.getElementById("legend");
  Object.keys(data.legend.nodes).forEach(function (kind) {
    var s = data.legend.nodes[kind];
    var item = el("span"); var sw = el("span", "sw");
    sw.style.background = s.fill; sw.style.borderColor = s.stroke;
    if (s.shape === "ellipse") sw.style.borderRadius = "50%";
    item.appendChild(sw); item.appendChild(document.createTextNode(kind));
    legend.appendChild(item);
  });
  data.legend.edges.forEach(function (e) {
    var item = el("span"); var ln = el("span", "ln");
    ln.style.borderTopStyle = e[3]; ln.style.borderTopColor = e[2];
    item.appendChild(ln); item.appendChild(document.createTextNode(e[1]));
    legend.appendChild(item);
  });
  legend.appendChild(el("span", null, "· lit: this clip; faded: earlier clips; hidden: later clips"));

  // Answers computed at build time with SPARQL.
  var answers = document.getElementById("answers");
  data.answers.forEach(function (a) {
    var box = el("div", "qa");
    box.appendChild(el("h3", null, a.question));
    if (!a.rows.length) box.appendChild(el("p", null, "no answer in this graph"));
    else {
      var table = el("table"); var head = el("tr");
      a.columns.forEach(function (col) { head.appendChild(el("th", null, col)); });
      table.appendChild(head);
      a.rows.forEach(function (r) {
        var tr = el("tr");
        r.forEach(function (v) { tr.appendChild(el("td", null, String(v))); });
        table.appendChild(tr);
      });
      box.appendChild(table);
    }
    var det = el("details"); det.appendChild(el("summary", null, "SPARQL"));
    det.appendChild(el("pre", null, a.sparql));
    box.appendChild(det);
    answers.appendChild(box);
  });
  if (data.missingImages) {
    answers.appendChild(el("p", null, data.missingImages + " attention file(s) named in the graph were not found beside it."));
  }

  // Zoom (wheel, around the pointer), pan (drag), reset (double-click) on the graph's viewBox.
  var svgEl = document.getElementById("graph-svg");
  if (svgEl) {
    var home = svgEl.getAttribute("viewBox").split(/[ ,]+/).map(Number);
    var vb = home.slice();
    var apply = function () { svgEl.setAttribute("viewBox", vb.join(" ")); };
    var toGraph = function (ev) {
      var r = svgEl.getBoundingClientRect();
      var s = Math.max(vb[2] / r.width, vb[3] / r.height);
      var ox = (r.width * s - vb[2]) / 2, oy = (r.height * s - vb[3]) / 2;  // letterboxing of "meet"
      return [vb[0] + (ev.clientX - r.left) * s - ox, vb[1] + (ev.clientY - r.top) * s - oy, s];
    };
    svgEl.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      var p = toGraph(ev), f = ev.deltaY < 0 ? 1 / 1.2 : 1.2;
      vb = [p[0] - (p[0] - vb[0]) * f, p[1] - (p[1] - vb[1]) * f, vb[2] * f, vb[3] * f];
      apply();
    }, { passive: false });
    var drag = null;
    svgEl.addEventListener("mousedown", function (ev) { drag = [ev.clientX, ev.clientY, toGraph(ev)[2]]; });
    window.addEventListener("mousemove", function (ev) {
      if (!drag) return;
      vb[0] -= (ev.clientX - drag[0]) * drag[2]; vb[1] -= (ev.clientY - drag[1]) * drag[2];
      drag[0] = ev.clientX; drag[1] = ev.clientY;
      apply();
    });
    window.addEventListener("mouseup", function () { drag = null; });
    svgEl.addEventListener("dblclick", function () { vb = home.slice(); apply(); });
  }

  timings.built = performance.now();
  select(0);
  timings.ready = performance.now();
  window.rsk = { select: select, clips: clips.length, readyMs: timings.ready, timings: timings };
  document.body.dataset.ready = "1";
  // The first frame drawn after the script: what a person waits for.
  requestAnimationFrame(function () {
    setTimeout(function () { timings.painted = performance.now(); document.body.dataset.painted = "1"; }, 0);
  });
})();
