// One team: members and their roles (owners change them, remove people, hand ownership over),
// leave, invite (an existing account by e-mail, or a link to copy), quotas and usage, the
// team's libraries, and the audit log (owners only).
import { api } from "../api.js";
import { loadSession, session, setWorkspace } from "../session.js";
import { formatBytes, formatDate, formField, h, mount, roleBadge, toast } from "../ui.js";

const ROLES = ["owner", "editor", "viewer"];
const ROLE_TEXT = {
  owner: "manages members and roles, can delete the team",
  editor: "uploads and removes photos, manages libraries",
  viewer: "uses the libraries in collages, sees their collages",
};
const ACTIONS = {
  "team.created": "created the team", "team.renamed": "renamed the team", "team.deleted": "deleted the team",
  "team.quotas": "changed the quotas", "team.transferred": "handed ownership to",
  "member.added": "added", "member.joined": "joined", "member.role": "changed the role of",
  "member.removed": "removed", "member.left": "left the team", "invite.created": "created an invite link",
  "library.created": "created the library", "library.renamed": "renamed the library",
  "library.deleted": "deleted the library", "library.shared": "shared the library",
  "library.shared_with_us": "shared with the team the library", "library.unshared": "stopped sharing the library",
  "photos.uploaded": "uploaded photos to", "photo.deleted": "removed the photo",
};

const person = (user) => (user ? user.name || user.email : "someone");

