// <pc-team-libraries team-id="…" owner>: a team's libraries: those it owns, then those
// shared with it and the offers waiting for the owners' answer (<pc-team-shares>). `loaded`
// (set once connected) resolves to every library I see, their names by id (for the audit
// log), once the team's own are listed.
import { api } from "../api.js";
import { h } from "../ui.js";
import "./pc-team-shares.js";

class PcTeamLibraries extends HTMLElement {
  connectedCallback() {
    if (this.list) return;
    this.list = h("ul", { class: "card-list", "aria-label": "Libraries of the team" });
    this.replaceChildren(h("section", { "aria-labelledby": "team-libraries-heading" },
      h("h2", { id: "team-libraries-heading" }, "Libraries"), this.list,
      h("pc-team-shares", { "team-id": this.teamId, owner: this.hasAttribute("owner") })));
    this.loaded = this.refresh();
  }

  get teamId() { return this.getAttribute("team-id"); }

  /** List the team's own libraries; resolves to every visible library's name by id. */
  async refresh() {
    const page = await api("/libraries?limit=200");
    const own = page.items.filter((lib) => lib.owner && lib.owner.type === "team" && lib.owner.id === this.teamId);
    this.list.replaceChildren(...(own.length ? own.map((lib) => h("li", { class: "card" },
      h("div", { class: "card-main" }, h("a", { href: `#/libraries/${lib.id}`, class: "card-title" }, lib.name),
        h("p", { class: "muted small" }, "owned by the team"))))
      : [h("li", { class: "empty" }, "No libraries yet. Choose this team as your workspace and create one.")]));
    return new Map(page.items.map((lib) => [lib.id, lib.name]));
  }
}

customElements.define("pc-team-libraries", PcTeamLibraries);
