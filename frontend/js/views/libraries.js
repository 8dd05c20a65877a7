// Libraries: list, create, rename, delete.
import { api } from "../api.js";
import { h, mount, toast } from "../ui.js";

function counts(lib) {
  const s = lib.states;
  const parts = [`${lib.photo_count} photo${lib.photo_count === 1 ? "" : "s"}`];
  if (s.pending) parts.push(`${s.pending} indexing`);
  if (s.rejected) parts.push(`${s.rejected} rejected`);
  return parts.join(" · ");
}

export async function render(view) {
  const list = h("ul", { class: "card-list", "aria-label": "Libraries" });
  const name = h("input", { id: "new-library-name", name: "name", required: true, maxlength: "200",
    placeholder: "e.g. Family 2026", autocomplete: "off" });
  const form = h("form", { class: "inline-form", "aria-label": "Create a library" },
    h("label", { for: "new-library-name" }, "New library"), name,
    h("button", { type: "submit", class: "primary" }, "Create"));

  async function refresh() {
    const page = await api("/libraries?limit=200");
    if (!page.items.length) {
      list.replaceChildren(h("li", { class: "empty" }, "No libraries yet: create one and drop your photos in."));
      return;
    }
    list.replaceChildren(...page.items.map((lib) => item(lib)));
  }

  function item(lib) {
    const title = h("a", { href: `#/libraries/${lib.id}`, class: "card-title" }, lib.name);
    const rename = h("button", { type: "button", class: "ghost", "aria-label": `Rename ${lib.name}`, onclick: () => startRename() }, "Rename");
    const remove = h("button", { type: "button", class: "ghost danger", "aria-label": `Delete ${lib.name}`, onclick: () => del() }, "Delete");
    const li = h("li", { class: "card" }, h("div", { class: "card-main" }, title, h("p", { class: "muted" }, counts(lib))),
      h("div", { class: "card-actions" }, rename, remove));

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
      if (!confirm(`Delete the library "${lib.name}" with its ${lib.photo_count} photos and its collages?`)) return;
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
    try {
      const lib = await api("/libraries", { method: "POST", json: { name: name.value } });
      location.hash = `#/libraries/${lib.id}`;
    } catch (error) { toast(error.message, "error"); }
  });

  mount(view, "Libraries", h("h1", null, "Libraries"),
    h("p", { class: "lede" }, "Your photos, indexed once, ready for any number of collages."), form, list);
  await refresh();
}
