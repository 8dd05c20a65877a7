// <pc-compare before="url" after="url" label="..."> : a before/after slider over two images.
// The handle is a real range input, so keyboard and screen readers work without extra code.
class PcCompare extends HTMLElement {
  static get observedAttributes() { return ["before", "after"]; }

  connectedCallback() {
    if (this.shadowRoot) return;
    const root = this.attachShadow({ mode: "open" });
    root.innerHTML = `
      <style>
        :host { display: block; position: relative; user-select: none; --split: 50%; }
        .frame { position: relative; line-height: 0; }
        img { width: 100%; height: auto; display: block; }
        .after { position: absolute; inset: 0; clip-path: inset(0 0 0 var(--split)); }
        .line { position: absolute; top: 0; bottom: 0; left: var(--split); width: 2px;
                background: var(--accent, #e8a33d); box-shadow: 0 0 6px #0008; pointer-events: none; }
        input { position: absolute; inset: 0; width: 100%; height: 100%; margin: 0; opacity: 0; cursor: ew-resize; }
        input:focus-visible + .line { outline: 3px solid var(--focus, #7cc4ff); }
        .tag { position: absolute; top: 8px; padding: 2px 8px; border-radius: 4px; font: 12px/1.6 system-ui, sans-serif;
               background: #000a; color: #fff; pointer-events: none; }
        .tag.l { left: 8px; } .tag.r { right: 8px; }
      </style>
      <div class="frame">
        <img class="before" alt="">
        <img class="after" alt="">
        <input type="range" min="0" max="100" value="50" step="1">
        <div class="line"></div>
        <span class="tag l">Target</span><span class="tag r">Collage</span>
      </div>`;
    const input = root.querySelector("input");
    input.setAttribute("aria-label", this.getAttribute("label") || "Before and after: move to compare the target with the collage");
    input.addEventListener("input", () => this.style.setProperty("--split", `${input.value}%`));
    this.update();
  }

  attributeChangedCallback() { this.update(); }

  update() {
    if (!this.shadowRoot) return;
    const [before, after] = this.shadowRoot.querySelectorAll("img");
    before.src = this.getAttribute("before") || "";
    before.alt = "The target image";
    after.src = this.getAttribute("after") || "";
    after.alt = "The photocollage";
  }
}
customElements.define("pc-compare", PcCompare);
