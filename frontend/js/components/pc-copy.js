// <pc-copy value="..." label="Invite link">: a read-only field showing a value in full (a
// link, a token) with a Copy button; "Copied" is announced through a polite live region.
// Falls back to selecting the text and execCommand("copy") where the Clipboard API is refused.
import { h } from "../ui.js";

let counter = 0;

class PcCopy extends HTMLElement {
  static get observedAttributes() { return ["value"]; }

  connectedCallback() {
    if (this.input) return;
    counter += 1;
    const id = `copy-field-${counter}`;
    const label = this.getAttribute("label") || "Value";
    this.input = h("input", { id, type: "text", readonly: true, class: "copy-value", spellcheck: "false",
      autocomplete: "off", value: this.getAttribute("value") || "" });
    this.input.addEventListener("focus", () => this.input.select());
    this.status = h("span", { class: "copy-status muted small", role: "status" });
    const button = h("button", { type: "button", class: "primary copy-button", "aria-label": `Copy ${label.toLowerCase()}`,
      onclick: () => this.copy() }, "Copy");
    this.replaceChildren(h("label", { for: id, class: "copy-label" }, label),
      h("div", { class: "copy-row" }, this.input, button), this.status);
  }

  attributeChangedCallback(_name, _old, value) {
    if (this.input) this.input.value = value || "";
  }

  get value() { return this.input ? this.input.value : this.getAttribute("value") || ""; }

  set value(value) { this.setAttribute("value", value); }

  async copy() {
    let ok = false;
    try {
      await navigator.clipboard.writeText(this.value);
      ok = true;
    } catch {
      this.input.focus();
      this.input.select();
      try { ok = document.execCommand("copy"); } catch { ok = false; }
    }
    this.status.textContent = ok ? "Copied" : "Select the text and copy it (Ctrl+C)";
    this.dispatchEvent(new CustomEvent("pc-copied", { detail: { ok } }));
    clearTimeout(this.timer);
    this.timer = setTimeout(() => { this.status.textContent = ""; }, 4000);
  }
}

customElements.define("pc-copy", PcCopy);
