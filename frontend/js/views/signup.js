// Sign up: name, e-mail, password (at least 10 characters). On a fresh install the first
// visitor lands here to create the administrator account. An invite token (?invite=) lets
// someone in where sign-up is by invitation, and joins them to the inviting team.
import { api } from "../api.js";
import { authStatus, session, setWorkspace, signedIn } from "../session.js";
import { errorText, formField, h, mount, toast } from "../ui.js";
import { safeNext } from "./login.js";

const MIN_PASSWORD = 10;

export async function render(view, _match, query) {
  const next = safeNext(query.get("next"));
  const invite = query.get("invite");
  if (session.user) {
    location.hash = next;
    return;
  }
  const status = await authStatus(true);
  const first = !status.has_users;
  const title = first ? "Create the administrator account" : "Create an account";

  if (!first && status.signup !== "open" && !invite) {
    mount(view, title, h("div", { class: "auth-page" }, h("h1", null, title),
      h("p", { class: "lede" }, "New accounts are by invitation: ask a team owner for an invite link, then open it."),
      h("p", null, "Have an account? ", h("a", { href: "#/login" }, "Log in"))));
    return;
  }

  const name = formField("Your name", h("input", { id: "signup-name", name: "name", autocomplete: "name",
    required: true, maxlength: "200" }));
  const email = formField("E-mail", h("input", { id: "signup-email", name: "email", type: "email",
    autocomplete: "email", inputmode: "email", required: true }));
  const password = formField("Password", h("input", { id: "signup-password", name: "password",
    type: "password", autocomplete: "new-password", required: true, minlength: String(MIN_PASSWORD) }),
  `At least ${MIN_PASSWORD} characters, not your e-mail address or name, not a common password.`);
  const fields = { name, email, password };
  const formError = h("p", { class: "form-error", id: "signup-error", role: "alert", hidden: true });
  const submit = h("button", { type: "submit", class: "primary big" }, first ? "Create the administrator account" : "Create the account");
  const form = h("form", { class: "auth-form panel", novalidate: true },
    name.el, email.el, password.el, formError, submit);

  function check() {
    for (const f of Object.values(fields)) f.fail(null);
    if (!email.input.value.trim()) return [email, "enter your e-mail address"];
    if (!email.input.validity.valid) return [email, "enter a valid e-mail address"];
    if (password.input.value.trim().length < MIN_PASSWORD) return [password, `the password needs at least ${MIN_PASSWORD} characters (spaces at the start and end do not count)`];
    return null;
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    formError.hidden = true;
    const problem = check();
    if (problem) {
      problem[0].fail(problem[1]);
      problem[0].input.focus();
      return;
    }
    submit.disabled = true;
    try {
      const answer = await api("/auth/signup", { method: "POST", json: {
        email: email.input.value.trim(), password: password.input.value, name: name.input.value.trim(),
        ...(invite ? { invite } : {}) } });
      await signedIn(answer);
      if (invite && session.teams.length) {
        // signing up with an invite joins its team at once
        const joined = session.teams[0];
        setWorkspace(joined.id);
        toast(`Welcome: you joined ${joined.name} as ${joined.role}`);
        location.hash = `#/teams/${joined.id}`;
      } else {
        toast(first ? "Welcome: you administer this Photocollage" : "Welcome to Photocollage");
        location.hash = next;
      }
    } catch (error) {
      const field = fields[error.details && error.details.field];
      if (field) {
        field.fail(error.message);
        field.input.focus();
      } else {
        formError.textContent = errorText(error);
        formError.hidden = false;
      }
      submit.disabled = false;
    }
  });

  mount(view, title,
    h("div", { class: "auth-page" },
      h("h1", null, title),
      first ? h("p", { class: "lede" }, "This Photocollage is new: the first account administers it and owns what is already here.")
        : invite ? h("p", { class: "lede" }, "Create your account to join the team that invited you.") : "",
      form,
      first ? "" : h("p", null, "Have an account? ",
        h("a", { href: `#/login${query.get("next") ? `?next=${encodeURIComponent(next)}` : ""}` }, "Log in"))));
}
