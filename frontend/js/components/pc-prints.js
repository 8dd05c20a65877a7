// <pc-prints prints="/collages/{id}/prints" collage="{id}"> : print renders people can take
// to a printer. The size in pixels (the server's list) or as a physical length in cm or
// inches at 150 or 300 dpi; PNG, JPEG (with its quality) or TIFF, with the DPI written.
// Before rendering it says whether the size enlarges a tile's photo more than 2x (the
// server's `sharp_size`). "Render for print" queues a render job (POST); every render of
// the collage is listed, also after a reload, with its progress while it runs, then a link
// to save it and, when it enlarges its photos more than 2x, by how much. A GET never starts
// a render.
import { api } from "../api.js";
import { h } from "../ui.js";

const FORMATS = [["png", "PNG"], ["jpeg", "JPEG"], ["tiff", "TIFF"]];
const POLL_MS = 1500;

/** "591 px JPEG, 300 dpi" */
export function printLabel(item) {
  const format = (FORMATS.find(([key]) => key === item.format) || [item.format, item.format.toUpperCase()])[1];
  return `${item.size} px ${format}${item.dpi ? `, ${item.dpi} dpi` : ""}`;
}

/** What enlarging the photos does to the print, or "" when none is enlarged more than 2x. */
export function upscaleNote(item) {
  if (!item.upscaled_tiles) return "";
  const tiles = item.upscaled_tiles === 1 ? "1 tile's photo is" : `${item.upscaled_tiles} tiles' photos are`;
  return `${tiles} enlarged more than 2× (up to ${item.upscale.toFixed(1)}×): they will print soft; a smaller print or larger photos keep them sharp`;
}

class PcPrints extends HTMLElement {
  connectedCallback() {
    if (this.form) return;
    const url = this.getAttribute("prints");
    this.size = h("select", { id: "print-size", "aria-label": "Print size (long side)" });
    this.unit = h("select", { id: "print-unit", "aria-label": "Size in" },
      h("option", { value: "px" }, "pixels"), h("option", { value: "cm" }, "cm"), h("option", { value: "in" }, "inches"));
    this.length = h("input", { id: "print-length", type: "number", min: "1", step: "any", value: "50", "aria-label": "Long side (length)", hidden: true });
    this.dpi = h("select", { id: "print-dpi", "aria-label": "Resolution" },
      h("option", { value: "" }, "no dpi"), h("option", { value: "150" }, "150 dpi"), h("option", { value: "300" }, "300 dpi"));
    this.format = h("select", { id: "print-format", "aria-label": "File format" },
      ...FORMATS.map(([value, text]) => h("option", { value }, text)));
    this.quality = h("input", { id: "print-quality", type: "number", min: "1", max: "100", value: "90", "aria-label": "JPEG quality", hidden: true });
    this.status = h("span", { class: "muted small", role: "status" });
    this.sharpness = h("p", { class: "muted small sharpness", "aria-live": "polite" });
    this.files = h("ul", { class: "print-files", "aria-label": "Print renders" });
    this.button = h("button", { type: "button", class: "ghost", disabled: true }, "Render for print");
    for (const field of [this.unit, this.format, this.size, this.length, this.dpi]) {
      field.addEventListener(field === this.length ? "input" : "change", () => this.showFields());
    }
    this.button.addEventListener("click", () => this.request(url));
    this.form = h("span", { class: "print" }, this.unit, this.size, this.length, this.dpi, this.format, this.quality, this.button, this.status);
    this.append(this.form, this.sharpness, this.files);
    this.showFields();
    this.load(url);
  }

  showFields() {
    const physical = this.unit.value !== "px";
    this.size.hidden = physical;
    this.length.hidden = !physical;
    this.dpi.options[0].hidden = physical;
    if (physical && !this.dpi.value) this.dpi.value = "300";
    this.quality.hidden = this.format.value !== "jpeg";
    this.sayHowSharp();
  }

