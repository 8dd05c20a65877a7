// One team: its title (<pc-team-title>: rename, delete), members (<pc-team-members>), the
// invite form (<pc-team-invite>, owners), its libraries and those shared with it
// (<pc-team-libraries>), quotas and usage (<pc-team-usage>), and the audit log
// (<pc-team-audit>, owners).
import { api } from "../api.js";
import "../components/pc-team-audit.js";
import { ROLE_TEXT } from "../components/pc-team-invite.js";
import "../components/pc-team-libraries.js";
import "../components/pc-team-members.js";
import "../components/pc-team-title.js";
import "../components/pc-team-usage.js";
import { session } from "../session.js";
import { element, h, mount, toast } from "../ui.js";

/** Owners manage the team; so does an administrator looking at a team they are not in. */
const manages = (team) => team.role === "owner" || (!team.role && Boolean(session.user && session.user.is_admin));

/** What my role lets me do, in a sentence. */
const roleLine = (team) => h("p", { class: "muted" }, team.role
  ? `You are ${team.role === "viewer" ? "a" : "an"} ${team.role}: ${ROLE_TEXT[team.role]}.`
  : "You are not a member: you see this team as an administrator.");

export async function render(view, [teamId]) {
  let team = await api(`/teams/${teamId}`);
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

  function draw() {
    const owner = manages(team);
    members = element("pc-team-members", { owner, team });
    audit = owner ? h("pc-team-audit", { "team-id": teamId }) : null;
    const libraries = h("pc-team-libraries", { "team-id": teamId, owner });
    mount(view, team.name,
      h("p", { class: "crumbs" }, h("a", { href: "#/teams" }, "Teams"), " / "),
      element("pc-team-title", { owner, team }), roleLine(team), members,
      owner ? h("pc-team-invite", { "team-id": teamId }) : "",
      libraries, element("pc-team-usage", { team }),
      audit ? h("section", { "aria-labelledby": "audit-heading" }, audit) : "");
    libraries.loaded.then((libraryNames) => {
      if (!audit) return;
      audit.names = names();
      audit.libraryNames = libraryNames;
      audit.refresh();
    }, (error) => toast(error.message, "error"));
  }
  draw();
  return () => view.removeEventListener("pc-team-changed", changed);
}
