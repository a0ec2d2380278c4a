/* Delivery study renderer (studies/delivery/robot.pddl).
 *
 * The office as rooms side by side (the `location` objects; `path` facts as doors), the places of
 * each room (`placeat`) as counters and desks with their stacks of items (`onplace` for the bottom
 * item, `on` for the ones above), and the Fetch robot (`robotat`) in its room with its tray (the
 * place marked `tray`, which is at every location) and the item it holds in its gripper
 * (`holding`). Parcels are boxes, devices tablets, cups mugs; an item the current action moved is
 * outlined.
 */
(function () {
  "use strict";
  var R = window.ExplicableRenderers;
  var S = R.svg;
  var A = R.atoms;
  var W = 800, H = 420, TOP = 48, FLOOR = 372;

  function itemKind(data, item) {
    var t = (data.objects || {})[item] || "";
    if (t === "parcel" || t === "device" || t === "cup") return t;
    return "parcel";
  }

  function stacks(state) {
    /* place -> items bottom to top */
    var above = {};
    A.argsOf(state, "on").forEach(function (a) { above[a[1]] = a[0]; });
    var out = {};
    A.argsOf(state, "onplace").forEach(function (a) {
      var list = [a[0]], seen = {}; seen[a[0]] = true;
      while (above[list[list.length - 1]] && !seen[above[list[list.length - 1]]]) {
        list.push(above[list[list.length - 1]]); seen[list[list.length - 1]] = true;
      }
      out[a[1]] = list;
    });
    return out;
  }

  function drawItem(parent, data, item, x, y, moved) {
    /* An item standing on y (its bottom), centred on x; returns its height. */
    var kind = itemKind(data, item);
    var g = S.el("g", { "class": "item " + kind + (moved ? " moved" : "") }, parent);
    var h;
    if (kind === "cup") {
      h = 34;
      S.el("path", { d: "M" + (x - 15) + "," + (y - h) + " h30 l-4," + h + " h-22 z", "class": "item-body" }, g);
      S.el("path", { d: "M" + (x + 13) + "," + (y - h + 8) + " q12,0 12,9 q0,9 -13,9", "class": "cup-handle" }, g);
      S.el("path", { d: "M" + (x - 5) + "," + (y - h - 5) + " q4,-6 0,-12 M" + (x + 4) + "," + (y - h - 5) + " q4,-6 0,-12", "class": "steam" }, g);
    } else if (kind === "device") {
      h = 18;
      S.el("rect", { x: x - 34, y: y - h, width: 68, height: h, rx: 4, "class": "item-body" }, g);
      S.el("rect", { x: x - 29, y: y - h + 3.5, width: 58, height: h - 7, rx: 2, "class": "screen" }, g);
    } else {
      h = 36;
      S.el("rect", { x: x - 26, y: y - h, width: 52, height: h, rx: 3, "class": "item-body" }, g);
      S.el("path", { d: "M" + x + "," + (y - h) + " v" + h + " M" + (x - 26) + "," + (y - h + 10) + " h52", "class": "tape" }, g);
    }
    var label = S.el("g", { "class": "item-label" }, g);
    S.text(item, { x: x, y: y - h / 2 + 4, "text-anchor": "middle", "class": "item-name" }, label);
    return h + 3;
  }

  function drawStack(parent, data, items, x, y, movedSet) {
    var top = y;
    items.forEach(function (item) { top -= drawItem(parent, data, item, x, top, movedSet[item]); });
    return top;
  }

  function robot(parent, x, holding, trayItems, data, movedSet, moved) {
    var g = S.el("g", { "class": "robot" + (moved ? " moved" : ""),
      transform: "translate(" + x + "," + FLOOR + ") scale(1.25) translate(" + (-x) + "," + (-FLOOR) + ")" }, parent);
    S.el("rect", { x: x - 34, y: FLOOR - 26, width: 68, height: 22, rx: 10, "class": "robot-base" }, g);
    S.el("circle", { cx: x - 20, cy: FLOOR - 3, r: 5, "class": "wheel" }, g);
    S.el("circle", { cx: x + 20, cy: FLOOR - 3, r: 5, "class": "wheel" }, g);
    S.el("rect", { x: x - 9, y: FLOOR - 120, width: 18, height: 96, rx: 5, "class": "robot-torso" }, g);
    S.el("rect", { x: x - 16, y: FLOOR - 146, width: 32, height: 24, rx: 8, "class": "robot-head" }, g);
    S.el("circle", { cx: x - 6, cy: FLOOR - 134, r: 3, "class": "robot-eye" }, g);
    S.el("circle", { cx: x + 6, cy: FLOOR - 134, r: 3, "class": "robot-eye" }, g);
    // the tray on the base, in front of the torso
    S.el("rect", { x: x + 10, y: FLOOR - 58, width: 46, height: 5, rx: 2, "class": "tray" }, g);
    S.el("line", { x1: x + 9, y1: FLOOR - 56, x2: x + 9, y2: FLOOR - 26, "class": "tray-post" }, g);
    S.text("tray", { x: x + 33, y: FLOOR - 44, "text-anchor": "middle", "class": "place-name" }, g);
    drawStack(g, data, trayItems, x + 33, FLOOR - 58, movedSet);
    // the arm: raised with an item, folded when empty
    if (holding) {
      S.el("path", { d: "M" + (x - 6) + "," + (FLOOR - 104) + " L" + (x - 40) + "," + (FLOOR - 130) + " L" + (x - 58) + "," + (FLOOR - 168), "class": "robot-arm" }, g);
      drawItem(g, data, holding, x - 58, FLOOR - 170, movedSet[holding]);
    } else {
      S.el("path", { d: "M" + (x - 6) + "," + (FLOOR - 104) + " L" + (x - 30) + "," + (FLOOR - 80) + " L" + (x - 14) + "," + (FLOOR - 62), "class": "robot-arm" }, g);
    }
  }

  var Delivery = {
    setup: function (svg, data) {
      var initial = new Set(data.initial);
      var locations = A.objectsOfType(data, "location");
      var tray = (A.argsOf(initial, "tray")[0] || [null])[0];
      var placesAt = {};
      A.argsOf(initial, "placeat").forEach(function (a) {
        if (a[0] === tray) return;
        (placesAt[a[1]] = placesAt[a[1]] || []).push(a[0]);
      });
      svg.__delivery = { locations: locations, tray: tray, placesAt: placesAt, data: data };
    },
    draw: function (svg, frame) {
      var L = svg.__delivery, state = frame.state, data = L.data;
      S.clear(svg);
      var touched = {};
      frame.added.concat(frame.deleted).forEach(function (atom) {
        A.parse(atom).args.forEach(function (arg) { touched[arg] = true; });
      });
      S.el("rect", { x: 0, y: 34, width: W, height: H - 34, "class": "floor-bg" }, svg);
      var n = Math.max(1, L.locations.length), margin = 14, gap = 12;
      var roomW = (W - 2 * margin - (n - 1) * gap) / n;
      var at = (A.argsOf(state, "robotat")[0] || [null])[0];
      var holding = (A.argsOf(state, "holding")[0] || [null])[0];
      var st = stacks(state);
      L.locations.forEach(function (loc, k) {
        var x0 = margin + k * (roomW + gap);
        S.el("rect", { x: x0, y: TOP, width: roomW, height: FLOOR - TOP + 14, rx: 12, "class": "room" + (loc === at ? " here" : "") }, svg);
        S.text(loc.replace(/-/g, " "), { x: x0 + 14, y: TOP + 24, "class": "room-name" }, svg);
        if (k < n - 1) {
          var connected = A.has(state, "path", loc, L.locations[k + 1]);
          if (connected) S.el("rect", { x: x0 + roomW - 4, y: FLOOR - 96, width: gap + 8, height: 70, "class": "door" }, svg);
        }
        var places = L.placesAt[loc] || [];
        // the robot stands in the right part of its room; the tables share the rest
        var usable = loc === at ? roomW - 110 : roomW;
        var slotW = usable / Math.max(1, places.length);
        places.forEach(function (place, j) {
          var px = x0 + slotW * (j + 0.5) + (loc === at ? 4 : 0);
          var py = FLOOR - 60;
          var tw = Math.min(84, slotW - 10);
          S.el("rect", { x: px - tw / 2, y: py, width: tw, height: 9, rx: 2, "class": "table" }, svg);
          S.el("rect", { x: px - tw / 2 + 5, y: py + 9, width: 5, height: FLOOR - py - 4, "class": "table-leg" }, svg);
          S.el("rect", { x: px + tw / 2 - 10, y: py + 9, width: 5, height: FLOOR - py - 4, "class": "table-leg" }, svg);
          S.text(place.replace(/-/g, " "), { x: px, y: FLOOR + 8, "text-anchor": "middle", "class": "place-name" }, svg);
          drawStack(svg, data, st[place] || [], px, py, touched);
        });
        if (loc === at) robot(svg, x0 + roomW - 62, holding, st[L.tray] || [], data, touched, touched[at]);
      });
      S.el("rect", { x: 0, y: 0, width: W, height: 34, "class": "scene-header" }, svg);
      S.text(frame.action ? "Step " + frame.step + ": " + frame.action : "The starting situation",
        { x: 14, y: 22, "class": "scene-title" }, svg);
    }
  };
  R.register("delivery", Delivery);
})();
