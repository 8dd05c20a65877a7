// <pc-team-audit team-id="…">: a team's audit log (owners), newest first, as a table. Set
// `names` (member id -> name) and `libraryNames` (id -> name) to name who and what; call
// refresh() after a change.
import { api } from "../api.js";
import { session } from "../session.js";
import { formatDate, h } from "../ui.js";

const ACTIONS = {
  "team.created": "created the team", "team.renamed": "renamed the team", "team.deleted": "deleted the team",
  "team.quotas": "changed the quotas", "team.transferred": "handed ownership to",
  "member.added": "added", "member.joined": "joined", "member.role": "changed the role of",
  "member.removed": "removed", "member.left": "left the team", "invite.created": "created an invite link",
  "invite.emailed": "sent an invitation to", "invite.declined": "declined the invitation",
  "invite.revoked": "revoked the invitation of",
  "library.created": "created the library", "library.renamed": "renamed the library",
  "library.deleted": "deleted the library", "library.shared": "shared the library",
  "library.shared_with_us": "shared with the team the library", "library.unshared": "stopped sharing the library",
  "library.share_offered": "offered to share the library", "library.share_offered_with_us": "offered the team the library",
  "library.share_accepted": "accepted the library", "library.share_declined": "declined the library",
  "library.share_withdrawn": "withdrew the offer of the library",
  "photos.uploaded": "uploaded photos to", "photo.deleted": "removed the photo",
};
const NO_SUBJECT = new Set(["member.left", "member.joined", "invite.declined"]);

const person = (user) => (user ? user.name || user.email : "someone");
const teamName = (id) => (session.teams.find((t) => t.id === id) || {}).name || "another team";

function detail(entry) {
  const d = entry.details || {};
  if (d.from && d.to) return `${d.from} → ${d.to}`;
  if (d.role) return `as ${d.role}`;
  if (d.team_id) return `with ${teamName(d.team_id)}`;
  if (d.accepted) return `(${d.accepted} photo${d.accepted === 1 ? "" : "s"})`;
  return "";
}

class PcTeamAudit extends HTMLElement {
  constructor() {
    super();
    this.names = new Map();
    this.libraryNames = new Map();
  }

  get teamId() { return this.getAttribute("team-id"); }

  subject(entry) {
    const d = entry.details || {};
    if (NO_SUBJECT.has(entry.action)) return "";
    if (entry.action === "invite.emailed") return d.email || "";
    if (entry.action === "invite.revoked") return d.email || "a link";
    if (entry.subject_type === "user") return this.names.get(entry.subject_id) || d.email || "a former member";
    if (entry.subject_type === "library") return d.name || this.libraryNames.get(entry.subject_id) || "";
    if (entry.subject_type === "photo") return d.name || "";
    return "";
  }

  async refresh() {
    const heading = h("h2", { id: "audit-heading" }, "Audit log");
    let items;
    try {
      ({ items } = await api(`/teams/${this.teamId}/audit`));
    } catch (error) {
      this.replaceChildren(heading, h("p", { class: "form-error" }, error.message));
      return;
    }
    this.replaceChildren(heading, items.length ? this.table(items) : h("p", { class: "muted" }, "Nothing yet."));
  }

  table(items) {
    const row = (e) => h("tr", null,
      h("td", { class: "nowrap" }, formatDate(e.created_at)),
      h("td", null, person(e.user)),
      h("td", null, ACTIONS[e.action] || e.action, " ", h("strong", null, this.subject(e)), " ",
        h("span", { class: "muted" }, detail(e))));
    return h("div", { class: "table-wrap" }, h("table", { class: "audit" },
      h("caption", { class: "visually-hidden" }, "What happened in the team, newest first"),
      h("thead", null, h("tr", null, h("th", { scope: "col" }, "When"), h("th", { scope: "col" }, "Who"),
        h("th", { scope: "col" }, "What"))),
      h("tbody", null, ...items.map(row))));
  }
}

customElements.define("pc-team-audit", PcTeamAudit);
