// The "Share" dialog of a library: a modal <dialog> (focus moves in, Escape closes, the focus
// goes back to the Share button) listing the teams it is shared with, each with "Stop sharing",
// and the offers waiting for a team's answer, each with "Withdraw"; a form shares it read-only
// with one of my teams (at once where I am an owner or editor) or offers it to any team by its
// id (its owners accept or decline).
import { api } from "../api.js";
import { session } from "../session.js";
import { h, openDialog } from "../ui.js";

const BY_ID = "__by_id__";

/**
 * @param {object} lib the library as GET /libraries/{id} answers
 * @param {HTMLElement} opener the button to give the focus back to
 * @param {(lib: object) => void} onChange called with the library after each change
 */
export function openShareDialog(lib, opener, onChange) {
  const status = h("p", { class: "muted small", role: "status" });
  const error = h("p", { class: "form-error", role: "alert", hidden: true });
  const current = h("ul", { class: "share-list", "aria-label": "Shared with" });
  const select = h("select", { id: "share-team", name: "team_id" });
  const teamId = h("input", { id: "share-team-id", name: "team_id_text", autocomplete: "off", spellcheck: "false",
    placeholder: "the id from the team's page" });
  const byId = h("div", { class: "form-field", hidden: true },
    h("label", { for: "share-team-id" }, "Team id"), teamId);
  const submit = h("button", { type: "submit", class: "primary" }, "Share");
  const form = h("form", { class: "share-form", "aria-label": "Share with a team" },
    h("div", { class: "form-field" }, h("label", { for: "share-team" }, "Team"), select), byId,
    h("div", { class: "card-actions" }, submit), error);
  const close = h("button", { type: "button", class: "icon dialog-close", "aria-label": "Close" }, "×");
  const dialog = h("dialog", { class: "dialog", "aria-labelledby": "share-title", "aria-describedby": "share-help" },
    h("div", { class: "dialog-head" }, h("h2", { id: "share-title" }, `Share “${lib.name}”`), close),
    h("p", { id: "share-help", class: "muted" },
      "Members of a team you share with can see the photos and use them in collages; they cannot change them. ",
      "A team you are not an owner or editor of gets an offer: it sees the library once one of its owners accepts."),
    h("h3", null, "Shared with"), current,
    h("h3", null, "Share with a team"), form, status,
    h("div", { class: "dialog-foot" }, h("button", { type: "button", class: "ghost", onclick: () => dialog.close() }, "Done")));
  close.addEventListener("click", () => dialog.close());

  function draw() {
    const shared = lib.shared_with || [];
    current.replaceChildren(...(shared.length ? shared.map((t) => (t.state === "pending"
      ? h("li", { class: "pending" },
        h("span", null, t.name, h("span", { class: "muted small" }, " · offered, waiting for its owners")),
        h("button", { type: "button", class: "ghost danger", "aria-label": `Withdraw the offer to ${t.name}`,
          onclick: () => unshare(t, `Withdrew the offer to ${t.name}`) }, "Withdraw"))
      : h("li", null,
        h("span", null, t.name),
        h("button", { type: "button", class: "ghost danger", "aria-label": `Stop sharing with ${t.name}`,
          onclick: () => unshare(t, `No longer shared with ${t.name}`) }, "Stop sharing"))))
      : [h("li", { class: "muted" }, "No team yet.")]));
    const taken = new Set(shared.map((t) => t.id));
    if (lib.owner && lib.owner.type === "team") taken.add(lib.owner.id);
    const choices = session.teams.filter((t) => !taken.has(t.id));
    const keep = select.value;
    select.replaceChildren(...choices.map((t) => h("option", { value: t.id }, t.name)),
      h("option", { value: BY_ID }, "Another team, by its id…"));
    select.value = [...select.options].some((o) => o.value === keep) ? keep : select.options[0].value;
    byId.hidden = select.value !== BY_ID;
  }

  async function changed(message) {
    lib = await api(`/libraries/${lib.id}`);
    draw();
    status.textContent = typeof message === "function" ? message(lib) : message;
    onChange(lib);
  }

  async function unshare(t, message) {
    error.hidden = true;
    try {
      await api(`/libraries/${lib.id}/shares/${t.id}`, { method: "DELETE" });
      await changed(message);
      select.focus();
    } catch (e) {
      error.textContent = e.message;
      error.hidden = false;
    }
  }

  select.addEventListener("change", () => {
    byId.hidden = select.value !== BY_ID;
    if (!byId.hidden) teamId.focus();
  });
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    error.hidden = true;
    teamId.removeAttribute("aria-invalid");
    const id = select.value === BY_ID ? teamId.value.trim() : select.value;
    if (!id) {
      teamId.setAttribute("aria-invalid", "true");
      error.textContent = "enter the id of the team";
      error.hidden = false;
      teamId.focus();
      return;
    }
    submit.disabled = true;
    try {
      await api(`/libraries/${lib.id}/shares`, { method: "POST", json: { team_id: id } });
      teamId.value = "";
      await changed((now) => {
        const share = (now.shared_with || []).find((t) => t.id === id) || { name: "the team" };
        return share.state === "pending" ? `Offered to ${share.name}: its owners accept or decline`
          : `Shared with ${share.name}`;
      });
    } catch (e) {
      if (select.value === BY_ID) teamId.setAttribute("aria-invalid", "true");
      error.textContent = e.message;
      error.hidden = false;
    } finally {
      submit.disabled = false;
    }
  });

  draw();
  openDialog(dialog, opener);
  return dialog;
}
