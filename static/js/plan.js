/* The plan page: animation player, "step shown" reporting, label autosave with retry, keys.
 *
 * The page works without this file (plain form posts); this file adds:
 * - the SVG animation with play / pause / previous / next / slider and keyboard shortcuts;
 * - reporting each step the first time it is displayed (POST .../shown), in order, retried until
 *   the server has it; a step's label buttons are enabled only once the server confirmed it;
 * - htmx posts each ticked label (see plan.html); here we show "saving" / "saved" and retry a
 *   label whose post failed for lack of a connection or a server error;
 * - the submit button is enabled only when every action is labelled.
 */
(function () {
  "use strict";
  var dataNode = document.getElementById("player-data");
  if (!dataNode) return;
  var data = JSON.parse(dataNode.textContent);
  var total = data.steps.length;
  var form = document.getElementById("plan-form");
  var csrf = form.querySelector("input[name=csrf]").value;
  var svg = document.getElementById("stage-svg");
  var caption = document.getElementById("caption");
  var slider = document.getElementById("slider");
  var counter = document.getElementById("step-counter");
  var playButton = document.getElementById("btn-play");
  var connection = document.getElementById("connection");
  var submitButton = document.getElementById("submit-plan");
  var labelledCount = document.getElementById("labelled-count");
  var PLAY_INTERVAL_MS = 1600;

  /* States after each step, from the server's precomputed deltas. */
  var states = [new Set(data.initial)];
  data.steps.forEach(function (step) {
    var next = new Set(states[states.length - 1]);
    step.deleted.forEach(function (atom) { next.delete(atom); });
    step.added.forEach(function (atom) { next.add(atom); });
    states.push(next);
  });

  var renderer = window.ExplicableRenderers.get(data.renderer);
  renderer.setup(svg, data);

  var confirmed = new Set(data.shown);  // steps the server knows were shown
  var position = 0;
  var timer = null;

  function row(step) { return document.getElementById("step-" + step); }

  function reveal(step) {
    var li = row(step);
    if (!li) return;
    li.classList.add("shown");
    var action = document.getElementById("action-" + step);
    if (action && action.querySelector(".unseen")) action.textContent = action.getAttribute("data-action");
  }

  function enable(step) {
    var li = row(step);
    if (!li) return;
    li.querySelector("fieldset").disabled = false;
    li.classList.add("labellable");
  }

  function draw() {
    var frame = position === 0 ? null : data.steps[position - 1];
    try {
      renderer.draw(svg, {
        step: position, total: total, state: states[position],
        previous: position === 0 ? null : states[position - 1],
        action: frame ? frame.action : null,
        added: frame ? frame.added : [], deleted: frame ? frame.deleted : []
      });
    } catch (error) {
      // A renderer fault must not stop labelling: fall back to the generic drawing, but never
      // silently. The console error names the fault; the marker (data-renderer-fallback on the
      // stage, and a note under it) lets the browser tests fail when a study's drawing breaks.
      if (renderer !== window.ExplicableRenderers.get("generic")) {
        reportFallback(data.renderer, position, error);
        renderer = window.ExplicableRenderers.get("generic");
        renderer.setup(svg, data);
        draw();
        return;
      }
      throw error;
    }
    slider.value = String(position);
    slider.setAttribute("aria-valuetext", position === 0 ? "start" : "step " + position + " of " + total);
    counter.textContent = position + " / " + total;
    var words = position === 0 ? "The starting situation" :
      "Step " + position + " of " + total + ": " + row(position).querySelector(".action").getAttribute("data-action");
    caption.textContent = words;
    document.querySelectorAll(".step.current").forEach(function (li) { li.classList.remove("current"); });
    if (position > 0) {
      var li = row(position);
      li.classList.add("current");
      reveal(position);
      li.scrollIntoView({ block: "nearest" });
      reportShown(position);
    }
  }

  function reportFallback(name, step, error) {
    console.error("renderer '" + name + "' failed at step " + step + "; showing the generic drawing instead:", error);
    svg.setAttribute("data-renderer-fallback", name);
    if (!document.getElementById("renderer-fallback")) {
      var note = document.createElement("p");
      note.id = "renderer-fallback";
      note.className = "renderer-fallback";
      note.setAttribute("role", "status");
      note.textContent = "The study's own drawing could not be shown, so a simpler one is used. " +
        "The list of actions below is complete.";
      svg.parentNode.insertBefore(note, svg.nextSibling);
    }
  }

  function go(target) {
    position = Math.max(0, Math.min(total, target));
    draw();
  }

  function pause() {
    if (timer !== null) { clearInterval(timer); timer = null; }
    playButton.innerHTML = "&#9654;&#xFE0E; Play";
    playButton.setAttribute("aria-label", "Play");
  }

  function play() {
    if (position >= total) go(0);
    timer = setInterval(function () {
      if (position >= total) { pause(); return; }
      go(position + 1);
    }, PLAY_INTERVAL_MS);
    playButton.innerHTML = "&#10073;&#10073; Pause";
    playButton.setAttribute("aria-label", "Pause");
    go(position + (position === 0 ? 1 : 0));
  }

  function toggle() { if (timer === null) play(); else pause(); }

  /* --- reporting shown steps: one request at a time, in order, retried with backoff --- */
  var queue = [];
  var sending = false;
  var retryDelay = 500;

  function setConnection(message) {
    if (!message) { connection.hidden = true; connection.textContent = ""; return; }
    connection.hidden = false;
    connection.textContent = message;
  }

  function reportShown(step) {
    if (confirmed.has(step) || queue.indexOf(step) !== -1) return;
    queue.push(step);
    pump();
  }

  function pump() {
    if (sending || !queue.length) return;
    sending = true;
    var step = queue[0];
    var body = new FormData();
    body.append("csrf", csrf);
    body.append("plan", data.plan);
    body.append("step", String(step));
    fetch(data.urls.shown, { method: "POST", body: body, headers: { "Accept": "application/json" }, credentials: "same-origin" })
      .then(function (response) {
        if (response.ok) {
          queue.shift();
          confirmed.add(step);
          enable(step);
          retryDelay = 500;
          setConnection(null);
          return;
        }
        if (response.status >= 500) throw new Error("server " + response.status);
        return response.json().catch(function () { return {}; }).then(function (body) {
          queue.shift();
          setConnection((body && body.detail) || "The server refused this step (" + response.status + "). Reload the page.");
        });
      })
      .catch(function () {
        setConnection("Connection lost: trying again…");
        retryDelay = Math.min(retryDelay * 2, 10000);
        return new Promise(function (resolve) { setTimeout(resolve, retryDelay); });
      })
      .then(function () { sending = false; pump(); });
  }

  /* --- labels: htmx posts them; we track saving state, retries and the submit button --- */
  function updateSubmit() {
    var labelled = 0;
    for (var step = 1; step <= total; step++) {
      if (form.querySelector("input[name=label-" + step + "]:checked")) labelled++;
    }
    labelledCount.textContent = labelled + " of " + total + " labelled";
    var pending = form.querySelectorAll(".status.saving, .status.failed").length;
    submitButton.disabled = labelled !== total || pending > 0;
    submitButton.title = labelled !== total ? "Label every action first" : pending ? "Saving…" : "";
  }

  function statusFor(input) {
    return document.getElementById("status-" + input.name.replace("label-", ""));
  }

  document.body.addEventListener("htmx:beforeRequest", function (event) {
    var input = event.detail.elt;
    if (!input || !input.name || input.name.indexOf("label-") !== 0) return;
    var status = statusFor(input);
    if (status) { status.className = "status saving"; status.textContent = "Saving…"; }
    updateSubmit();
  });

  // An outerHTML swap detaches its target, so afterSwap may not bubble here: recount on both.
  document.body.addEventListener("htmx:afterSwap", function () { updateSubmit(); });
  document.addEventListener("htmx:afterSettle", function () { updateSubmit(); });

  function retryLabel(input) {
    var status = statusFor(input);
    if (status) { status.className = "status failed"; status.textContent = "Not saved yet: retrying…"; }
    setConnection("Connection lost: your labels will be saved when it is back.");
    var delay = Number(input.getAttribute("data-retry") || 500);
    input.setAttribute("data-retry", String(Math.min(delay * 2, 10000)));
    setTimeout(function () {
      // Resend only the value still ticked; a newer tick has its own request.
      if (input.checked) window.htmx.trigger(input, "change");
    }, delay);
    updateSubmit();
  }

  document.body.addEventListener("htmx:sendError", function (event) {
    var input = event.detail.elt;
    if (input && input.name && input.name.indexOf("label-") === 0) retryLabel(input);
  });

  document.body.addEventListener("htmx:responseError", function (event) {
    var input = event.detail.elt;
    if (!input || !input.name || input.name.indexOf("label-") !== 0) return;
    var xhr = event.detail.xhr;
    if (xhr.status >= 500 || xhr.status === 0) { retryLabel(input); return; }
    var status = statusFor(input);
    var message = (xhr.responseText || "").replace(/<[^>]*>/g, " ").replace(/\s+/g, " ").trim();
    if (status) { status.className = "status failed"; status.textContent = message || "Not saved (" + xhr.status + ")"; }
    updateSubmit();
  });

  document.body.addEventListener("htmx:afterRequest", function (event) {
    var input = event.detail.elt;
    if (input && event.detail.successful && input.removeAttribute) {
      input.removeAttribute("data-retry");
      setConnection(null);
    }
    setTimeout(updateSubmit, 0);
  });

  form.addEventListener("change", updateSubmit);
  form.addEventListener("submit", function (event) {
    if (submitButton.disabled && event.submitter === submitButton) event.preventDefault();
  });

  function labelCurrent(value) {
    if (position === 0) return;
    var input = form.querySelector("input[name=label-" + position + "][value='" + value + "']");
    if (!input || input.disabled || input.closest("fieldset").disabled) return;
    if (!input.checked) {
      input.checked = true;
      input.dispatchEvent(new Event("change", { bubbles: true }));
    }
    input.focus();
  }

  /* --- controls and keyboard --- */
  document.getElementById("btn-prev").addEventListener("click", function () { pause(); go(position - 1); });
  document.getElementById("btn-next").addEventListener("click", function () { pause(); go(position + 1); });
  playButton.addEventListener("click", toggle);
  slider.addEventListener("input", function () { pause(); go(Number(slider.value)); });

  document.addEventListener("keydown", function (event) {
    if (event.altKey || event.ctrlKey || event.metaKey) return;
    var target = event.target;
    var typing = target && (target.tagName === "TEXTAREA" || (target.tagName === "INPUT" && target.type === "text"));
    if (typing) return;
    var onSlider = target === slider;
    switch (event.key) {
      case "ArrowRight":
        if (onSlider) return;
        event.preventDefault(); pause(); go(position + 1); break;
      case "ArrowLeft":
        if (onSlider) return;
        event.preventDefault(); pause(); go(position - 1); break;
      case " ":
        if (target && (target.tagName === "BUTTON" || target.tagName === "A")) return;
        event.preventDefault(); toggle(); break;
      case "Home": if (onSlider) return; event.preventDefault(); pause(); go(0); break;
      case "End": if (onSlider) return; event.preventDefault(); pause(); go(total); break;
      case "e": case "E": event.preventDefault(); labelCurrent(1); break;
      case "i": case "I": event.preventDefault(); labelCurrent(0); break;
      default: return;
    }
  });

  /* Clicking a shown step's row jumps the animation to it. */
  document.getElementById("steps").addEventListener("click", function (event) {
    var li = event.target.closest(".step");
    if (!li || event.target.closest("label")) return;
    var step = Number(li.getAttribute("data-step"));
    if (li.classList.contains("shown")) { pause(); go(step); }
  });

  // Steps the server already has (a reload mid-plan) stay revealed and labellable.
  confirmed.forEach(function (step) { reveal(step); enable(step); });
  go(0);
  updateSubmit();
})();
