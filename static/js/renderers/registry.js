/* Renderer registry for the plan animation.
 *
 * A renderer draws one frame of a plan into an <svg>. Study settings name it (`renderer =
 * "car"`); anything unknown falls back to "generic". Each renderer is an object
 *   { setup(svg, data), draw(svg, frame) }
 * where `data` is the plan's animation data (initial, goal, objects, steps) and `frame` is
 *   { step, total, state: Set<atom>, previous: Set<atom>|null, action: string|null,
 *     added: atom[], deleted: atom[] }
 * with atoms as "(pred a b)" strings, exactly as the server's planner computed them.
 */
(function () {
  "use strict";
  var SVG_NS = "http://www.w3.org/2000/svg";
  var registry = {};

  function el(tag, attrs, parent) {
    var node = document.createElementNS(SVG_NS, tag);
    if (attrs) {
      for (var key in attrs) {
        if (Object.prototype.hasOwnProperty.call(attrs, key) && attrs[key] !== undefined && attrs[key] !== null) {
          node.setAttribute(key, String(attrs[key]));
        }
      }
    }
    if (parent) parent.appendChild(node);
    return node;
  }

  function text(content, attrs, parent) {
    var node = el("text", attrs, parent);
    node.textContent = content;
    return node;
  }

  function clear(svg) {
    while (svg.firstChild) svg.removeChild(svg.firstChild);
  }

  /* "(pred a b)" -> {pred: "pred", args: ["a", "b"]} */
  function parseAtom(atom) {
    var parts = atom.replace(/^\(|\)$/g, "").trim().split(/\s+/);
    return { pred: parts[0] || "", args: parts.slice(1) };
  }

  /* Every atom of `state` with predicate `pred`, as argument lists. */
  function argsOf(state, pred) {
    var out = [];
    state.forEach(function (atom) {
      var p = parseAtom(atom);
      if (p.pred === pred) out.push(p.args);
    });
    return out;
  }

  function has(state, pred) {
    var args = Array.prototype.slice.call(arguments, 2);
    return state.has("(" + [pred].concat(args).join(" ") + ")");
  }

  /* Objects of the plan whose PDDL type is `type` (or whose name starts with `prefix`). */
  function objectsOfType(data, type, prefix) {
    var names = [];
    var objects = data.objects || {};
    for (var name in objects) {
      if (Object.prototype.hasOwnProperty.call(objects, name)) {
        if (objects[name] === type || (prefix && name.indexOf(prefix) === 0)) names.push(name);
      }
    }
    return names.sort(naturalCompare);
  }

  function naturalCompare(a, b) {
    return a.localeCompare(b, undefined, { numeric: true, sensitivity: "base" });
  }

  window.ExplicableRenderers = {
    register: function (name, renderer) { registry[name] = renderer; },
    get: function (name) { return registry[name] || registry.generic; },
    names: function () { return Object.keys(registry); },
    svg: { el: el, text: text, clear: clear },
    atoms: { parse: parseAtom, argsOf: argsOf, has: has, objectsOfType: objectsOfType, naturalCompare: naturalCompare }
  };
})();
