/* The "no places" page checks again every 30 seconds, without reloading itself (a timed reload
   is a WCAG failure: it can take the page away from someone still reading it). Asking for the
   page again is the check: when a place came free the server claims it and redirects to the
   plan, and only then does the browser go there. */
(function () {
  "use strict";
  var EVERY_MS = 30000;
  function check() {
    fetch(window.location.href, { credentials: "same-origin", redirect: "follow", cache: "no-store" })
      .then(function (response) {
        if (response.ok && response.redirected && response.url !== window.location.href) {
          window.location.assign(response.url);
        } else {
          window.setTimeout(check, EVERY_MS);
        }
      })
      .catch(function () { window.setTimeout(check, EVERY_MS); });
  }
  window.setTimeout(check, EVERY_MS);
})();
