// <pc-zoom> : zoom and pan its content (wheel, pinch, drag, +/- and arrow keys, buttons).
// Emits "pc-point" events with the content coordinates (fractions 0..1) under the pointer.
class PcZoom extends HTMLElement {
  connectedCallback() {
    if (this._ready) return;
    this._ready = true;
    this.scale = 1;
    this.x = 0;
    this.y = 0;
    this.tabIndex = 0;
    this.setAttribute("role", "group");
    if (!this.hasAttribute("aria-label")) this.setAttribute("aria-label", "Zoomable image: + and - zoom, arrow keys pan, 0 resets");
    this.stage = document.createElement("div");
    this.stage.className = "zoom-stage";
    this.stage.append(...this.childNodes);
    const bar = document.createElement("div");
    bar.className = "zoom-bar";
    for (const [label, text, action] of [["Zoom in", "+", () => this.zoomBy(1.5)], ["Zoom out", "−", () => this.zoomBy(1 / 1.5)], ["Reset zoom", "1:1", () => this.reset()]]) {
      const button = document.createElement("button");
      button.type = "button";
      button.textContent = text;
      button.setAttribute("aria-label", label);
      button.addEventListener("click", action);
      bar.append(button);
    }
    this.append(this.stage, bar);
    this.pointers = new Map();
    this.addEventListener("wheel", (e) => { e.preventDefault(); this.zoomBy(e.deltaY < 0 ? 1.2 : 1 / 1.2, e); }, { passive: false });
    this.addEventListener("pointerdown", (e) => {
      if (e.target.closest(".zoom-bar")) return;
      this.setPointerCapture(e.pointerId);
      this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY, startX: e.clientX, startY: e.clientY });
    });
    this.addEventListener("pointermove", (e) => this.move(e));
    const end = (e) => {
      const p = this.pointers.get(e.pointerId);
      this.pointers.delete(e.pointerId);
      if (p && Math.hypot(e.clientX - p.startX, e.clientY - p.startY) < 5) this.point(e, "tap");
    };
    this.addEventListener("pointerup", end);
    this.addEventListener("pointercancel", (e) => this.pointers.delete(e.pointerId));
    this.addEventListener("keydown", (e) => this.key(e));
  }

  key(e) {
    const step = 40;
    const actions = {
      "+": () => this.zoomBy(1.5), "=": () => this.zoomBy(1.5), "-": () => this.zoomBy(1 / 1.5), "0": () => this.reset(),
      ArrowLeft: () => this.pan(step, 0), ArrowRight: () => this.pan(-step, 0),
      ArrowUp: () => this.pan(0, step), ArrowDown: () => this.pan(0, -step),
      Enter: () => this.dispatchPoint(0.5, 0.5, "tap"),
    };
    if (actions[e.key]) { e.preventDefault(); actions[e.key](); }
  }

  move(e) {
    const pts = [...this.pointers.values()];
    if (this.pointers.has(e.pointerId)) {
      const p = this.pointers.get(e.pointerId);
      if (pts.length === 2) {
        const other = pts.find((q) => q !== p);
        const before = Math.hypot(p.x - other.x, p.y - other.y);
        const after = Math.hypot(e.clientX - other.x, e.clientY - other.y);
        if (before > 0) this.zoomBy(after / before);
      } else {
        this.pan(e.clientX - p.x, e.clientY - p.y);
      }
      p.x = e.clientX;
      p.y = e.clientY;
      return;
    }
    this.point(e, "hover");
  }

  point(e, kind) {
    const rect = this.stage.getBoundingClientRect();
    this.dispatchPoint((e.clientX - rect.left) / rect.width, (e.clientY - rect.top) / rect.height, kind);
  }

  dispatchPoint(fx, fy, kind) {
    if (fx < 0 || fy < 0 || fx > 1 || fy > 1) return;
    if (kind === "tap" && fx === 0.5 && fy === 0.5) {
      // keyboard: the point at the centre of the visible part
      const rect = this.getBoundingClientRect();
      const stage = this.stage.getBoundingClientRect();
      fx = (rect.left + rect.width / 2 - stage.left) / stage.width;
      fy = (rect.top + rect.height / 2 - stage.top) / stage.height;
    }
    this.dispatchEvent(new CustomEvent("pc-point", { detail: { x: fx, y: fy, kind } }));
  }

  zoomBy(factor, e) {
    const next = Math.max(1, Math.min(12, this.scale * factor));
    const rect = this.getBoundingClientRect();
    const cx = e ? e.clientX - rect.left : rect.width / 2;
    const cy = e ? e.clientY - rect.top : rect.height / 2;
    this.x = cx - (cx - this.x) * (next / this.scale);
    this.y = cy - (cy - this.y) * (next / this.scale);
    this.scale = next;
    this.apply();
  }

  pan(dx, dy) { this.x += dx; this.y += dy; this.apply(); }

  reset() { this.scale = 1; this.x = 0; this.y = 0; this.apply(); }

  apply() {
    const rect = this.getBoundingClientRect();
    const w = rect.width * this.scale;
    const h = this.stage.offsetHeight * this.scale;
    this.x = Math.min(0, Math.max(rect.width - w, this.x));
    this.y = Math.min(0, Math.max(rect.height - h, this.y));
    if (this.scale === 1) { this.x = 0; this.y = 0; }
    this.stage.style.transform = `translate(${this.x}px, ${this.y}px) scale(${this.scale})`;
  }
}
customElements.define("pc-zoom", PcZoom);
