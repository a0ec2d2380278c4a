document.documentElement.classList.add("js"); /* before first paint: the page styles its script-only parts */
