// The header's account controls, following the session:
//   <pc-workspace>  a labelled <select> "Workspace": Personal plus each of my teams; the choice
//                   filters the Libraries page and owns new libraries (kept in localStorage).
//   <pc-account>    signed in: a disclosure button with my name opening a small menu (Tokens,
//                   Log out; Escape or a click elsewhere closes it); signed out: "Log in".
import { h } from "../ui.js";
import { logOut, session, sessionEvents, setWorkspace, workspace } from "../session.js";

class PcWorkspace extends HTMLElement {
  connectedCallback() {
    this.update = this.update.bind(this);
    sessionEvents.addEventListener("change", this.update);
    this.update();
  }

  disconnectedCallback() {
    sessionEvents.removeEventListener("change", this.update);
  }

  update() {
    this.hidden = !session.user;
    if (!session.user) {
      this.replaceChildren();
      this.key = null;
      return;
    }
    // the same teams: keep the element (and the focus, when the change came from it)
    const key = JSON.stringify(session.teams.map((t) => [t.id, t.name]));
    const current = this.querySelector("select");
    if (current && key === this.key) {
      current.value = workspace();
      return;
    }
    this.key = key;
    const select = h("select", { id: "workspace-select", name: "workspace" },
      h("option", { value: "personal" }, "Personal"),
      ...session.teams.map((t) => h("option", { value: t.id }, t.name)));
    select.value = workspace();
    select.addEventListener("change", () => setWorkspace(select.value));
    this.replaceChildren(h("label", { for: "workspace-select", class: "workspace-label" }, "Workspace"), select);
  }
}

class PcAccount extends HTMLElement {
  connectedCallback() {
    this.update = this.update.bind(this);
    this.onDocument = this.onDocument.bind(this);
    this.close = this.close.bind(this);
    sessionEvents.addEventListener("change", this.update);
    window.addEventListener("hashchange", this.close);
    document.addEventListener("click", this.onDocument);
    this.addEventListener("keydown", (event) => {
      if (event.key === "Escape" && this.toggle && !this.menu.hidden) {
        this.close();
        this.toggle.focus();
      }
    });
    this.addEventListener("focusout", (event) => {
      if (this.toggle && event.relatedTarget && !this.contains(event.relatedTarget)) this.close();
    });
    this.update();
  }

  disconnectedCallback() {
    sessionEvents.removeEventListener("change", this.update);
    window.removeEventListener("hashchange", this.close);
    document.removeEventListener("click", this.onDocument);
  }

  update() {
    if (!session.user) {
      const here = location.hash || "#/";
      if (/^#\/login\b/.test(here)) { // the login page itself needs no link to it
        this.replaceChildren();
      } else {
        const next = /^#\/signup\b/.test(here) ? "" : `?next=${encodeURIComponent(here)}`;
        this.replaceChildren(h("a", { href: `#/login${next}`, class: "button ghost login-link" }, "Log in"));
      }
      this.toggle = null;
      return;
    }
    const name = session.user.name || session.user.email;
    this.toggle = h("button", { type: "button", class: "ghost account-button", "aria-expanded": "false",
      "aria-controls": "account-menu", "aria-haspopup": "true" },
    h("span", { class: "avatar", "aria-hidden": "true" }, name.trim().charAt(0).toUpperCase()),
    h("span", { class: "account-name" }, name), h("span", { "aria-hidden": "true" }, "▾"));
    this.toggle.setAttribute("aria-label", `Account: ${name}`);
    this.menu = h("ul", { id: "account-menu", class: "account-menu", hidden: true },
      h("li", { class: "account-who" }, h("strong", null, name), h("span", { class: "muted small" }, session.user.email),
        session.user.is_admin ? h("span", { class: "badge" }, "admin") : ""),
      h("li", null, h("a", { href: "#/tokens" }, "API tokens")),
      h("li", null, h("a", { href: "#/teams" }, "Teams")),
      h("li", null, h("button", { type: "button", class: "ghost", onclick: () => this.logOut() }, "Log out")));
    this.toggle.addEventListener("click", () => (this.menu.hidden ? this.open() : this.close()));
    this.replaceChildren(this.toggle, this.menu);
  }

  open() {
    this.menu.hidden = false;
    this.toggle.setAttribute("aria-expanded", "true");
    this.menu.querySelector("a, button").focus();
  }

  close() {
    if (!session.user) {
      this.update(); // the "Log in" link comes back here
      return;
    }
    if (!this.toggle) return;
    this.menu.hidden = true;
    this.toggle.setAttribute("aria-expanded", "false");
  }

  onDocument(event) {
    if (this.toggle && !this.contains(event.target)) this.close();
  }

  async logOut() {
    try {
      await logOut();
    } finally {
      location.hash = "#/login";
    }
  }
}

customElements.define("pc-workspace", PcWorkspace);
customElements.define("pc-account", PcAccount);
