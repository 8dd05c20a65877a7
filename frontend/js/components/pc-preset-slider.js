// <pc-preset-slider preset="balanced">: the preset on a slider from recognisable photos to
// likeness to the target, its stops named under it (a click on a name moves the slider
// there) and a sentence on the chosen one. `preset` is the chosen one; a bubbling
// "pc-preset-changed" follows each change. Its label, slider and sentence are laid out as
// items of the card it is in (display: contents).
import { h } from "../ui.js";
import { PRESETS, presetName } from "../settings.js";

const PRESET_TEXT = {
  discernible: "Few, large tiles: every photo easy to recognise",
  balanced: "A balance of likeness and recognisable photos",
  accurate: "More, smaller tiles: the target reads best",
};

class PcPresetSlider extends HTMLElement {
  connectedCallback() {
    if (this.slider) return;
    this.preset = this.getAttribute("preset") || "balanced";
    this.slider = h("input", { type: "range", id: "preset-slider", min: "0", max: String(PRESETS.length - 1), step: "1",
      value: String(PRESETS.indexOf(this.preset)), "aria-describedby": "preset-text", oninput: () => this.moved() });
    this.text = h("p", { id: "preset-text", class: "muted" });
    this.stops = h("div", { class: "slider-stops", "aria-hidden": "true" },
      ...PRESETS.map((name, i) => h("span", { class: "slider-stop", dataset: { preset: name }, onclick: () => {
        this.slider.value = String(i);
        this.slider.dispatchEvent(new Event("input"));
      } }, presetName(name))));
    this.replaceChildren(h("label", { for: "preset-slider" }, "Recognisable photos ↔ likeness to the target"),
      h("div", { class: "slider-row" }, h("span", null, "Photos"), h("div", { class: "slider-track" }, this.slider, this.stops),
        h("span", null, "Likeness")),
      this.text);
    this.show();
  }

  moved() {
    this.preset = PRESETS[Number(this.slider.value)];
    this.show();
    this.dispatchEvent(new CustomEvent("pc-preset-changed", { bubbles: true }));
  }

  show() {
    this.slider.setAttribute("aria-valuetext", presetName(this.preset));
    this.text.textContent = PRESET_TEXT[this.preset];
    for (const stop of this.stops.children) stop.classList.toggle("current", stop.dataset.preset === this.preset);
  }
}

customElements.define("pc-preset-slider", PcPresetSlider);
