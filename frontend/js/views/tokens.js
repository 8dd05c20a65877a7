// API tokens: create one (name, read-only, expiry), see its secret once with a Copy button,
// list them (prefix, last use, expiry) and revoke. Below: change the password, sign out
// everywhere (components/pc-account-security.js).
import { api } from "../api.js";
import "../components/pc-account-security.js";
import { formatDate, formField, h, mount, toast } from "../ui.js";

const EXPIRY = [["7", "7 days"], ["30", "30 days"], ["90", "90 days"], ["365", "1 year"], ["", "Never"]];

function stateOf(token) {
  if (token.revoked_at) return ["revoked", "badge-failed"];
  if (token.expires_at && new Date(token.expires_at) < new Date()) return ["expired", "badge-cancelled"];
  return ["active", "badge-succeeded"];
}

export async function render(view) {
  const list = h("ul", { class: "card-list", "aria-label": "Tokens" });
  const created = h("div", { class: "new-token", "aria-live": "polite" });
  const name = formField("Token name", h("input", { id: "token-name", name: "name", required: true,
    maxlength: "200", autocomplete: "off", placeholder: "e.g. backup script" }), "What the token is for, to recognise it later.");
  const readOnly = h("input", { type: "checkbox", id: "token-read-only", name: "read_only" });
  const expiry = h("select", { id: "token-expiry", name: "expires_in_days" },
    ...EXPIRY.map(([value, label]) => h("option", { value, selected: value === "90" }, label)));
  const form = h("form", { class: "panel token-form", "aria-labelledby": "new-token-heading", novalidate: true },
    h("h2", { id: "new-token-heading" }, "New token"),
    name.el,
    h("div", { class: "check" }, readOnly, h("label", { for: "token-read-only" }, "Read-only"),
      h("span", { class: "muted small", id: "token-read-only-help" }, "can look and download, cannot upload, delete or start collages")),
    h("div", { class: "form-field" }, h("label", { for: "token-expiry" }, "Expires after"), expiry),
    h("button", { type: "submit", class: "primary" }, "Create token"));
  readOnly.setAttribute("aria-describedby", "token-read-only-help");

  async function refresh() {
    const page = await api("/tokens");
    list.replaceChildren(...(page.items.length ? page.items.map(item)
      : [h("li", { class: "empty" }, "No tokens yet.")]));
  }

  function item(token) {
    const [state, badge] = stateOf(token);
    const facts = [
      `${token.prefix}…`,
      `created ${formatDate(token.created_at)}`,
      token.expires_at ? `expires ${formatDate(token.expires_at)}` : "never expires",
      token.last_used_at ? `last used ${formatDate(token.last_used_at)}` : "never used",
    ];
    if (token.revoked_at) facts.push(`revoked ${formatDate(token.revoked_at)}`);
    return h("li", { class: `card token state-${state}`, dataset: { tokenId: token.id } },
      h("div", { class: "card-main" },
        h("span", { class: "card-title" }, token.name, " ",
          h("span", { class: `badge ${badge}` }, state), " ",
          h("span", { class: "badge" }, token.read_only ? "read-only" : "read and write")),
        h("p", { class: "muted small" }, facts.join(" · "))),
      state === "revoked" ? "" : h("div", { class: "card-actions" },
        h("button", { type: "button", class: "ghost danger", "aria-label": `Revoke ${token.name}`,
          onclick: () => revoke(token) }, "Revoke")));
  }

  async function revoke(token) {
    if (!confirm(`Revoke "${token.name}"? Scripts using it stop working at once.`)) return;
    try {
      await api(`/tokens/${token.id}`, { method: "DELETE" });
      toast(`Revoked ${token.name}`);
      await refresh();
      created.replaceChildren();
      name.input.focus();
    } catch (error) { toast(error.message, "error"); }
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    name.fail(null);
    if (!name.input.value.trim()) {
      name.fail("give the token a name");
      name.input.focus();
      return;
    }
    try {
      const token = await api("/tokens", { method: "POST", json: {
        name: name.input.value.trim(), read_only: readOnly.checked,
        expires_in_days: expiry.value === "" ? null : Number(expiry.value) } });
      created.replaceChildren(h("div", { class: "panel token-secret" },
        h("h2", null, `Your new token “${token.name}”`),
        h("p", null, h("strong", null, "Copy it now: it is shown only this once.")),
        h("pc-copy", { value: token.token, label: "Token" }),
        h("p", { class: "muted small" }, "Send it as ", h("code", null, "Authorization: Bearer <token>"), ".")));
      created.querySelector(".copy-button").focus();
      name.input.value = "";
      await refresh();
    } catch (error) {
      const field = error.details && error.details.field;
      if (field === "name") name.fail(error.message);
      else toast(error.message, "error");
    }
  });

  mount(view, "API tokens", h("h1", null, "API tokens"),
    h("p", { class: "lede" }, "For scripts and other programs: a token acts as you, or only looks when it is read-only."),
    form, created, h("h2", null, "Your tokens"), list,
    h("h2", null, "Your account"), h("pc-password-change"), h("pc-sign-out-everywhere"));
  await refresh();
}
