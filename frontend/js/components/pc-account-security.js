// The account's own security, on the tokens page:
//   <pc-password-change>     current and new password; other sessions end, this one stays.
//   <pc-sign-out-everywhere> ends every session (this one too) and, if ticked, revokes
//                            every API token; then the page is signed out.
import { api } from "../api.js";
import { loadSession, session } from "../session.js";
import { errorText, formField, h, toast } from "../ui.js";

class PcPasswordChange extends HTMLElement {
  connectedCallback() {
    if (this.firstChild) return;
    const current = formField("Current password", h("input", { id: "password-current", name: "current_password",
      type: "password", autocomplete: "current-password", required: true }));
    const next = formField("New password", h("input", { id: "password-new", name: "new_password",
      type: "password", autocomplete: "new-password", required: true, minlength: "10" }),
    "At least 10 characters, not your e-mail address or name, not a common password.");
    const fields = { current_password: current, new_password: next };
    const form = h("form", { class: "panel token-form", "aria-labelledby": "password-heading", novalidate: true },
      h("h2", { id: "password-heading" }, "Change your password"),
      // the account's name for password managers (and Chromium's accessibility check)
      h("input", { type: "text", name: "username", autocomplete: "username", hidden: true,
        readonly: true, value: session.user?.email || "" }),
      current.el, next.el,
      h("button", { type: "submit", class: "primary" }, "Change password"));
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      current.fail(null);
      next.fail(null);
      try {
        await api("/auth/password", { method: "POST", json: {
          current_password: current.input.value, new_password: next.input.value } });
        form.reset();
        toast("Password changed: your other sessions are signed out");
      } catch (error) {
        const field = fields[error.details && error.details.field];
        if (field) {
          field.fail(error.message);
          field.input.focus();
        } else toast(errorText(error), "error");
      }
    });
    this.replaceChildren(form);
  }
}

class PcSignOutEverywhere extends HTMLElement {
  connectedCallback() {
    if (this.firstChild) return;
    const revoke = h("input", { type: "checkbox", id: "signout-revoke-tokens", name: "revoke_tokens" });
    const button = h("button", { type: "button", class: "danger" }, "Sign out everywhere");
    button.addEventListener("click", async () => {
      const what = revoke.checked ? "every session and every API token" : "every session, this one too";
      if (!confirm(`End ${what}?`)) return;
      try {
        const answer = await api("/auth/logout-everywhere", { method: "POST", json: { revoke_tokens: revoke.checked } });
        toast(`Signed out of ${answer.sessions_ended} session(s)` +
          (revoke.checked ? `, revoked ${answer.tokens_revoked} token(s)` : ""));
      } catch (error) {
        toast(errorText(error), "error");
        return;
      }
      await loadSession();
      location.hash = "#/login";
    });
    this.replaceChildren(h("section", { class: "panel", "aria-labelledby": "signout-heading" },
      h("h2", { id: "signout-heading" }, "Sign out everywhere"),
      h("p", { class: "muted small" }, "Ends every session of your account, on every device, this one too."),
      h("div", { class: "check" }, revoke, h("label", { for: "signout-revoke-tokens" }, "Also revoke every API token")),
      h("div", null, button)));
  }
}

customElements.define("pc-password-change", PcPasswordChange);
customElements.define("pc-sign-out-everywhere", PcSignOutEverywhere);
