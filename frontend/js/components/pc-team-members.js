// <pc-team-members>: a team's members. Set `team` (as GET /teams/{id} answers) and `owner`
// (whether I manage it): owners change roles, remove people and hand the team over; everyone
// may leave. Fires a bubbling "pc-team-changed" (detail.all: my own role changed, redraw the
// page) after a change.
import { api } from "../api.js";
import { loadSession, session } from "../session.js";
import { h, roleBadge, toast } from "../ui.js";
import { ROLES } from "./pc-team-invite.js";

const person = (user) => (user ? user.name || user.email : "someone");

class PcTeamMembers extends HTMLElement {
  connectedCallback() {
    if (this.list) return;
    this.list = h("ul", { class: "card-list member-list", "aria-label": "Members" });
    this.heading = h("h2", { id: "members-heading", tabindex: "-1" }, "Members");
    this.transferBox = h("div");
    this.live = h("p", { class: "visually-hidden", role: "status" });
    this.replaceChildren(h("section", { "aria-labelledby": "members-heading" }, this.heading, this.live,
      this.list, this.transferBox));
    this.draw();
  }

  /** @param {object} team the team as GET /teams/{id} answers */
  set team(team) {
    this.data = team;
    if (this.list) this.draw();
  }

  get team() { return this.data; }

  get me() { return session.user; }

  draw() {
    this.list.replaceChildren(...this.team.members.map((m) => this.member(m)));
    this.drawTransfer();
  }

  changed(all = false) {
    this.dispatchEvent(new CustomEvent("pc-team-changed", { bubbles: true, detail: { all } }));
  }

  member({ user, role }) {
    const self = this.me && user.id === this.me.id;
    const name = person(user);
    const who = h("div", { class: "card-main" },
      h("span", { class: "card-title" }, name, self ? h("span", { class: "muted" }, " (you)") : ""),
      h("p", { class: "muted small" }, user.email));
    const actions = h("div", { class: "card-actions" });
    if (this.owner) {
      const select = h("select", { "aria-label": `Role of ${name}`, class: "role-select" },
        ...ROLES.map((r) => h("option", { value: r, selected: r === role }, r)));
      select.addEventListener("change", () => this.setRole(user, select, role, self));
      actions.append(select);
      if (!self) {
        actions.append(h("button", { type: "button", class: "ghost danger", "aria-label": `Remove ${name}`,
          onclick: () => this.remove(user) }, "Remove"));
      }
    } else {
      actions.append(roleBadge(role));
    }
    if (self) actions.append(h("button", { type: "button", class: "ghost danger", onclick: () => this.leave() }, "Leave team"));
    return h("li", { class: "card", dataset: { userId: user.id, role } }, who, actions);
  }

  async setRole(user, select, was, self) {
    try {
      await api(`/teams/${this.team.id}/members/${user.id}`, { method: "PATCH", json: { role: select.value } });
      this.live.textContent = `${person(user)} is now ${select.value}`;
      toast(this.live.textContent);
      this.changed(self);
    } catch (error) {
      select.value = was;
      toast(error.message, "error");
    }
  }

  async remove(user) {
    if (!confirm(`Remove ${person(user)} from ${this.team.name}?`)) return;
    try {
      await api(`/teams/${this.team.id}/members/${user.id}`, { method: "DELETE" });
      toast(`Removed ${person(user)}`);
      this.changed();
      this.heading.focus();
    } catch (error) { toast(error.message, "error"); }
  }

  async leave() {
    if (!confirm(`Leave ${this.team.name}? You will no longer see its libraries.`)) return;
    try {
      await api(`/teams/${this.team.id}/members/${this.me.id}`, { method: "DELETE" });
      await loadSession();
      toast(`You left ${this.team.name}`);
      location.hash = "#/teams";
    } catch (error) { toast(error.message, "error"); }
  }

  drawTransfer() {
    const others = this.team.members.filter((m) => !this.me || m.user.id !== this.me.id);
    if (!this.owner || !others.length) {
      this.transferBox.replaceChildren();
      return;
    }
    const select = h("select", { id: "transfer-to", name: "user_id" },
      ...others.map((m) => h("option", { value: m.user.id }, `${person(m.user)} (${m.role})`)));
    const form = h("form", { class: "inline-form", "aria-label": "Transfer ownership" },
      h("label", { for: "transfer-to" }, "New owner"), select,
      h("button", { type: "submit", class: "ghost" }, "Transfer ownership"));
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.transfer(others.find((m) => m.user.id === select.value));
    });
    this.transferBox.replaceChildren(h("h3", null, "Hand the team over"),
      h("p", { class: "muted small" }, "The new owner manages the team; you stay as an editor."), form);
  }

  async transfer(chosen) {
    if (!confirm(`Make ${person(chosen.user)} the owner of ${this.team.name}? You become an editor.`)) return;
    try {
      await api(`/teams/${this.team.id}/transfer`, { method: "POST", json: { user_id: chosen.user.id } });
      await loadSession();
      toast(`${person(chosen.user)} now owns ${this.team.name}`);
      this.changed(true);
    } catch (error) { toast(error.message, "error"); }
  }
}

customElements.define("pc-team-members", PcTeamMembers);
