// One team: its header (rename, delete), members (<pc-team-members>), the invite form
// (<pc-team-invite>, owners), its libraries and those shared with it (<pc-team-shares>: the
// offers waiting for the owners' answer), quotas and usage, and the audit log
// (<pc-team-audit>, owners).
import { api } from "../api.js";
import "../components/pc-team-audit.js";
import { ROLE_TEXT } from "../components/pc-team-invite.js";
import "../components/pc-team-members.js";
import "../components/pc-team-shares.js";
import { loadSession, session, setWorkspace } from "../session.js";
import { formatBytes, h, mount, roleBadge, toast } from "../ui.js";

function usage(team) {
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

/** The team's own libraries into `list`; returns every visible library's name by id. */
async function drawOwnLibraries(list, teamId) {
  const page = await api("/libraries?limit=200");
  const own = page.items.filter((lib) => lib.owner && lib.owner.type === "team" && lib.owner.id === teamId);
  list.replaceChildren(...(own.length ? own.map((lib) => h("li", { class: "card" },
    h("div", { class: "card-main" }, h("a", { href: `#/libraries/${lib.id}`, class: "card-title" }, lib.name),
      h("p", { class: "muted small" }, "owned by the team"))))
    : [h("li", { class: "empty" }, "No libraries yet. Choose this team as your workspace and create one.")]));
  return new Map(page.items.map((lib) => [lib.id, lib.name]));
}

export async function render(view, [teamId]) {
  let team = await api(`/teams/${teamId}`);
  const me = session.user;
  // owners manage the team; so does an administrator looking at a team they are not in
  const isOwner = () => team.role === "owner" || (!team.role && Boolean(me && me.is_admin));
  const libraries = h("ul", { class: "card-list", "aria-label": "Libraries of the team" });
  let members, audit;

  const names = () => new Map(team.members.map((m) => [m.user.id, m.user.name || m.user.email]));
  async function changed(event) {
    team = await api(`/teams/${teamId}`);
    if (event.detail && event.detail.all) return draw();
    members.team = team;
    if (audit) {
      audit.names = names();
      audit.refresh();
    }
  }
  view.addEventListener("pc-team-changed", changed);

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
        team = await api(`/teams/${teamId}`);
        draw();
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
    members = h("pc-team-members");
    members.owner = isOwner();
    members.team = team;
    const shares = h("pc-team-shares", { "team-id": teamId, owner: isOwner() });
    audit = isOwner() ? h("pc-team-audit", { "team-id": teamId }) : null;
    mount(view, team.name,
      h("p", { class: "crumbs" }, h("a", { href: "#/teams" }, "Teams"), " / "),
      header(),
      h("p", { class: "muted" }, team.role ? `You are ${team.role === "viewer" ? "a" : "an"} ${team.role}: ${ROLE_TEXT[team.role]}.`
        : "You are not a member: you see this team as an administrator."),
      members,
      isOwner() ? h("pc-team-invite", { "team-id": teamId }) : "",
      h("section", { "aria-labelledby": "team-libraries-heading" },
        h("h2", { id: "team-libraries-heading" }, "Libraries"), libraries, shares),
      usage(team),
      audit ? h("section", { "aria-labelledby": "audit-heading" }, audit) : "");
    drawOwnLibraries(libraries, teamId).then((libraryNames) => {
      if (!audit) return;
      audit.names = names();
      audit.libraryNames = libraryNames;
      audit.refresh();
    }, (error) => toast(error.message, "error"));
  }
  draw();
  return () => view.removeEventListener("pc-team-changed", changed);
}
