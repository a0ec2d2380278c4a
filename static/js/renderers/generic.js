/* Generic renderer: for any domain, the facts that change during the plan, grouped by
 * predicate, with those the current action added in green and those it deleted struck out in
 * red. Facts that never change (static map data) are left to the "At the start" list. */
(function () {
  "use strict";
  var R = window.ExplicableRenderers;
  var S = R.svg;

  function changingPredicates(data) {
    var preds = {};
    data.steps.forEach(function (step) {
      step.added.concat(step.deleted).forEach(function (atom) { preds[R.atoms.parse(atom).pred] = true; });
    });
    return Object.keys(preds).sort();
  }

  var Generic = {
    setup: function (svg, data) {
      svg.__generic = { preds: changingPredicates(data) };
    },
    draw: function (svg, frame) {
      var preds = svg.__generic.preds;
      S.clear(svg);
      var width = 800;
      S.el("rect", { x: 0, y: 0, width: width, height: 420, rx: 14, "class": "g-bg" }, svg);
      S.text(frame.action ? "Step " + frame.step + ": " + frame.action : "The starting situation",
        { x: 24, y: 38, "class": "g-title" }, svg);
      var added = new Set(frame.added), deleted = new Set(frame.deleted);
      var y = 70, x = 24, rowHeight = 30;
      preds.forEach(function (pred) {
        var items = [];
        frame.state.forEach(function (atom) { if (R.atoms.parse(atom).pred === pred) items.push(atom); });
        deleted.forEach(function (atom) { if (R.atoms.parse(atom).pred === pred) items.push(atom); });
        items.sort(R.atoms.naturalCompare);
        if (y > 400) return;
        S.text(pred, { x: x, y: y + 18, "class": "g-pred" }, svg);
        var cx = x + 150;
        items.forEach(function (atom) {
          var label = R.atoms.parse(atom).args.join(" ") || "true";
          var w = Math.max(44, label.length * 8 + 22);
          if (cx + w > width - 16) { cx = x + 150; y += rowHeight; }
          var cls = added.has(atom) ? "g-chip added" : deleted.has(atom) ? "g-chip deleted" : "g-chip";
          var g = S.el("g", { "class": cls }, svg);
          S.el("rect", { x: cx, y: y, width: w, height: 24, rx: 12 }, g);
          S.text(label, { x: cx + w / 2, y: y + 17, "text-anchor": "middle" }, g);
          cx += w + 8;
        });
        y += rowHeight + 6;
      });
      if (!preds.length) S.text("This plan changes no facts.", { x: 24, y: 90, "class": "g-pred" }, svg);
    }
  };
  R.register("generic", Generic);
})();
