// <pc-param-fields>: "Advanced parameters" of a new collage: a number field for every
// engine parameter of GET /params/schema, in its group, with its label (the API name and
// description as tooltip), its sentence and range, the value in force and where it comes
// from, a Reset and its error. An empty field takes the preset's value (its placeholder).
// Set `schema`, `preset` and `values` (the parameters to start from, or {}) before it is
// connected; setting `preset` later updates the placeholders. check() marks the fields and
// says whether all are valid, `params` are the values typed in, refuse(name, message) shows
// the server's refusal at its field. A bubbling "pc-params-changed" follows each edit.
import { h } from "../ui.js";
import { inForce, labelOf, tooltipOf } from "../settings.js";

const GROUP_TITLES = {
  output: "Output", features: "Target features", tiling: "Tiles", matching: "Matching", refinement: "Refinement",
  compositing: "Seams and blending", postprocess: "Colour correction",
};

/** Why ``raw`` is not a valid value of property ``spec`` (or null). */
export function problem(name, spec, raw) {
  if (raw === "") return null; // the preset's value
  const value = Number(raw);
  if (!Number.isFinite(value)) return `${name} must be a number`;
  if (spec.type === "integer" && !Number.isInteger(value)) return `${name} must be a whole number`;
  if (value < spec.minimum || value > spec.maximum) {
    return `${name} must be between ${spec.minimum} and ${spec.maximum}`;
  }
  return null;
}

class PcParamFields extends HTMLElement {
  constructor() {
    super();
    this.current = "balanced";
    this.values = {};
  }

  get preset() { return this.current; }

  set preset(preset) {
    this.current = preset;
    for (const field of (this.fields || new Map()).values()) field.input.placeholder = String(this.presetValue(field.name));
  }

  presetValue(name) { return this.schema["x-presets"][this.current][name]; }

  connectedCallback() {
    if (this.fields) return;
    this.fields = new Map();
    const groups = new Map();
    for (const [name, spec] of Object.entries(this.schema.properties)) {
      const field = this.field(name, spec);
      this.fields.set(name, field);
      const group = spec["x-group"] || "other";
      if (!groups.has(group)) groups.set(group, []);
      groups.get(group).push(field.el);
    }
    this.changedCount = h("span", { class: "changed-count" });
    this.details = h("details", { class: "advanced" }, h("summary", null, "Advanced parameters", this.changedCount),
      h("p", { class: "muted" }, "Empty fields take the preset's value (shown greyed). Hover a name to see what the API calls it."),
      ...[...groups].map(([group, items]) => h("fieldset", null, h("legend", null, GROUP_TITLES[group] || group), ...items)));
    this.replaceChildren(this.details);
  }

  /** One parameter's field: { name, spec, input, error, label, source, reset, el }. */
  field(name, spec) {
    const id = `param-${name}`;
    const changed = () => this.dispatchEvent(new CustomEvent("pc-params-changed", { bubbles: true }));
    const input = h("input", { type: "number", id, name, inputmode: spec.type === "integer" ? "numeric" : "decimal",
      step: spec.type === "integer" ? "1" : "any", min: String(spec.minimum), max: String(spec.maximum),
      placeholder: String(this.presetValue(name)), "aria-describedby": `${id}-help ${id}-error`, oninput: changed });
    if (this.values[name] !== undefined && this.values[name] !== this.presetValue(name)) input.value = String(this.values[name]);
    const error = h("p", { class: "field-error", id: `${id}-error`, role: "alert", hidden: true });
    const label = labelOf(name, spec);
    const source = h("span", { class: "in-force", id: `${id}-source` });
    const reset = h("button", { type: "button", class: "link reset", hidden: true,
      "aria-label": `${label}: back to the preset's value`, onclick: () => { input.value = ""; changed(); input.focus(); } }, "Reset");
    const el = h("div", { class: "field", dataset: { param: name } },
      h("div", { class: "field-head" }, h("label", { for: id, title: tooltipOf(name, spec) }, label), reset),
      input,
      h("p", { class: "field-help", id: `${id}-help` }, spec["x-help"] || spec.description, " ",
        source, " ", h("span", { class: "muted" }, `Range ${spec.minimum} – ${spec.maximum}.`)),
      error);
    return { name, spec, input, error, label, source, reset, el };
  }

  /** Mark each field (its error, the value in force, Reset) and count the changed ones;
   * true if every value is valid. */
  check() {
    let ok = true;
    for (const field of this.fields.values()) {
      const raw = field.input.value.trim();
      const message = problem(field.label, field.spec, raw);
      field.error.hidden = !message;
      field.error.textContent = message || "";
      field.input.setAttribute("aria-invalid", message ? "true" : "false");
      if (message) ok = false;
      const now = inForce(field.spec, this.current, this.presetValue(field.name), raw, !message);
      field.source.textContent = now.text;
      field.source.dataset.source = now.source;
      field.el.classList.toggle("changed", now.source === "changed");
      field.reset.hidden = raw === "";
    }
    const changed = [...this.fields.values()].filter((f) => f.el.classList.contains("changed")).length;
    this.changedCount.textContent = changed ? ` · ${changed} changed` : "";
    return ok;
  }

  /** The values typed in (the others are the preset's), by parameter name. */
  get params() {
    const params = {};
    for (const field of this.fields.values()) {
      const raw = field.input.value.trim();
      if (raw !== "") params[field.name] = Number(raw);
    }
    return params;
  }

  /** Show the server's refusal of parameter `name` at its field (opened and focused). */
  refuse(name, message) {
    const field = name && this.fields.get(name);
    if (!field) return;
    this.details.open = true;
    field.error.textContent = message;
    field.error.hidden = false;
    field.input.setAttribute("aria-invalid", "true");
    field.input.focus();
  }
}

customElements.define("pc-param-fields", PcParamFields);
