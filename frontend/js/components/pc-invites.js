// <pc-invites>: the invitations addressed to my e-mail address, each with Accept (I join the
// team and go to its page) and Decline. Hidden while there are none.
import { api } from "../api.js";
import { loadSession } from "../session.js";
import { formatDate, h, roleBadge, toast } from "../ui.js";

const person = (user) => (user ? user.name || user.email : "someone");

class PcInvites extends HTMLElement {
  connectedCallback() {
    if (this.list) return;
    this.hidden = true;
    this.list = h("ul", { class: "card-list invite-list", "aria-label": "Invitations for you" });
    this.replaceChildren(h("section", { class: "panel", "aria-labelledby": "my-invites-heading" },
      h("h2", { id: "my-invites-heading" }, "Invitations for you"),
      h("p", { class: "muted small" }, "You join a team only if you accept."), this.list));
    this.refresh();
  }

  async refresh() {
    try {
      const { items } = await api("/invites");
      this.list.replaceChildren(...items.map((invite) => this.card(invite)));
      this.hidden = !items.length;
    } catch (error) { toast(error.message, "error"); }
  }

  card(invite) {
    const team = invite.team.name;
    return h("li", { class: "card", dataset: { inviteId: invite.id } },
      h("div", { class: "card-main" }, h("span", { class: "card-title" }, team),
        h("p", { class: "muted small" }, `${person(invite.invited_by)} invites you as `, roleBadge(invite.role),
          ` · until ${formatDate(invite.expires_at)}`)),
      h("div", { class: "card-actions" },
        h("button", { type: "button", class: "primary", "aria-label": `Accept the invitation to ${team}`,
          onclick: () => this.accept(invite) }, "Accept"),
        h("button", { type: "button", class: "ghost danger", "aria-label": `Decline the invitation to ${team}`,
          onclick: () => this.decline(invite) }, "Decline")));
  }

  async accept(invite) {
    try {
      const answer = await api(`/invites/${invite.id}/accept`, { method: "POST" });
      await loadSession();
      toast(`You joined ${answer.team.name} as ${answer.team.role}`);
      location.hash = `#/teams/${answer.team.id}`;
    } catch (error) {
      toast(error.message, "error");
      await this.refresh();
    }
  }

  async decline(invite) {
    try {
      await api(`/invites/${invite.id}/decline`, { method: "POST" });
      toast(`Declined the invitation to ${invite.team.name}`);
    } catch (error) { toast(error.message, "error"); }
    await this.refresh();
  }
}

customElements.define("pc-invites", PcInvites);
