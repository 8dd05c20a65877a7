// <pc-compare before="url" after="url" label="..."> : a before/after slider over two images.
// The handle is a real range input, so keyboard and screen readers work without extra code.
class PcCompare extends HTMLElement {
  static get observedAttributes() { return ["before", "after"]; }

  connectedCallback() {
    if (this.shadowRoot) return;
    const root = this.attachShadow({ mode: "open" });
    root.innerHTML = `
      <link rel="stylesheet" href="/css/pc-compare.css">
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
