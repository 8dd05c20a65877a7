// Small DOM helpers shared by the views: element builder, toasts, formatting.

/**
 * Build an element: h("a", {href: "#/", class: "x", onclick: fn}, "text", child).
 * `style` is set through the CSSOM (el.style.cssText), never as a style="" attribute,
 * which the page's Content-Security-Policy (style-src 'self') would refuse.
 * @param {string} tag
 * @param {Record<string, any>|null} [attrs]
 * @param {...any} children
 * @returns {HTMLElement}
 */
export function h(tag, attrs = null, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2), value);
    } else if (key === "class") {
      el.className = value;
    } else if (key === "style") {
      el.style.cssText = value;
    } else if (key === "dataset") {
      Object.assign(el.dataset, value);
    } else if (key === "value" || key === "checked" || key === "disabled" && typeof value === "boolean") {
      el[key] = value;
    } else {
      el.setAttribute(key, value === true ? "" : String(value));
    }
  }
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : String(child));
  }
  return el;
}

/** A custom element `tag` with its properties set, so that it draws them once connected:
 * element("pc-team-usage", { team }). */
export function element(tag, properties, attrs = null) {
  return Object.assign(h(tag, attrs), properties);
}

/** Show a short message; errors stay until dismissed. */
export function toast(message, kind = "info") {
  const box = document.getElementById("toasts");
  const item = h("div", { class: `toast toast-${kind}`, role: kind === "error" ? "alert" : null },
    h("span", null, message),
    h("button", { class: "icon", type: "button", "aria-label": "Dismiss", onclick: () => item.remove() }, "×"));
  box.append(item);
  if (kind !== "error") setTimeout(() => item.remove(), 5000);
}

export function formatBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 ** 2) return `${(n / 1024).toFixed(0)} kB`;
  if (n < 1024 ** 3) return `${(n / 1024 ** 2).toFixed(1)} MB`;
  return `${(n / 1024 ** 3).toFixed(2)} GB`;
}

export function formatDate(iso) {
  if (!iso) return "";
  return new Date(iso).toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

export function formatSeconds(s) {
  return s < 60 ? `${s.toFixed(1)} s` : `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
}

/** Replace the view's content, set the page title and move focus for screen readers. */
export function mount(view, title, ...children) {
  document.title = title ? `${title} · Photocollage` : "Photocollage";
  view.replaceChildren(...children);
  const heading = view.querySelector("h1");
  if (heading) {
    heading.setAttribute("tabindex", "-1");
    heading.focus({ preventScroll: true });
  }
}

export function stateBadge(state) {
  return h("span", { class: `badge badge-${state}` }, state);
}

/** A labelled progress bar (role=progressbar) that can be updated. */
export function progressBar(label) {
  const fill = h("div", { class: "progress-fill" });
  const bar = h("div", {
    class: "progress", role: "progressbar", "aria-label": label,
    "aria-valuemin": "0", "aria-valuemax": "100", "aria-valuenow": "0",
  }, fill);
  bar.set = (percent, text) => {
    const p = Math.max(0, Math.min(100, percent));
    bar.setAttribute("aria-valuenow", String(Math.round(p)));
    if (text) bar.setAttribute("aria-valuetext", text);
    fill.style.width = `${p}%`;
  };
  return bar;
}

/**
 * A labelled form field with its help and an error line the server's refusal can fill:
 * `const f = formField("Email", input); f.el` goes in the form, `f.fail("taken")` marks it.
 * @param {string} label @param {HTMLElement} input (with an id) @param {string} [help]
 */
export function formField(label, input, help) {
  const id = input.id;
  const error = h("p", { class: "field-error", id: `${id}-error`, hidden: true });
  const helpLine = help ? h("p", { class: "field-help", id: `${id}-help` }, help) : "";
  input.setAttribute("aria-describedby", help ? `${id}-help ${id}-error` : `${id}-error`);
  const el = h("div", { class: "form-field" }, h("label", { for: id }, label), input, helpLine, error);
  return {
    el,
    input,
    fail(message) {
      error.textContent = message || "";
      error.hidden = !message;
      if (message) input.setAttribute("aria-invalid", "true");
      else input.removeAttribute("aria-invalid");
    },
  };
}

/** Open a <dialog> as a modal (the page behind is inert), focus its first control, give
 * the focus back to `opener` when it closes, and remove it. */
export function openDialog(dialog, opener) {
  document.body.append(dialog);
  dialog.addEventListener("close", () => {
    dialog.remove();
    if (opener && opener.isConnected) opener.focus();
  }, { once: true });
  dialog.showModal();
  const first = dialog.querySelector("[autofocus], input:not([type=hidden]), select, button:not(.dialog-close)");
  if (first) first.focus();
}

export function roleBadge(role) {
  return h("span", { class: `badge badge-role-${role}` }, role);
}

/** The text to show for an error, with how long to wait when the server said so. */
export function errorText(error) {
  if (error && error.retryAfter) {
    const s = Math.ceil(error.retryAfter);
    return `${error.message} (about ${s < 90 ? `${s} s` : `${Math.ceil(s / 60)} min`})`;
  }
  return (error && error.message) || String(error);
}

/**
 * Ask before something that cannot be undone: a modal <dialog> with the question, an
 * optional detail line and two buttons; resolves true for `confirm` (default "Delete"),
 * false for Cancel or Escape. The focus starts on Cancel and goes back to `opener`.
 * @param {string} question @param {{detail?: string, confirm?: string, opener?: HTMLElement}} [options]
 * @returns {Promise<boolean>}
 */
export function confirmDialog(question, { detail = "", confirm = "Delete", opener = null } = {}) {
  return new Promise((resolve) => {
    let answer = false;
    const no = h("button", { type: "button", class: "ghost", autofocus: true, onclick: () => dialog.close() }, "Cancel");
    const yes = h("button", { type: "button", class: "danger", onclick: () => { answer = true; dialog.close(); } }, confirm);
    const dialog = h("dialog", { class: "dialog confirm-dialog", "aria-labelledby": "confirm-question" },
      h("h2", { id: "confirm-question" }, question),
      detail ? h("p", { class: "muted" }, detail) : "",
      h("div", { class: "dialog-foot" }, no, yes));
    dialog.addEventListener("close", () => resolve(answer), { once: true });
    openDialog(dialog, opener || document.activeElement);
  });
}