  /** The long side (px) the form asks for. */
  pixels() {
    if (this.unit.value === "px") return Number(this.size.value);
    const inches = Number(this.length.value) / (this.unit.value === "cm" ? 2.54 : 1);
    return Math.round(inches * Number(this.dpi.value || 0));
  }

  /** Whether the size asked for enlarges a tile's original photo more than 2x. */
  sayHowSharp() {
    const px = this.pixels();
    if (!this.sharp || !px) { this.sharpness.textContent = ""; return; }
    this.sharpness.textContent = px > this.sharp
      ? `At ${px} px some photos are enlarged more than 2× and print soft (sharp up to ${this.sharp} px).`
      : `At ${px} px every photo is enlarged at most 2× (sharp up to ${this.sharp} px).`;
  }

  async load(url) {
    try {
      const list = await api(url);
      this.size.replaceChildren(...list.sizes.map((s) => h("option", { value: String(s), selected: s === 8000 }, `${s} px`)));
      this.button.disabled = list.sizes.length === 0;
      this.sharp = list.sharp_size;
      this.sayHowSharp();
      for (const item of list.items) this.show(item);
      const running = list.items.filter((p) => p.format !== "dzi" && ["queued", "running"].includes(p.state));
      for (const item of running) this.follow(url, item);
    } catch (error) {
      this.status.textContent = error.message;
    }
  }

  body() {
    const body = { format: this.format.value };
    if (this.unit.value === "px") body.size = Number(this.size.value);
    else Object.assign(body, { length: Number(this.length.value), unit: this.unit.value });
    if (this.dpi.value) body.dpi = Number(this.dpi.value);
    if (body.format === "jpeg") body.quality = Number(this.quality.value);
    return body;
  }

  async request(url) {
    this.button.disabled = true;
    this.status.textContent = "Queued…";
    try {
      const item = await api(url, { method: "POST", json: this.body() });
      const done = await this.follow(url, item);
      this.status.textContent = `${printLabel(done)} print ready`;
      this.files.querySelector(`[data-print="${done.id}"] a`)?.focus();
    } catch (error) {
      this.status.textContent = error.message;
    } finally {
      this.button.disabled = false;
    }
  }

  /** Poll the render until it has finished; its last state (throws if it failed). */
  async follow(url, item) {
    this.show(item);
    while (item.state === "queued" || item.state === "running") {
      await new Promise((r) => setTimeout(r, POLL_MS));
      if (!this.isConnected) return item;
      const list = await api(url);
      item = list.items.find((p) => p.id === item.id) || item;
      this.show(item);
    }
    if (item.state !== "succeeded") throw new Error(item.error || `the print render ${item.state}`);
    return item;
  }

  /** The render's line in the list (the pyramid is the viewer's, not a download). */
  show(item) {
    if (item.format === "dzi") return;
    let line = this.files.querySelector(`[data-print="${item.id}"]`);
    if (!line) {
      line = h("li", { dataset: { print: item.id } });
      this.files.append(line);
    }
    if (item.state === "succeeded") {
      const label = printLabel(item);
      const extension = { png: "png", jpeg: "jpg", tiff: "tif" }[item.format];
      const note = upscaleNote(item);
      line.replaceChildren(h("a", { href: item.urls.file, download: `collage-${this.getAttribute("collage")}-${item.size}.${extension}`, class: "button ghost" },
        item.format === "png" && !item.dpi ? `Save ${item.size} px PNG` : `Save ${label}`),
        note ? h("span", { class: "muted small upscale-note" }, note) : "");
    } else {
      const what = item.state === "running" ? `rendering… ${Math.round(item.percent)}%` : item.state;
      line.replaceChildren(h("span", { class: "muted small" }, `${printLabel(item)}: ${what}${item.error ? ` (${item.error})` : ""}`));
    }
  }
}
customElements.define("pc-prints", PcPrints);
