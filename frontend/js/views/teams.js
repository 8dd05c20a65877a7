// Teams: the invitations waiting for my answer (<pc-invites>), the teams I belong to with my
// role in each, and a form to create one.
import { api } from "../api.js";
import "../components/pc-invites.js";
import { loadSession } from "../session.js";
import { h, mount, roleBadge, toast } from "../ui.js";

export async function render(view) {
  const list = h("ul", { class: "card-list", "aria-label": "Teams" });
  const name = h("input", { id: "new-team-name", name: "name", required: true, maxlength: "200",
    placeholder: "e.g. Wedding photographers", autocomplete: "off" });
  const form = h("form", { class: "inline-form", "aria-label": "Create a team" },
    h("label", { for: "new-team-name" }, "New team"), name,
    h("button", { type: "submit", class: "primary" }, "Create"));

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    if (!name.value.trim()) { name.focus(); return; }
    try {
      const team = await api("/teams", { method: "POST", json: { name: name.value.trim() } });
      await loadSession();
      toast(`Created ${team.name}`);
      location.hash = `#/teams/${team.id}`;
    } catch (error) { toast(error.message, "error"); }
  });

  const page = await api("/teams");
  if (page.items.length) {
    list.replaceChildren(...page.items.map((team) => h("li", { class: "card" },
      h("div", { class: "card-main" }, h("a", { href: `#/teams/${team.id}`, class: "card-title" }, team.name),
        h("p", { class: "muted" }, "Your role: ", roleBadge(team.role))))));
  } else {
    list.replaceChildren(h("li", { class: "empty" }, "No teams yet: create one, then invite people and share libraries with it."));
  }
  mount(view, "Teams", h("h1", null, "Teams"),
    h("p", { class: "lede" }, "Work on libraries together. Owners manage members; editors add and remove photos; viewers make collages from them."),
    h("pc-invites"), form, list);
}
