// <pc-team-shares team-id="…" owner>: the libraries shared with a team. Owners (the `owner`
// attribute) also see the offers waiting for their answer, with Accept and Decline, and may
// remove any library shared with the team; its other members see the libraries shared with
// it. Fires a bubbling "pc-team-changed" event after a change (the audit log has a new line).
import { api } from "../api.js";
import { formatDate, h, toast } from "../ui.js";

const person = (user) => (user ? user.name || user.email : "someone");
const photoCount = (n) => `${n} photo${n === 1 ? "" : "s"}`;

class PcTeamShares extends HTMLElement {
  connectedCallback() {
    if (this.list) return;
    this.offers = h("ul", { class: "card-list offer-list", "aria-label": "Libraries offered to the team" });
    this.offersBox = h("div", { class: "panel offers", hidden: true },
      h("h3", null, "Waiting for your answer"),
      h("p", { class: "muted small" },
        "These libraries were offered to the team. Its members see one only once an owner accepts it."),
      this.offers);
    this.list = h("ul", { class: "card-list shared-into-list", "aria-label": "Libraries shared with the team" });
    this.replaceChildren(this.offersBox, h("h3", null, "Shared with the team"), this.list);
    this.refresh();
  }

  get teamId() { return this.getAttribute("team-id"); }

  get isOwner() { return this.hasAttribute("owner"); }

  /** Fetch the shares again and redraw both lists. */
  async refresh() {
    let items;
    try {
      ({ items } = await api(`/teams/${this.teamId}/shares`));
    } catch (error) {
      this.list.replaceChildren(h("li", { class: "form-error" }, error.message));
      return;
    }
    const pending = items.filter((s) => s.state === "pending");
    const active = items.filter((s) => s.state === "active");
    this.offersBox.hidden = !pending.length;
    this.offers.replaceChildren(...pending.map((s) => this.offer(s)));
    this.list.replaceChildren(...(active.length ? active.map((s) => this.shared(s))
      : [h("li", { class: "empty" }, "No library of anyone else is shared with the team.")]));
  }

  offer(share) {
    const name = share.library.name;
    return h("li", { class: "card", dataset: { libraryId: share.library.id } },
      h("div", { class: "card-main" }, h("span", { class: "card-title" }, name),
        h("p", { class: "muted small" }, `offered by ${person(share.offered_by)} on ${formatDate(share.created_at)}`,
          ` · ${photoCount(share.library.photo_count)}`)),
      h("div", { class: "card-actions" },
        h("button", { type: "button", class: "primary", "aria-label": `Accept ${name}`,
          onclick: () => this.act("POST", `/teams/${this.teamId}/shares/${share.library.id}/accept`,
            `${name} is now shared with the team`) }, "Accept"),
        h("button", { type: "button", class: "ghost danger", "aria-label": `Decline ${name}`,
          onclick: () => this.act("DELETE", `/libraries/${share.library.id}/shares/${this.teamId}`,
            `Declined ${name}`) }, "Decline")));
  }

  shared(share) {
    const name = share.library.name;
    const remove = this.isOwner ? h("button", { type: "button", class: "ghost danger",
      "aria-label": `Remove ${name} from the team`, onclick: () => {
        if (!confirm(`Remove “${name}” from the team? Its members will no longer see it.`)) return;
        this.act("DELETE", `/libraries/${share.library.id}/shares/${this.teamId}`, `Removed ${name}`);
      } }, "Remove from team") : "";
    return h("li", { class: "card", dataset: { libraryId: share.library.id } },
      h("div", { class: "card-main" },
        h("a", { href: `#/libraries/${share.library.id}`, class: "card-title" }, name),
        h("p", { class: "muted small" }, `shared by ${person(share.offered_by)}`,
          ` · ${photoCount(share.library.photo_count)}`)),
      h("div", { class: "card-actions" }, remove));
  }

  async act(method, path, message) {
    try {
      await api(path, { method });
      toast(message);
      await this.refresh();
      this.dispatchEvent(new CustomEvent("pc-team-changed", { bubbles: true }));
    } catch (error) { toast(error.message, "error"); }
  }
}

customElements.define("pc-team-shares", PcTeamShares);
