// <pc-error-legend>: what the colours of a pass's error map and its "tiles to refine" view
// mean. The error map (worker/engine/visualise.error_heatmap) is the inferno colour scale,
// black for no error up to pale yellow for this pass's largest (its brightest 0.5% saturate);
// the tiles to refine are outlined in orange over the collage, the rest dimmed. `last`: the
// pass had no next one (nothing is redone after it).
import { h } from "../ui.js";
import { useWaitingStyle } from "./waiting-style.js";

class PcErrorLegend extends HTMLElement {
  connectedCallback() {
    if (this.built) return;
    this.built = true;
    useWaitingStyle();
    this.classList.add("error-legend");
    this.replaceChildren(
      h("div", { class: "legend-row", dataset: { for: "error" } },
        h("span", { class: "legend-end" }, "Low error"),
        h("span", { class: "legend-scale", role: "img", "aria-label": "Colour scale from black (low error) through purple, red and orange to pale yellow (high error)" }),
        h("span", { class: "legend-end" }, "High error")),
      h("p", { class: "legend-note muted small", dataset: { for: "error" } },
        "Bright is where this pass differs most from the target (its own scale: its worst spots are the brightest). ",
        this.hasAttribute("last") ? "This was the last pass: the colour correction follows."
          : "The next pass redoes the tiles with the most error."),
      h("p", { class: "legend-note muted small", dataset: { for: "tiles" } },
        h("span", { class: "legend-swatch legend-outline", "aria-hidden": "true" }),
        " Outlined in orange: the tiles the next pass redoes. ",
        h("span", { class: "legend-swatch legend-dim", "aria-hidden": "true" }),
        " Dimmed: tiles it keeps."));
    this.show(this.view || this.getAttribute("view") || "error");
  }

  /** Show the part for `view` ("error" or "tiles"); hidden for the collage itself. */
  show(view) {
    this.view = view;
    this.hidden = view !== "error" && view !== "tiles";
    for (const part of this.querySelectorAll("[data-for]")) part.hidden = part.dataset.for !== view;
  }
}

customElements.define("pc-error-legend", PcErrorLegend);
