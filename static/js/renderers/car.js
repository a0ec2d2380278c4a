/* Car study renderer (studies/car/robot.pddl).
 *
 * Two kinds of scene, chosen from the problem's facts:
 * - a road: lanes side by side (leftof), segments in the driving direction (next), drawn left to
 *   right with the leftmost lane on top; the autonomous car (red), other cars (grey), the parked
 *   police car (white and blue with its light bar), pedestrians, parking spaces, speed limits and
 *   closed lane ends (occupied cells with no car). A lane change in progress (squeezing*) shows
 *   the car a third or two thirds of the way over; turn lights blink; "slow" and "stopped" show
 *   as badges and brake lights.
 * - a four-way stop (stopsign): crossing roads, stop signs, the approach segments of the
 *   autonomous car from the south, the exits (x1, x2 of north-out, east-out, west-out), the other
 *   cars at their stop lines until their crossing tick (crossesat) has come, the clock, and the
 *   three waiting stages (waiting1..3) as dots.
 */
(function () {
  "use strict";
  var R = window.ExplicableRenderers;
  var S = R.svg;
  var A = R.atoms;
  var W = 800, H = 420;

  function chain(pairs) {
    /* Order items linked by (a, b) pairs into chains, each from its head. */
    var next = {}, hasPrev = {}, items = {};
    pairs.forEach(function (p) { next[p[0]] = p[1]; hasPrev[p[1]] = true; items[p[0]] = items[p[1]] = true; });
    var heads = Object.keys(items).filter(function (x) { return !hasPrev[x]; }).sort(A.naturalCompare);
    return heads.map(function (head) {
      var out = [head], seen = {}; seen[head] = true;
      while (next[out[out.length - 1]] && !seen[next[out[out.length - 1]]]) {
        out.push(next[out[out.length - 1]]); seen[out[out.length - 1]] = true;
      }
      return out;
    });
  }

  function cellSet(state, pred) {
    var set = {};
    A.argsOf(state, pred).forEach(function (a) { set[a[0] + "|" + a[1]] = true; });
    return set;
  }

  /* --- shared drawing --- */
  function car(parent, x, y, opts) {
    /* A car centred at (x, y), pointing at `opts.angle` degrees (0 = to the right). */
    var g = S.el("g", { transform: "translate(" + x + "," + y + ") rotate(" + (opts.angle || 0) + ")",
      "class": "car " + (opts.kind || "other") + (opts.faded ? " faded" : "") }, parent);
    var w = opts.w || 58, h = opts.h || 28;
    if (opts.kind === "ego") S.el("rect", { x: -w / 2 - 5, y: -h / 2 - 5, width: w + 10, height: h + 10, rx: 10, "class": "car-glow" }, g);
    S.el("rect", { x: -w / 2, y: -h / 2, width: w, height: h, rx: 7, "class": "car-body" }, g);
    S.el("rect", { x: w / 2 - 20, y: -h / 2 + 4, width: 10, height: h - 8, rx: 2, "class": "car-glass" }, g);
    S.el("rect", { x: -w / 2 + 8, y: -h / 2 + 5, width: 8, height: h - 10, rx: 2, "class": "car-glass" }, g);
    if (opts.kind === "police") {
      S.el("rect", { x: -6, y: -h / 2 + 2, width: 6, height: h / 2 - 2, "class": "siren red" }, g);
      S.el("rect", { x: -6, y: 0, width: 6, height: h / 2 - 2, "class": "siren blue" }, g);
      S.text("POLICE", { x: -w / 2 + 22, y: 4, "class": "police-text", transform: "rotate(0)" }, g);
    }
    if (opts.left) {
      S.el("circle", { cx: w / 2 - 4, cy: -h / 2 + 1, r: 5, "class": "blinker" }, g);
      S.el("circle", { cx: -w / 2 + 4, cy: -h / 2 + 1, r: 5, "class": "blinker" }, g);
    }
    if (opts.right) {
      S.el("circle", { cx: w / 2 - 4, cy: h / 2 - 1, r: 5, "class": "blinker" }, g);
      S.el("circle", { cx: -w / 2 + 4, cy: h / 2 - 1, r: 5, "class": "blinker" }, g);
    }
    if (opts.stopped) {
      S.el("rect", { x: -w / 2 - 2, y: -h / 2 + 2, width: 4, height: 7, "class": "brake" }, g);
      S.el("rect", { x: -w / 2 - 2, y: h / 2 - 9, width: 4, height: 7, "class": "brake" }, g);
    }
    return g;
  }

  function badge(parent, x, y, label, cls) {
    var w = label.length * 7 + 14;
    var g = S.el("g", { "class": "badge " + (cls || "") }, parent);
    S.el("rect", { x: x - w / 2, y: y - 10, width: w, height: 18, rx: 9 }, g);
    S.text(label, { x: x, y: y + 3, "text-anchor": "middle" }, g);
  }

  function pedestrian(parent, x, y) {
    var g = S.el("g", { "class": "pedestrian", transform: "translate(" + x + "," + y + ")" }, parent);
    S.el("circle", { cx: 0, cy: -9, r: 4 }, g);
    S.el("path", { d: "M0,-5 L0,5 M0,5 L-4,12 M0,5 L4,12 M-5,-1 L5,-1" }, g);
  }

  function stopSign(parent, x, y, size) {
    var r = size || 13, pts = [];
    for (var i = 0; i < 8; i++) {
      var a = Math.PI / 8 + i * Math.PI / 4;
      pts.push((x + r * Math.cos(a)).toFixed(1) + "," + (y + r * Math.sin(a)).toFixed(1));
    }
    var g = S.el("g", { "class": "stop-sign" }, parent);
    S.el("polygon", { points: pts.join(" ") }, g);
    S.text("STOP", { x: x, y: y + 3, "text-anchor": "middle" }, g);
  }

  function header(svg, frame) {
    S.el("rect", { x: 0, y: 0, width: W, height: 34, "class": "scene-header" }, svg);
    S.text(frame.action ? "Step " + frame.step + ": " + frame.action : "The starting situation",
      { x: 14, y: 22, "class": "scene-title" }, svg);
  }

  /* --- road scenes --- */
  function setupRoad(data, state) {
    var lanes = chain(A.argsOf(state, "leftof"));
    lanes = lanes.length ? lanes[0] : A.objectsOfType(data, "lane");
    A.objectsOfType(data, "lane").forEach(function (l) { if (lanes.indexOf(l) < 0) lanes.push(l); });
    var segs = chain(A.argsOf(state, "next"));
    var segments = segs.length ? segs.reduce(function (a, b) { return a.length >= b.length ? a : b; }) : [];
    A.objectsOfType(data, "segment").forEach(function (s) { if (segments.indexOf(s) < 0) segments.push(s); });
    return { lanes: lanes, segments: segments };
  }

  function drawRoad(svg, layout, frame, data) {
    var state = frame.state;
    var lanes = layout.lanes, segments = layout.segments;
    var laneH = Math.min(96, (H - 34 - 110) / Math.max(1, lanes.length));
    var top = Math.round(34 + (H - 34 - laneH * lanes.length) / 2 - 6);
    var left = 40, segW = (W - 2 * left) / Math.max(1, segments.length);
    var roadH = laneH * lanes.length;
    S.el("rect", { x: 0, y: 34, width: W, height: H - 34, "class": "grass" }, svg);
    S.el("rect", { x: 0, y: top - 8, width: W, height: roadH + 16, "class": "kerb" }, svg);
    S.el("rect", { x: 0, y: top, width: W, height: roadH, "class": "asphalt" }, svg);
    for (var i = 1; i < lanes.length; i++) {
      S.el("line", { x1: 0, y1: top + i * laneH, x2: W, y2: top + i * laneH, "class": "lane-mark" }, svg);
    }
    function cx(s) { return left + (segments.indexOf(s) + 0.5) * segW; }
    function cy(l) { return top + (lanes.indexOf(l) + 0.5) * laneH; }
    segments.forEach(function (s, k) {
      S.text(s, { x: left + (k + 0.5) * segW, y: top + roadH + 30, "text-anchor": "middle", "class": "axis" }, svg);
    });
    lanes.forEach(function (l) { S.text(l, { x: 6, y: cy(l) + 4, "class": "axis lane-name" }, svg); });
    S.text("driving direction \u2192", { x: W - 14, y: top - 16, "text-anchor": "end", "class": "axis" }, svg);

    // where the autonomous car has to get to
    (data.goal || []).forEach(function (atom) {
      if (atom.indexOf("(not") === 0) return;
      var g = A.parse(atom);
      if (g.pred !== "at" || segments.indexOf(g.args[1]) < 0 || lanes.indexOf(g.args[2]) < 0) return;
      var x = cx(g.args[1]), y = cy(g.args[2]);
      S.el("rect", { x: x - segW / 2 + 4, y: y - laneH / 2 + 4, width: segW - 8, height: laneH - 8, rx: 6, "class": "goal-cell" }, svg);
      S.text("goal", { x: x + segW / 2 - 10, y: y + laneH / 2 - 10, "text-anchor": "end", "class": "goal-text" }, svg);
    });
    var cars = {};
    A.argsOf(state, "at").forEach(function (a) { cars[a[1] + "|" + a[2]] = a[0]; });
    function cellDecor(pred, draw) {
      A.argsOf(state, pred).forEach(function (a) {
        if (segments.indexOf(a[0]) >= 0 && lanes.indexOf(a[1]) >= 0) draw(cx(a[0]), cy(a[1]), a);
      });
    }
    cellDecor("parkingspot", function (x, y) {
      S.el("rect", { x: x - segW / 2 + 6, y: y - laneH / 2 + 6, width: segW - 12, height: laneH - 12, rx: 4, "class": "parking" }, svg);
      S.text("P", { x: x - segW / 2 + 18, y: y - laneH / 2 + 24, "class": "parking-p" }, svg);
    });
    cellDecor("speedlimit", function (x, y) {
      var g = S.el("g", { "class": "speed-sign" }, svg);
      S.el("circle", { cx: x + segW / 2 - 16, cy: y - laneH / 2 + 16, r: 12 }, g);
      S.text("30", { x: x + segW / 2 - 16, y: y - laneH / 2 + 20, "text-anchor": "middle" }, g);
    });
    cellDecor("besideemergency", function (x, y) {
      S.el("rect", { x: x - segW / 2 + 3, y: y - laneH / 2 + 3, width: segW - 6, height: laneH - 6, rx: 4, "class": "emergency-zone" }, svg);
    });
    cellDecor("pedestrian", function (x, y, a) {
      var edge = lanes.indexOf(a[1]) === lanes.length - 1 ? top + roadH + 4 : top - 4;
      pedestrian(svg, x, edge);
    });
    cellDecor("occupied", function (x, y, a) {
      if (cars[a[0] + "|" + a[1]]) return;
      var g = S.el("g", { "class": "barrier" }, svg);
      S.el("rect", { x: x - 18, y: y - laneH / 2 + 8, width: 36, height: laneH - 16, rx: 3 }, g);
      S.text("closed", { x: x, y: y + 4, "text-anchor": "middle" }, g);
    });

    A.argsOf(state, "at").forEach(function (a) {
      var name = a[0];
      if (segments.indexOf(a[1]) < 0 || lanes.indexOf(a[2]) < 0) return;
      var x = cx(a[1]), y = cy(a[2]);
      var ego = A.has(state, "autonomous", name);
      var kind = ego ? "ego" : A.has(state, "policecar", name) ? "police" : "other";
      var offset = 0;
      if (ego) {
        if (A.has(state, "squeezingleft", name)) offset = -laneH / 3;
        if (A.has(state, "squeezingleft2", name)) offset = -2 * laneH / 3;
        if (A.has(state, "squeezingright", name)) offset = laneH / 3;
        if (A.has(state, "squeezingright2", name)) offset = 2 * laneH / 3;
      }
      car(svg, x, y + offset, { kind: kind, angle: offset ? (offset < 0 ? -10 : 10) : 0,
        left: A.has(state, "leftlighton", name), right: A.has(state, "rightlighton", name),
        stopped: A.has(state, "stopped", name) });
      if (ego) {
        var tags = [];
        if (A.has(state, "stopped", name)) tags.push(["stopped", "bad"]);
        else if (A.has(state, "slow", name)) tags.push(["slow", "calm"]);
        if (A.has(state, "leftlighton", name)) tags.push(["left signal", "warn"]);
        if (A.has(state, "rightlighton", name)) tags.push(["right signal", "warn"]);
        if (offset) tags.push(["changing lane " + Math.round(Math.abs(offset) / laneH * 3) + "/3", "calm"]);
        tags.forEach(function (t, k) { badge(svg, x, y + offset - laneH / 2 - 4 - k * 20 + (lanes.indexOf(a[2]) === 0 && !offset ? laneH + 8 + k * 40 : 0), t[0], t[1]); });
      }
    });
    legend(svg, state, data);
  }

  function legend(svg, state) {
    var y = H - 14, x = 14;
    var items = [["ego", "autonomous car"], ["other", "other car"]];
    if (A.argsOf(state, "policecar").length) items.push(["police", "police car"]);
    items.forEach(function (it) {
      var g = S.el("g", { "class": "car " + it[0] }, svg);
      S.el("rect", { x: x, y: y - 10, width: 22, height: 12, rx: 3, "class": "car-body" }, g);
      S.text(it[1], { x: x + 28, y: y, "class": "legend" }, svg);
      x += 28 + it[1].length * 7 + 24;
    });
  }

  /* --- four-way stop --- */
  var CX = 400, CY = 220, HALF = 62;
  var NEAR = HALF + 36;          // centre of the cell at the stop line (or the first exit cell)
  var CAR_HALF = 32;             // half the ego car's length with its glow, and a margin
  var STEP = 64;                 // cell spacing where there is room

  /* Cell spacing along one arm, so that `count` cells fit between NEAR and the picture's edge
   * (`room`): the approach of the first car test problem (s0 s1 s2, from the south) would
   * otherwise put the car at s0 below the picture. */
  function spacing(count, room) {
    return count > 1 ? Math.min(STEP, (room - NEAR - CAR_HALF) / (count - 1)) : STEP;
  }

  function clamp(v, size) {
    /* A car centre kept far enough from the edges (and from the header) to be drawn whole. */
    return Math.max(34 + CAR_HALF, Math.min(size - CAR_HALF, v));
  }

  function armRooms() {
    return { north: CY - 34, south: H - CY, east: W - CX, west: CX };
  }

  function position(lane, seg, approach, exits) {
    /* Where (seg, lane) is on the crossing; null for cells the layout does not know. */
    var dir = lane.split("-")[0], io = lane.split("-")[1];
    var rooms = armRooms();
    if (io === "in") {
      var k = approach.indexOf(seg);            // 0 = farthest, last = at the stop line
      var depth = k < 0 ? 0 : (approach.length - 1 - k);
      var d = NEAR + depth * spacing(approach.length, rooms[dir] || STEP);
      if (dir === "south") return { x: CX + 31, y: CY + d, angle: -90 };
      if (dir === "north") return { x: CX - 31, y: CY - d, angle: 90 };
      if (dir === "east") return { x: CX + d, y: CY - 31, angle: 180 };
      if (dir === "west") return { x: CX - d, y: CY + 31, angle: 0 };
    }
    if (io === "out") {
      var j = exits.indexOf(seg);
      var e = NEAR + Math.max(0, j) * spacing(exits.length, rooms[dir] || STEP);
      if (dir === "north") return { x: CX + 31, y: CY - e, angle: -90 };
      if (dir === "south") return { x: CX - 31, y: CY + e, angle: 90 };
      if (dir === "east") return { x: CX + e, y: CY + 31, angle: 0 };
      if (dir === "west") return { x: CX - e, y: CY - 31, angle: 180 };
    }
    return null;
  }

  function drawCrossing(svg, layout, frame) {
    var state = frame.state;
    S.el("rect", { x: 0, y: 34, width: W, height: H - 34, "class": "grass" }, svg);
    S.el("rect", { x: CX - HALF, y: 34, width: 2 * HALF, height: H - 34, "class": "asphalt" }, svg);
    S.el("rect", { x: 0, y: CY - HALF, width: W, height: 2 * HALF, "class": "asphalt" }, svg);
    S.el("line", { x1: CX, y1: 34, x2: CX, y2: CY - HALF, "class": "centre-line" }, svg);
    S.el("line", { x1: CX, y1: CY + HALF, x2: CX, y2: H, "class": "centre-line" }, svg);
    S.el("line", { x1: 0, y1: CY, x2: CX - HALF, y2: CY, "class": "centre-line" }, svg);
    S.el("line", { x1: CX + HALF, y1: CY, x2: W, y2: CY, "class": "centre-line" }, svg);
    // stop lines and signs on the four approaches
    S.el("line", { x1: CX, y1: CY + HALF + 4, x2: CX + HALF, y2: CY + HALF + 4, "class": "stop-line" }, svg);
    S.el("line", { x1: CX - HALF, y1: CY - HALF - 4, x2: CX, y2: CY - HALF - 4, "class": "stop-line" }, svg);
    S.el("line", { x1: CX + HALF + 4, y1: CY - HALF, x2: CX + HALF + 4, y2: CY, "class": "stop-line" }, svg);
    S.el("line", { x1: CX - HALF - 4, y1: CY, x2: CX - HALF - 4, y2: CY + HALF, "class": "stop-line" }, svg);
    stopSign(svg, CX + HALF + 20, CY + HALF + 22);
    stopSign(svg, CX - HALF - 20, CY - HALF - 22);
    stopSign(svg, CX + HALF + 22, CY - HALF - 20);
    stopSign(svg, CX - HALF - 22, CY + HALF + 20);

    (layout.data.goal || []).forEach(function (atom) {
      var g = A.parse(atom);
      if (atom.indexOf("(not") === 0 || g.pred !== "at") return;
      var p = position(g.args[2], g.args[1], layout.approach, layout.exits);
      if (!p) return;
      var vertical = p.angle === 90 || p.angle === -90;
      S.el("rect", { x: p.x - (vertical ? 24 : 36), y: p.y - (vertical ? 36 : 24), width: vertical ? 48 : 72,
        height: vertical ? 72 : 48, rx: 6, "class": "goal-cell" }, svg);
      S.text("goal", { x: p.x, y: p.y + (vertical ? 52 : 40), "text-anchor": "middle", "class": "goal-text" }, svg);
    });
    var ticks = chain(A.argsOf(state, "nexttick"));
    ticks = ticks.length ? ticks[0] : [];
    var now = A.argsOf(state, "clock").map(function (a) { return a[0]; })[0];
    var nowIndex = ticks.indexOf(now);
    var crosses = {};
    A.argsOf(state, "crossesat").forEach(function (a) { crosses[a[0]] = ticks.indexOf(a[1]); });

    A.argsOf(state, "at").forEach(function (a) {
      var name = a[0], p = position(a[2], a[1], layout.approach, layout.exits);
      if (!p) return;
      var ego = A.has(state, "autonomous", name);
      var gone = !ego && crosses[name] !== undefined && nowIndex >= crosses[name];
      if (gone) {
        // a car with priority that already crossed: shown faded past the crossing
        // straight across, on the far arm's outgoing lane, a little past the crossing
        var across = { "90": [CX - 31, CY + NEAR + 40], "-90": [CX + 31, CY - NEAR - 40],
                       "0": [CX + NEAR + 100, CY + 31], "180": [CX - NEAR - 100, CY - 31] }[String(p.angle)];
        p = { x: clamp(across[0], W), y: clamp(across[1], H), angle: p.angle };
      }
      car(svg, p.x, p.y, { kind: ego ? "ego" : "other", angle: p.angle, faded: gone,
        left: A.has(state, "leftlighton", name), right: A.has(state, "rightlighton", name),
        stopped: A.has(state, "stopped", name), w: 52, h: 26 });
      if (!ego && crosses[name] !== undefined && !gone) {
        badge(svg, p.x, p.y + (p.angle === 0 || p.angle === 180 ? -24 : 0) + (p.angle === 90 ? -40 : 0),
          "goes at " + ticks[crosses[name]], "calm");
      }
      if (ego) {
        var waited = ["waiting1", "waiting2", "waiting3"].filter(function (w) { return A.has(state, w, name); }).length;
        var bx = CX + HALF + 150, by = CY + HALF + 70;
        var g = S.el("g", { "class": "wait-dots" }, svg);
        S.el("rect", { x: bx - 62, y: by - 18, width: 150, height: 36, rx: 8, "class": "wait-box" }, g);
        S.text("waited", { x: bx - 50, y: by + 5, "class": "axis" }, g);
        for (var i = 0; i < 3; i++) S.el("circle", { cx: bx + 14 + i * 22, cy: by, r: 7, "class": i < waited ? "dot on" : "dot" }, g);
        var below = p.y + 46 > H - 12 ? p.y - 46 : p.y + 46;
        if (A.has(state, "stopped", name)) badge(svg, p.x, below, "stopped", "bad");
        else if (A.has(state, "slow", name)) badge(svg, p.x, below, "slow", "calm");
      }
    });
    // clock
    var g = S.el("g", { "class": "clock" }, svg);
    S.el("rect", { x: W - 150, y: 46, width: 136, height: 34, rx: 8 }, g);
    S.text("time: " + (now || "-") + (ticks.length ? "  (" + (nowIndex + 1) + "/" + ticks.length + ")" : ""),
      { x: W - 82, y: 68, "text-anchor": "middle" }, g);
    legend(svg, state);
  }

  var Car = {
    setup: function (svg, data) {
      var initial = new Set(data.initial);
      var crossing = A.argsOf(initial, "stopsign").length > 0;
      var layout = { crossing: crossing };
      if (crossing) {
        var chains = chain(A.argsOf(initial, "next"));
        var stop = A.argsOf(initial, "stopsign")[0][0];
        layout.approach = chains.filter(function (c) { return c.indexOf(stop) >= 0; })[0] || [];
        layout.exits = chains.filter(function (c) { return c.indexOf(stop) < 0; })[0] || [];
      } else {
        var road = setupRoad(data, initial);
        layout.lanes = road.lanes;
        layout.segments = road.segments;
      }
      layout.data = data;
      svg.__car = layout;
    },
    draw: function (svg, frame) {
      var layout = svg.__car;
      S.clear(svg);
      if (layout.crossing) drawCrossing(svg, layout, frame);
      else drawRoad(svg, layout, frame, layout.data);
      header(svg, frame);
    }
  };
  R.register("car", Car);
})();
