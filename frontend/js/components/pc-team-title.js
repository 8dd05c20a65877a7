// <pc-team-title>: a team's heading, with its name and my role, and its actions: "Open its
// libraries" (makes the team the workspace), and for owners Rename (the heading turns into a
// form in place) and Delete team. Set `owner` (whether I manage it) and `team` (as GET
// /teams/{id} answers). Fires a bubbling "pc-team-changed" (detail.all: redraw the page)
// once the team is renamed.
import { api } from "../api.js";
import { loadSession, setWorkspace } from "../session.js";
import { h, roleBadge, toast } from "../ui.js";

class PcTeamTitle extends HTMLElement {
  connectedCallback() {
    if (!this.firstChild) this.showTitle();
  }

  showTitle() {
    const team = this.team;
    const actions = h("div", { class: "card-actions" },
      h("a", { class: "button ghost", href: "#/libraries", onclick: () => setWorkspace(team.id) }, "Open its libraries"));
    if (this.owner) {
      actions.append(
        h("button", { type: "button", class: "ghost", onclick: () => this.showRename() }, "Rename"),
        h("button", { type: "button", class: "ghost danger", onclick: () => this.deleteTeam() }, "Delete team"));
    }
    this.replaceChildren(h("div", { class: "title-row" },
      h("h1", null, team.name, " ", team.role ? roleBadge(team.role) : ""), actions));
  }

  showRename() {
    const input = h("input", { id: "team-name", value: this.team.name, maxlength: "200", required: true });
    const form = h("form", { class: "inline-form", "aria-label": "Rename the team" },
      h("label", { for: "team-name" }, "Team name"), input,
      h("button", { type: "submit", class: "primary" }, "Save"),
      h("button", { type: "button", class: "ghost", onclick: () => this.showTitle() }, "Cancel"));
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      if (input.value.trim()) this.rename(input.value.trim());
      else input.focus();
    });
    this.replaceChildren(h("div", { class: "title-row" }, form));
    input.focus();
    input.select();
  }

  async rename(name) {
    try {
      await api(`/teams/${this.team.id}`, { method: "PATCH", json: { name } });
      await loadSession();
      this.dispatchEvent(new CustomEvent("pc-team-changed", { bubbles: true, detail: { all: true } }));
      toast("Renamed");
    } catch (error) { toast(error.message, "error"); }
  }

  async deleteTeam() {
    const team = this.team;
    if (!confirm(`Delete the team "${team.name}"? Its libraries and their collages are deleted with it.`)) return;
    try {
      await api(`/teams/${team.id}`, { method: "DELETE" });
      await loadSession();
      toast(`Deleted ${team.name}`);
      location.hash = "#/teams";
    } catch (error) { toast(error.message, "error"); }
  }
}

customElements.define("pc-team-title", PcTeamTitle);
