// Log in: e-mail and password; a wrong password, a locked-out address (429 with Retry-After)
// or an invalid field is said at the form. Goes on to `next` (a hash) afterwards.
import { api } from "../api.js";
import { authStatus, session, signedIn } from "../session.js";
import { errorText, formField, h, mount } from "../ui.js";

/** Where to go after signing in: an in-app hash, never back to the login or sign-up page. */
export function safeNext(raw) {
  if (!raw || !raw.startsWith("#/") || /^#\/(login|signup)\b/.test(raw)) return "#/";
  return raw;
}

/** The invite token in a `next` of "#/invite/<token>", if any. */
export function inviteIn(next) {
  const match = /^#\/invite\/([\w-]+)/.exec(next || "");
  return match ? match[1] : null;
}

export async function render(view, _match, query) {
  const next = safeNext(query.get("next"));
  if (session.user) {
    location.hash = next;
    return;
  }
  const status = await authStatus();
  if (!status.has_users) {
    location.hash = "#/signup";
    return;
  }
  const invite = inviteIn(next);

  const email = formField("E-mail", h("input", { id: "login-email", name: "email", type: "email",
    autocomplete: "username", required: true, inputmode: "email", value: query.get("email") || "" }));
  const password = formField("Password", h("input", { id: "login-password", name: "password",
    type: "password", autocomplete: "current-password", required: true }));
  const formError = h("p", { class: "form-error", id: "login-error", role: "alert", hidden: true });
  const submit = h("button", { type: "submit", class: "primary big" }, "Log in");
  const form = h("form", { class: "auth-form panel", novalidate: true, "aria-describedby": "login-error" },
    email.el, password.el, formError, submit);

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    formError.hidden = true;
    email.fail(null);
    password.fail(null);
    if (!email.input.value.trim()) { email.fail("enter your e-mail address"); email.input.focus(); return; }
    if (!password.input.value) { password.fail("enter your password"); password.input.focus(); return; }
    submit.disabled = true;
    try {
      const answer = await api("/auth/login", { method: "POST",
        json: { email: email.input.value.trim(), password: password.input.value } });
      await signedIn(answer);
      location.hash = next;
    } catch (error) {
      const field = error.details && error.details.field;
      if (field === "email") {
        email.fail(error.message);
        email.input.focus();
      } else if (field === "password" || error.code === "invalid_credentials") {
        email.input.setAttribute("aria-invalid", "true");
        password.fail(error.message);
        password.input.select();
        password.input.focus();
      } else {
        formError.textContent = errorText(error);
        formError.hidden = false;
      }
      if (error.status === 429 && error.retryAfter) {
        setTimeout(() => { submit.disabled = false; }, error.retryAfter * 1000);
      } else {
        submit.disabled = false;
      }
    }
  });

  const signupHref = invite ? `#/signup?invite=${invite}&next=${encodeURIComponent(next)}` : "#/signup";
  const canSignUp = status.signup === "open" || invite;
  mount(view, "Log in",
    h("div", { class: "auth-page" },
      h("h1", null, "Log in"),
      invite ? h("p", { class: "lede" }, "Log in to accept the invitation to a team.") : "",
      form,
      canSignUp ? h("p", null, "No account yet? ", h("a", { href: signupHref }, "Create an account")) :
        h("p", { class: "muted" }, "New accounts are by invitation: ask a team owner for a link.")));
}
