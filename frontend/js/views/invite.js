// #/invite/<token>: accept an invitation to a team. Signed out, it offers to log in or to
// create an account (which passes the invite along and joins at once); signed in, it accepts.
import { api } from "../api.js";
import { loadSession, session, setWorkspace } from "../session.js";
import { h, mount, roleBadge } from "../ui.js";

export async function render(view, [token]) {
  const here = `#/invite/${token}`;
  if (!session.user) {
    mount(view, "Invitation", h("div", { class: "auth-page" },
      h("h1", null, "You are invited to a team"),
      h("p", { class: "lede" }, "Log in or create an account to join it and see its libraries."),
      h("div", { class: "card-actions" },
        h("a", { class: "button primary", href: `#/signup?invite=${token}&next=${encodeURIComponent(here)}` }, "Create an account"),
        h("a", { class: "button ghost", href: `#/login?next=${encodeURIComponent(here)}` }, "Log in"))));
    return;
  }
  mount(view, "Invitation", h("h1", null, "Joining the team…"));
  let team;
  try {
    // the token goes in the body, not the path: paths end up in server logs
    ({ team } = await api("/invites/accept", { method: "POST", json: { token } }));
  } catch (error) {
    mount(view, "Invitation", h("h1", null, "This invitation cannot be used"),
      h("p", { class: "error-box", role: "alert" }, error.message),
      h("p", null, "Ask the team's owner for a new link, or ", h("a", { href: "#/teams" }, "see your teams"), "."));
    return;
  }
  await loadSession();
  mount(view, team.name,
    h("h1", null, `You joined ${team.name}`),
    h("p", { class: "lede" }, "Your role: ", roleBadge(team.role)),
    h("div", { class: "card-actions" },
      h("a", { class: "button primary", href: "#/libraries", onclick: () => setWorkspace(team.id) }, "See its libraries"),
      h("a", { class: "button ghost", href: `#/teams/${team.id}` }, "Open the team")));
}
