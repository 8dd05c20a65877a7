// <pc-team-invite team-id="…">: an owner's invite form. With an e-mail address it invites
// whoever holds (or signs up with) it: they see the invitation and accept or decline it, and
// the answer is the same whether or not the address has an account. Without one it makes a
// link anyone can use once, shown with a Copy button. Below, the open invites, each with
// Revoke. Fires a bubbling "pc-team-changed".
import { formatDate, formField, h } from "../ui.js";
import { api } from "../api.js";

export const ROLES = ["owner", "editor", "viewer"];
export const ROLE_TEXT = {
  owner: "manages members and roles, can delete the team",
  editor: "uploads and removes photos, manages libraries",
  viewer: "uses the libraries in collages, sees their collages",
};

class PcTeamInvite extends HTMLElement {
  connectedCallback() {
    if (this.form) return;
    this.email = formField("E-mail address", h("input", { id: "invite-email", name: "email", type: "email",
      inputmode: "email", autocomplete: "off", placeholder: "name@example.com" }),
    "They join once they accept. Leave it empty to make a link anyone can use once.");
    this.roleSelect = h("select", { id: "invite-role", name: "role" },
      ...ROLES.map((r) => h("option", { value: r, selected: r === "editor" }, `${r}: ${ROLE_TEXT[r]}`)));
    this.result = h("div", { class: "invite-result", "aria-live": "polite" });
    const link = h("button", { type: "button", class: "ghost", onclick: () => this.invite(false) }, "Create invite link");
    this.form = h("form", { class: "panel invite-form", "aria-labelledby": "invite-heading", novalidate: true },
      h("h2", { id: "invite-heading" }, "Invite"), this.email.el,
      h("div", { class: "form-field" }, h("label", { for: "invite-role" }, "Role"), this.roleSelect),
      h("div", { class: "card-actions" }, h("button", { type: "submit", class: "primary" }, "Send invitation"), link),
      this.result);
    this.openList = h("ul", { class: "share-list open-invites", "aria-label": "Open invitations" });
    this.openBox = h("div", { hidden: true }, h("h3", null, "Open invitations"), this.openList);
    this.form.append(this.openBox);
    this.form.addEventListener("submit", (event) => { event.preventDefault(); this.invite(true); });
    this.replaceChildren(this.form);
    this.refresh();
  }

  /** Fetch the open invites again. */
  async refresh() {
    try {
      const { items } = await api(`/teams/${this.teamId}/invites`);
      this.openList.replaceChildren(...items.map((invite) => this.openInvite(invite)));
      this.openBox.hidden = !items.length;
    } catch (error) {
      this.result.replaceChildren(h("p", { class: "form-error", role: "alert" }, error.message));
    }
  }

  openInvite(invite) {
    const what = invite.email || "a link";
    return h("li", { dataset: { inviteId: invite.id } },
      h("span", null, what, h("span", { class: "muted small" }, ` · ${invite.role} · until ${formatDate(invite.expires_at)}`)),
      h("button", { type: "button", class: "ghost danger", "aria-label": `Revoke the invitation of ${what}`,
        onclick: () => this.revoke(invite, what) }, "Revoke"));
  }

  async revoke(invite, what) {
    try {
      await api(`/teams/${this.teamId}/invites/${invite.id}`, { method: "DELETE" });
      this.result.replaceChildren(h("p", null, `Revoked the invitation of ${what}.`));
      this.dispatchEvent(new CustomEvent("pc-team-changed", { bubbles: true }));
    } catch (error) {
      this.result.replaceChildren(h("p", { class: "form-error", role: "alert" }, error.message));
    }
    await this.refresh();
  }

  get teamId() { return this.getAttribute("team-id"); }

  async invite(byEmail) {
    const email = this.email;
    email.fail(null);
    const address = email.input.value.trim();
    if (byEmail && !address) {
      email.fail("enter their e-mail address, or create an invite link");
      email.input.focus();
      return;
    }
    try {
      const answer = await api(`/teams/${this.teamId}/invites`, { method: "POST",
        json: { email: byEmail ? address : null, role: this.roleSelect.value } });
      if (byEmail) this.sent(answer.invite);
      else this.linkMade(answer.invite);
      this.refresh();
      this.dispatchEvent(new CustomEvent("pc-team-changed", { bubbles: true }));
    } catch (error) {
      if (byEmail && error.details && error.details.field === "email") {
        email.fail(error.message);
        email.input.focus();
      } else {
        this.result.replaceChildren(h("p", { class: "form-error", role: "alert" }, error.message));
      }
    }
  }

  sent(invite) {
    this.email.input.value = "";
    this.result.replaceChildren(h("p", null, `Invitation sent to ${invite.email} as ${invite.role}. `,
      h("span", { class: "muted small" }, "They see it under Teams once signed in (or after signing up with this",
        ` address) and join if they accept, until ${formatDate(invite.expires_at)}.`)));
  }

  linkMade(invite) {
    const url = new URL(invite.url, location.origin).href;
    this.result.replaceChildren(
      h("pc-copy", { value: url, label: "Invite link" }),
      h("p", { class: "muted small" }, `Anyone with this link can join once as ${invite.role}`,
        invite.expires_at ? `, until ${formatDate(invite.expires_at)}` : "", "."));
    this.result.querySelector(".copy-button").focus();
  }
}

customElements.define("pc-team-invite", PcTeamInvite);
