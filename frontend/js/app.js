// The single-page shell: a hash router (#/libraries, #/libraries/ID, #/new, #/collages/ID, #/history).
import { h, mount } from "./ui.js";
import * as libraries from "./views/libraries.js";
import * as library from "./views/library.js";
import * as newCollage from "./views/new-collage.js";
import * as collage from "./views/collage.js";
import * as history from "./views/history.js";
import "./components/pc-compare.js";
import "./components/pc-zoom.js";

const routes = [
  [/^#\/libraries\/([\w-]+)$/, library, "libraries"],
  [/^#\/libraries$/, libraries, "libraries"],
  [/^#\/new$/, newCollage, "new"],
  [/^#\/collages\/([\w-]+)$/, collage, "history"],
  [/^#\/history$/, history, "history"],
  [/^#?\/?$/, newCollage, "new"],
];

let cleanup = null;

async function route() {
  const view = document.getElementById("view");
  const [path, queryString] = (location.hash || "#/").split("?");
  const query = new URLSearchParams(queryString || "");
  if (cleanup) {
    try { cleanup(); } catch { /* a view's cleanup must not block navigation */ }
    cleanup = null;
  }
  for (const [pattern, module, nav] of routes) {
    const match = path.match(pattern);
    if (!match) continue;
    for (const link of document.querySelectorAll("[data-nav]")) {
      if (link.dataset.nav === nav) link.setAttribute("aria-current", "page");
      else link.removeAttribute("aria-current");
    }
    try {
      cleanup = (await module.render(view, match.slice(1), query)) || null;
    } catch (error) {
      mount(view, "Error", h("h1", null, "Something went wrong"),
        h("p", { class: "error-text" }, error.message || String(error)),
        h("p", null, h("a", { href: "#/" }, "Back to the start")));
    }
    return;
  }
  mount(view, "Not found", h("h1", null, "Page not found"), h("p", null, h("a", { href: "#/" }, "Start a new collage")));
}

window.addEventListener("hashchange", route);
window.addEventListener("DOMContentLoaded", route);
