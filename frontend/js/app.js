// The single-page shell: a hash router (#/libraries, #/libraries/ID, #/new, #/collages/ID,
// #/history, #/teams, #/teams/ID, #/tokens; public: #/login, #/signup, #/invite/TOKEN).
// The session is read from /auth/me before the first page; a page that needs it sends a
// signed-out visitor to #/login (or, on a fresh install, to #/signup for the administrator).
import { h, mount } from "./ui.js";
import { authStatus, loadSession, session, sessionEvents } from "./session.js";
import * as libraries from "./views/libraries.js";
import * as library from "./views/library.js";
import * as newCollage from "./views/new-collage.js";
import * as collage from "./views/collage.js";
import * as history from "./views/history.js";
import * as login from "./views/login.js";
import * as signup from "./views/signup.js";
import * as invite from "./views/invite.js";
import * as teams from "./views/teams.js";
import * as team from "./views/team.js";
import * as tokens from "./views/tokens.js";
import "./components/pc-account.js";
import "./components/pc-compare.js";
import "./components/pc-copy.js";
import "./components/pc-deep-zoom.js";
import "./components/pc-prints.js";

const PUBLIC = true;
const routes = [
  [/^#\/libraries\/([\w-]+)$/, library, "libraries"],
  [/^#\/libraries$/, libraries, "libraries"],
  [/^#\/new$/, newCollage, "new"],
  [/^#\/collages\/([\w-]+)$/, collage, "history"],
  [/^#\/history$/, history, "history"],
  [/^#\/teams\/([\w-]+)$/, team, "teams"],
  [/^#\/teams$/, teams, "teams"],
  [/^#\/tokens$/, tokens, null],
  [/^#\/login$/, login, null, PUBLIC],
  [/^#\/signup$/, signup, null, PUBLIC],
  [/^#\/invite\/([\w-]+)$/, invite, null, PUBLIC],
  [/^#?\/?$/, newCollage, "new"],
];

let cleanup = null;
let started = null;

async function route() {
  await started;
  const view = document.getElementById("view");
  const hash = location.hash || "#/";
  const [path, queryString] = hash.split("?");
  const query = new URLSearchParams(queryString || "");
  if (cleanup) {
    try { cleanup(); } catch { /* a view's cleanup must not block navigation */ }
    cleanup = null;
  }
  for (const [pattern, module, nav, isPublic] of routes) {
    const match = path.match(pattern);
    if (!match) continue;
    if (!isPublic && !session.user) {
      const status = await authStatus().catch(() => ({ has_users: true }));
      location.hash = status.has_users ? `#/login?next=${encodeURIComponent(hash)}` : "#/signup";
      return;
    }
    for (const link of document.querySelectorAll("[data-nav]")) {
      if (link.dataset.nav === nav) link.setAttribute("aria-current", "page");
      else link.removeAttribute("aria-current");
    }
    try {
      cleanup = (await module.render(view, match.slice(1), query)) || null;
    } catch (error) {
      if (error.status === 401) return; // api.js has gone to the login page
      mount(view, "Error", h("h1", null, error.status === 404 ? "Not found" : "Something went wrong"),
        h("p", { class: "error-text" }, error.message || String(error)),
        h("p", null, h("a", { href: "#/" }, "Back to the start")));
    }
    return;
  }
  mount(view, "Not found", h("h1", null, "Page not found"), h("p", null, h("a", { href: "#/" }, "Start a new collage")));
}

function signedInClass() {
  document.body.classList.toggle("signed-in", Boolean(session.user));
}

sessionEvents.addEventListener("change", signedInClass);
window.addEventListener("hashchange", route);
window.addEventListener("DOMContentLoaded", () => {
  started = loadSession().catch((error) => {
    mount(document.getElementById("view"), "Error", h("h1", null, "The service does not answer"),
      h("p", { class: "error-text" }, error.message || String(error)));
    throw error;
  });
  started.then(route, () => {});
});
