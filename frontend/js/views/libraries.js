// Libraries of the chosen workspace (Personal or a team, from the header): list with each
// library's owner and the teams it is shared with; create (owned by the workspace), rename,
// delete where allowed.
import { api } from "../api.js";
import { session, sessionEvents, team, workspace } from "../session.js";
import { h, mount, toast } from "../ui.js";

/** The number of photos, counted by state (the per-state counts are always recounted). */
export function photoCount(lib) {
  const states = Object.values(lib.states || {});
  return states.length ? states.reduce((a, b) => a + b, 0) : lib.photo_count;
}

function counts(lib) {
  const s = lib.states;
  const n = photoCount(lib);
  const parts = [`${n} photo${n === 1 ? "" : "s"}`];
  if (s.pending) parts.push(`${s.pending} indexing`);
  if (s.rejected) parts.push(`${s.rejected} rejected`);
  return parts.join(" · ");
}

/** Who owns a library, in words ("you", "team Family", "Ann"). */
export function ownerText(lib) {
  const owner = lib.owner;
  if (!owner) return "";
  if (owner.type === "team") return `team ${owner.name}`;
  if (session.user && owner.id === session.user.id) return "you";
  return owner.name || "someone";
}

export function sharingLine(lib) {
  const teams = lib.shared_with || [];
  const shared = teams.filter((t) => t.state !== "pending").map((t) => t.name);
  const offered = teams.filter((t) => t.state === "pending").map((t) => t.name);
  return h("p", { class: "muted small owner-line" }, `Owner: ${ownerText(lib)}`,
    shared.length ? ` · shared with ${shared.join(", ")}` : "",
    offered.length ? ` · offered to ${offered.join(", ")} (waiting for its owners)` : "");
}

/** The libraries of one workspace: "personal" = mine; a team id = the team's and those shared with it. */
export function inWorkspace(lib, space) {
  if (space === "personal") return lib.owner && lib.owner.type === "user" && session.user && lib.owner.id === session.user.id;
  return (lib.owner && lib.owner.type === "team" && lib.owner.id === space)
    || (lib.shared_with || []).some((t) => t.id === space && t.state !== "pending");
}

export async function render(view) {
  const list = h("ul", { class: "card-list", "aria-label": "Libraries" });
  const others = h("section", { "aria-labelledby": "other-libraries", hidden: true });
  const where = h("p", { class: "lede" });
  const name = h("input", { id: "new-library-name", name: "name", required: true, maxlength: "200",
    placeholder: "e.g. Family 2026", autocomplete: "off" });
  const form = h("form", { class: "inline-form", "aria-label": "Create a library" },
    h("label", { for: "new-library-name" }, "New library"), name,
    h("button", { type: "submit", class: "primary" }, "Create"));
  const viewerNote = h("p", { class: "muted", hidden: true });

  async function refresh() {
    const space = workspace();
    const current = space === "personal" ? null : team(space);
    where.textContent = current
      ? `The libraries of ${current.name} and those shared with it. Choose another workspace at the top.`
      : "Your own photos, indexed once, ready for any number of collages.";
    const canCreate = !current || current.role === "owner" || current.role === "editor";
    form.hidden = !canCreate;
    viewerNote.hidden = canCreate;
    viewerNote.textContent = current ? `As a viewer of ${current.name} you can make collages from its libraries, not add any.` : "";
    name.placeholder = current ? `e.g. ${current.name} 2026` : "e.g. Family 2026";

    const page = await api("/libraries?limit=200");
    const mine = page.items.filter((lib) => inWorkspace(lib, space));
    list.replaceChildren(...(mine.length ? mine.map(item)
      : [h("li", { class: "empty" }, current ? `${current.name} has no libraries yet.` : "No libraries yet: create one and drop your photos in.")]));
    // what I can see but is in none of my workspaces (an administrator sees everyone's)
    const spaces = ["personal", ...session.teams.map((t) => t.id)];
    const rest = space === "personal" ? page.items.filter((lib) => !spaces.some((s) => inWorkspace(lib, s))) : [];
    others.hidden = !rest.length;
    others.replaceChildren(h("h2", { id: "other-libraries" }, "Other libraries you can see"),
      h("ul", { class: "card-list", "aria-label": "Other libraries" }, ...rest.map(item)));
  }

  function item(lib) {
    const perms = lib.permissions || { write: true, delete: true };
    const title = h("a", { href: `#/libraries/${lib.id}`, class: "card-title" }, lib.name);
    const rename = perms.write ? h("button", { type: "button", class: "ghost", "aria-label": `Rename ${lib.name}`, onclick: () => startRename() }, "Rename") : "";
    const remove = perms.delete ? h("button", { type: "button", class: "ghost danger", "aria-label": `Delete ${lib.name}`, onclick: () => del() }, "Delete") : "";
    const li = h("li", { class: "card", dataset: { libraryId: lib.id } },
      h("div", { class: "card-main" }, title, h("p", { class: "muted" }, counts(lib)), sharingLine(lib)),
      h("div", { class: "card-actions" }, perms.write ? "" : h("span", { class: "badge" }, "view only"), rename, remove));

    function startRename() {
      const input = h("input", { value: lib.name, "aria-label": "New name", maxlength: "200", required: true });
      const edit = h("form", { class: "inline-form" }, input,
        h("button", { type: "submit", class: "primary" }, "Save"),
        h("button", { type: "button", class: "ghost", onclick: () => refresh() }, "Cancel"));
      edit.addEventListener("submit", async (event) => {
        event.preventDefault();
        try {
          await api(`/libraries/${lib.id}`, { method: "PATCH", json: { name: input.value } });
          toast("Renamed");
          refresh();
        } catch (error) { toast(error.message, "error"); }
      });
      li.replaceChildren(edit);
      input.focus();
      input.select();
    }

    async function del() {
      if (!confirm(`Delete the library "${lib.name}" with its ${photoCount(lib)} photos and its collages?`)) return;
      try {
        await api(`/libraries/${lib.id}`, { method: "DELETE" });
        toast(`Deleted ${lib.name}`);
        refresh();
      } catch (error) { toast(error.message, "error"); }
    }
    return li;
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const space = workspace();
    try {
      const lib = await api("/libraries", { method: "POST",
        json: { name: name.value, team_id: space === "personal" ? null : space } });
      location.hash = `#/libraries/${lib.id}`;
    } catch (error) { toast(error.message, "error"); }
  });

  const onChange = () => {
    if (session.user) refresh().catch((error) => toast(error.message, "error"));
  };
  sessionEvents.addEventListener("change", onChange);
  mount(view, "Libraries", h("h1", null, "Libraries"), where, form, viewerNote, list, others);
  await refresh();
  return () => sessionEvents.removeEventListener("change", onChange);
}