export async function render(view, [teamId]) {
  let team = await api(`/teams/${teamId}`);
  const me = session.user;
  // owners manage the team; so does an administrator looking at a team they are not in
  const isOwner = () => team.role === "owner" || (!team.role && Boolean(me && me.is_admin));

  const members = h("ul", { class: "card-list member-list", "aria-label": "Members" });
  const membersHeading = h("h2", { id: "members-heading", tabindex: "-1" }, "Members");
  const transferBox = h("div");
  const audit = h("section", { "aria-labelledby": "audit-heading" });
  const libraries = h("ul", { class: "card-list", "aria-label": "Libraries of the team" });
  const live = h("p", { class: "visually-hidden", role: "status" });
  const libraryNames = new Map();

  async function reload({ all = false } = {}) {
    team = await api(`/teams/${teamId}`);
    if (all) return draw();
    drawMembers();
    drawAudit();
  }

  function drawMembers() {
    members.replaceChildren(...team.members.map(member));
    drawTransfer();
  }

  function member({ user, role }) {
    const self = me && user.id === me.id;
    const who = h("div", { class: "card-main" },
      h("span", { class: "card-title" }, user.name || user.email, self ? h("span", { class: "muted" }, " (you)") : ""),
      h("p", { class: "muted small" }, user.email));
    const actions = h("div", { class: "card-actions" });
    if (isOwner()) {
      const select = h("select", { "aria-label": `Role of ${user.name || user.email}`, class: "role-select" },
        ...ROLES.map((r) => h("option", { value: r, selected: r === role }, r)));
      select.addEventListener("change", async () => {
        try {
          await api(`/teams/${teamId}/members/${user.id}`, { method: "PATCH", json: { role: select.value } });
          live.textContent = `${user.name || user.email} is now ${select.value}`;
          toast(live.textContent);
          await reload({ all: self });
        } catch (error) {
          select.value = role;
          toast(error.message, "error");
        }
      });
      actions.append(select);
      if (!self) {
        actions.append(h("button", { type: "button", class: "ghost danger", "aria-label": `Remove ${user.name || user.email}`,
          onclick: () => remove(user) }, "Remove"));
      }
    } else {
      actions.append(roleBadge(role));
    }
    if (self) actions.append(h("button", { type: "button", class: "ghost danger", onclick: () => leave() }, "Leave team"));
    return h("li", { class: "card", dataset: { userId: user.id, role } }, who, actions);
  }

  async function remove(user) {
    if (!confirm(`Remove ${user.name || user.email} from ${team.name}?`)) return;
    try {
      await api(`/teams/${teamId}/members/${user.id}`, { method: "DELETE" });
      toast(`Removed ${user.name || user.email}`);
      await reload();
      membersHeading.focus();
    } catch (error) { toast(error.message, "error"); }
  }

  async function leave() {
    if (!confirm(`Leave ${team.name}? You will no longer see its libraries.`)) return;
    try {
      await api(`/teams/${teamId}/members/${me.id}`, { method: "DELETE" });
      await loadSession();
      toast(`You left ${team.name}`);
      location.hash = "#/teams";
    } catch (error) { toast(error.message, "error"); }
  }

  function drawTransfer() {
    const others = team.members.filter((m) => !me || m.user.id !== me.id);
    if (!isOwner() || !others.length) {
      transferBox.replaceChildren();
      return;
    }
    const select = h("select", { id: "transfer-to", name: "user_id" },
      ...others.map((m) => h("option", { value: m.user.id }, `${m.user.name || m.user.email} (${m.role})`)));
    const form = h("form", { class: "inline-form", "aria-label": "Transfer ownership" },
      h("label", { for: "transfer-to" }, "New owner"), select,
      h("button", { type: "submit", class: "ghost" }, "Transfer ownership"));
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      const chosen = others.find((m) => m.user.id === select.value);
      if (!confirm(`Make ${person(chosen.user)} the owner of ${team.name}? You become an editor.`)) return;
      try {
        await api(`/teams/${teamId}/transfer`, { method: "POST", json: { user_id: select.value } });
        await loadSession();
        toast(`${person(chosen.user)} now owns ${team.name}`);
        await reload({ all: true });
      } catch (error) { toast(error.message, "error"); }
    });
    transferBox.replaceChildren(h("h3", null, "Hand the team over"),
      h("p", { class: "muted small" }, "The new owner manages the team; you stay as an editor."), form);
  }

  function inviteSection() {
    const email = formField("E-mail of an existing account", h("input", { id: "invite-email", name: "email",
      type: "email", inputmode: "email", autocomplete: "off", placeholder: "name@example.com" }),
    "Leave it empty to make a link anyone can use once.");
    const role = h("select", { id: "invite-role", name: "role" },
      ...ROLES.map((r) => h("option", { value: r, selected: r === "editor" }, `${r}: ${ROLE_TEXT[r]}`)));
    const result = h("div", { class: "invite-result", "aria-live": "polite" });
    const add = h("button", { type: "submit", class: "primary" }, "Add member");
    const link = h("button", { type: "button", class: "ghost" }, "Create invite link");
    const form = h("form", { class: "panel invite-form", "aria-labelledby": "invite-heading", novalidate: true },
      h("h2", { id: "invite-heading" }, "Invite"),
      email.el,
      h("div", { class: "form-field" }, h("label", { for: "invite-role" }, "Role"), role),
      h("div", { class: "card-actions" }, add, link), result);

    async function invite(byEmail) {
      email.fail(null);
      const address = email.input.value.trim();
      if (byEmail && !address) {
        email.fail("enter the e-mail of their account, or create an invite link");
        email.input.focus();
        return;
      }
      try {
        const answer = await api(`/teams/${teamId}/invites`, { method: "POST",
          json: { email: byEmail ? address : null, role: role.value } });
        if (answer.member) {
          result.replaceChildren(h("p", null, `${person(answer.member.user)} joined as ${answer.member.role}.`));
          email.input.value = "";
          await reload();
        } else {
          const url = new URL(answer.invite.url, location.origin).href;
          result.replaceChildren(
            h("pc-copy", { value: url, label: "Invite link" }),
            h("p", { class: "muted small" }, `Anyone with this link can join once as ${answer.invite.role}`,
              answer.invite.expires_at ? `, until ${formatDate(answer.invite.expires_at)}` : "", "."));
          result.querySelector(".copy-button").focus();
          drawAudit();
        }
      } catch (error) {
        if (byEmail && error.details && error.details.field === "email") {
          email.fail(error.message);
          email.input.focus();
        } else {
          result.replaceChildren(h("p", { class: "form-error", role: "alert" }, error.message));
        }
      }
    }
    form.addEventListener("submit", (event) => { event.preventDefault(); invite(true); });
    link.addEventListener("click", () => invite(false));
    return form;
  }

  function usage() {
    const q = team.quotas || {};
    const u = team.usage || {};
    const row = (label, used, max, format = String) => {
      const limited = max !== null && max !== undefined;
      const percent = limited && max > 0 ? Math.min(100, (used / max) * 100) : 0;
      const text = limited ? `${format(used)} of ${format(max)}` : `${format(used)} (no limit)`;
      const meter = h("div", { class: "progress", role: "meter", "aria-label": label, "aria-valuemin": "0",
        "aria-valuemax": String(limited ? max : used), "aria-valuenow": String(used), "aria-valuetext": text },
      h("div", { class: `progress-fill${percent >= 90 ? " full" : ""}`, style: `width: ${percent}%` }));
      return h("div", { class: "quota" }, h("div", { class: "quota-line" }, h("span", null, label), h("span", { class: "muted" }, text)), meter);
    };
    return h("section", { class: "panel", "aria-labelledby": "usage-heading" },
      h("h2", { id: "usage-heading" }, "Quotas and usage"),
      row("Storage", u.storage_bytes || 0, q.max_storage_bytes, formatBytes),
      row("Photos", u.photos || 0, q.max_photos, (n) => n.toLocaleString()),
      row("Collages running", u.active_jobs || 0, q.max_concurrent_jobs));
  }

  async function drawLibraries() {
    const page = await api("/libraries?limit=200");
    for (const lib of page.items) libraryNames.set(lib.id, lib.name);
    const mine = page.items.filter((lib) => (lib.owner && lib.owner.type === "team" && lib.owner.id === teamId)
      || (lib.shared_with || []).some((t) => t.id === teamId));
    libraries.replaceChildren(...(mine.length ? mine.map((lib) => h("li", { class: "card" },
      h("div", { class: "card-main" }, h("a", { href: `#/libraries/${lib.id}`, class: "card-title" }, lib.name),
        h("p", { class: "muted small" }, lib.owner && lib.owner.id === teamId ? "owned by the team"
          : `shared by ${lib.owner ? lib.owner.name : "someone"}`))))
      : [h("li", { class: "empty" }, "No libraries yet. Choose this team as your workspace and create one.")]));
  }

  async function drawAudit() {
    if (!isOwner()) {
      audit.replaceChildren();
      return;
    }
    let items = [];
    try {
      ({ items } = await api(`/teams/${teamId}/audit`));
    } catch (error) {
      audit.replaceChildren(h("h2", { id: "audit-heading" }, "Audit log"), h("p", { class: "form-error" }, error.message));
      return;
    }
    const names = new Map(team.members.map((m) => [m.user.id, person(m.user)]));
    const teamName = (id) => (session.teams.find((t) => t.id === id) || {}).name || "another team";
    const subject = (e) => {
      const d = e.details || {};
      if (e.action === "member.left" || e.action === "member.joined") return "";
      if (e.subject_type === "user") return names.get(e.subject_id) || d.email || "a former member";
      if (e.subject_type === "library") return d.name || libraryNames.get(e.subject_id) || "";
      if (e.subject_type === "photo") return d.name || "";
      return "";
    };
    const detail = (e) => {
      const d = e.details || {};
      if (d.from && d.to) return `${d.from} → ${d.to}`;
      if (d.role) return `as ${d.role}`;
      if (d.team_id) return `with ${teamName(d.team_id)}`;
      if (d.accepted) return `(${d.accepted} photo${d.accepted === 1 ? "" : "s"})`;
      return "";
    };
    audit.replaceChildren(h("h2", { id: "audit-heading" }, "Audit log"),
      items.length ? h("div", { class: "table-wrap" }, h("table", { class: "audit" },
        h("caption", { class: "visually-hidden" }, "What happened in the team, newest first"),
        h("thead", null, h("tr", null, h("th", { scope: "col" }, "When"), h("th", { scope: "col" }, "Who"), h("th", { scope: "col" }, "What"))),
        h("tbody", null, ...items.map((e) => h("tr", null,
          h("td", { class: "nowrap" }, formatDate(e.created_at)),
          h("td", null, person(e.user)),
          h("td", null, ACTIONS[e.action] || e.action, " ", h("strong", null, subject(e)), " ",
            h("span", { class: "muted" }, detail(e))))))))
        : h("p", { class: "muted" }, "Nothing yet."));
  }

  function header() {
    const actions = h("div", { class: "card-actions" },
      h("a", { class: "button ghost", href: "#/libraries", onclick: () => setWorkspace(teamId) }, "Open its libraries"));
    if (isOwner()) {
      actions.append(
        h("button", { type: "button", class: "ghost", onclick: () => rename() }, "Rename"),
        h("button", { type: "button", class: "ghost danger", onclick: () => del() }, "Delete team"));
    }
    return h("div", { class: "title-row" }, h("h1", null, team.name, " ", team.role ? roleBadge(team.role) : ""), actions);
  }

  function rename() {
    const row = view.querySelector(".title-row");
    let editRow = null;
    const input = h("input", { id: "team-name", value: team.name, maxlength: "200", required: true });
    const form = h("form", { class: "inline-form", "aria-label": "Rename the team" },
      h("label", { for: "team-name" }, "Team name"), input,
      h("button", { type: "submit", class: "primary" }, "Save"),
      h("button", { type: "button", class: "ghost", onclick: () => editRow.replaceWith(header()) }, "Cancel"));
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      if (!input.value.trim()) { input.focus(); return; }
      try {
        await api(`/teams/${teamId}`, { method: "PATCH", json: { name: input.value.trim() } });
        await loadSession();
        await reload({ all: true });
        toast("Renamed");
      } catch (error) { toast(error.message, "error"); }
    });
    editRow = h("div", { class: "title-row" }, form);
    row.replaceWith(editRow);
    input.focus();
    input.select();
  }

  async function del() {
    if (!confirm(`Delete the team "${team.name}"? Its libraries and their collages are deleted with it.`)) return;
    try {
      await api(`/teams/${teamId}`, { method: "DELETE" });
      await loadSession();
      toast(`Deleted ${team.name}`);
      location.hash = "#/teams";
    } catch (error) { toast(error.message, "error"); }
  }

  function draw() {
    drawMembers();
    mount(view, team.name,
      h("p", { class: "crumbs" }, h("a", { href: "#/teams" }, "Teams"), " / "),
      header(),
      h("p", { class: "muted" }, team.role ? `You are ${team.role === "viewer" ? "a" : "an"} ${team.role}: ${ROLE_TEXT[team.role]}.`
        : "You are not a member: you see this team as an administrator."),
      live,
      h("section", { "aria-labelledby": "members-heading" }, membersHeading, members, transferBox),
      isOwner() ? inviteSection() : "",
      h("section", { "aria-labelledby": "team-libraries-heading" },
        h("h2", { id: "team-libraries-heading" }, "Libraries"), libraries),
      usage(),
      audit);
    drawLibraries().catch((error) => toast(error.message, "error")).finally(drawAudit);
  }
  draw();
}
