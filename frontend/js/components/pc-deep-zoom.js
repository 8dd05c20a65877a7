// <pc-deep-zoom image="url" before="url" width="W" height="H" [dzi="url"]> : the collage in OpenSeadragon
// (vendored in /vendor/openseadragon/, BSD licence). It opens on the working-size image at
// once; set `dzi` to the print render's Deep Zoom pyramid and it switches to it as soon as
// the pyramid's first view has loaded, keeping where one is looking. A child with class
// "tile-outline" (an SVG in W x H image pixels) is laid over the image, so it follows every
// zoom level.
// Wheel, drag, pinch, double-tap; + and - zoom, arrow keys pan, 0 resets, Enter picks the
// tile in the middle; buttons for zoom, reset and full screen; a before/after slider shows the
// target (`before`) left of the split at any zoom.
// Emits "pc-point" events with the image coordinates (fractions 0..1) under the pointer
// ({x, y, kind: "hover" | "tap"}) and "pc-deep" once the pyramid shows.
// `data-view` is "image" or "deep"; `viewer` is the OpenSeadragon viewer.

const LIBRARY = "/vendor/openseadragon/openseadragon.min.js";
let loading = null;

/** OpenSeadragon, loaded once by a classic script (it is not an ES module). */
function openSeadragon() {
  if (window.OpenSeadragon) return Promise.resolve(window.OpenSeadragon);
  loading ??= new Promise((resolve, reject) => {
    const script = document.createElement("script");
    script.src = LIBRARY;
    script.onload = () => resolve(window.OpenSeadragon);
    script.onerror = () => reject(new Error("the deep-zoom viewer could not be loaded"));
    document.head.append(script);
  });
  return loading;
}

class PcDeepZoom extends HTMLElement {
  static get observedAttributes() { return ["dzi"]; }

  async connectedCallback() {
    if (this._ready) return;
    this._ready = true;
    this.dataset.view = "image";
    this.setAttribute("role", "group");
    this.outline = this.querySelector(".tile-outline");
    this.style.aspectRatio = `${this.getAttribute("width")} / ${this.getAttribute("height")}`;
    this.stage = document.createElement("div");
    this.stage.className = "deep-zoom-stage";
    this.append(this.stage, this.toolbar());
    const OSD = await openSeadragon();
    this.OSD = OSD;
    const width = Number(this.getAttribute("width"));
    this.aspect = Number(this.getAttribute("height")) / width;
    this.viewer = OSD({
      element: this.stage,
      prefixUrl: "/vendor/openseadragon/images/",
      tileSources: this.getAttribute("dzi") || { type: "image", url: this.getAttribute("image"), buildPyramid: false },
      drawer: "canvas",
      showNavigationControl: false,
      visibilityRatio: 1,
      constrainDuringPan: true,
      maxZoomPixelRatio: 4,
      gestureSettingsMouse: { clickToZoom: false },
      gestureSettingsTouch: { clickToZoom: false, dblClickToZoom: true },
    });
    this.viewer.canvas.setAttribute("aria-label", this.getAttribute("aria-label") || "The collage");
    if (this.outline) {
      this.outline.classList.add("deep-zoom-outline");
      this.viewer.addOverlay({ element: this.outline, location: new OSD.Rect(0, 0, 1, this.aspect) });
    }
    new OSD.MouseTracker({ element: this.viewer.canvas, moveHandler: (e) => this.point(e.position, "hover") });
    this.viewer.addHandler("canvas-click", (e) => { if (e.quick) this.point(e.position, "tap"); });
    this.addEventListener("keydown", (e) => {
      if (e.key !== "Enter" || e.target.closest("button")) return;
      e.preventDefault();
      const centre = this.viewer.viewport.getCenter(true);
      this.emit(centre.x, centre.y / this.aspect, "tap");
    });
    // once the pyramid shows, the working image has no place in the view (it may open late)
    this.viewer.world.addHandler("add-item", ({ item }) => {
      if (this.deep && !item.source.tilesUrl && !this.addingBefore) this.viewer.world.removeItem(item);  // DZI sources have tilesUrl
    });
    this.opened = true;
    if (this.getAttribute("dzi")) this.viewer.addOnceHandler("open", () => this.shown(this.viewer.world.getItemAt(0), this.getAttribute("dzi")));
  }

  attributeChangedCallback(_name, before, after) {
    if (this.opened && after && after !== before) this.showPyramid(after);
  }

  toolbar() {
    const bar = document.createElement("div");
    bar.className = "zoom-bar";
    const zoom = (factor) => { this.viewer.viewport.zoomBy(factor); this.viewer.viewport.applyConstraints(); };
    for (const [label, text, action] of [
      ["Zoom in", "+", () => zoom(1.5)], ["Zoom out", "−", () => zoom(1 / 1.5)],
      ["Reset zoom", "1:1", () => this.viewer.viewport.goHome()],
      ["Full screen", "Full screen", () => this.toggleFullScreen()]]) {
      const button = document.createElement("button");
      button.type = "button";
      button.textContent = text;
      button.setAttribute("aria-label", label);
      button.addEventListener("click", () => { if (this.viewer) action(); });
      bar.append(button);
    }
    if (this.getAttribute("before")) {
      const split = document.createElement("input");
      Object.assign(split, { type: "range", min: "0", max: "100", value: "0", className: "compare-range" });
      split.setAttribute("aria-label", "Before and after: move right to show the target left of the line");
      split.addEventListener("input", () => { if (this.viewer) this.setSplit(Number(split.value) / 100); });
      bar.prepend(split);
    }
    return bar;
  }

  /** Show the target left of `fraction` of the width (0: the collage only). */
  setSplit(fraction) {
    this.split = fraction;
    if (fraction > 0 && !this.beforeItem && !this.addingBefore) {
      this.addingBefore = true;
      this.viewer.addTiledImage({
        tileSource: { type: "image", url: this.getAttribute("before"), buildPyramid: false },
        index: 0, x: 0, y: 0, width: 1,
        success: ({ item }) => { this.beforeItem = item; this.addingBefore = false; this.applySplit(); },
        error: () => { this.addingBefore = false; },
      });
    }
    this.applySplit();
  }

  applySplit() {
    const world = this.viewer.world;
    for (let i = 0; i < world.getItemCount(); i += 1) {
      const item = world.getItemAt(i);
      if (item === this.beforeItem) { item.setOpacity(this.split > 0 ? 1 : 0); continue; }
      const { x: width, y: height } = item.source.dimensions;
      item.setClip(this.split > 0 ? new this.OSD.Rect(this.split * width, 0, width * (1 - this.split), height) : null);
    }
  }

  toggleFullScreen() {
    if (document.fullscreenElement === this) document.exitFullscreen();
    else this.requestFullscreen().catch(() => {});
  }

  /** Put the pyramid at `url` over what shows; drop the rest once its first view has loaded. */
  showPyramid(url) {
    this.viewer.addTiledImage({
      tileSource: url, x: 0, y: 0, width: 1,
      success: ({ item }) => {
        if (item.getFullyLoaded()) this.shown(item, url);
        else item.addOnceHandler("fully-loaded-change", () => this.shown(item, url));
      },
    });
  }

  /** `item` (the pyramid from `url`) is the view: every other item goes. */
  shown(item, url) {
    this.deep = item;
    for (let i = this.viewer.world.getItemCount() - 1; i >= 0; i -= 1) {
      const other = this.viewer.world.getItemAt(i);
      if (other !== item && other !== this.beforeItem) this.viewer.world.removeItem(other);
    }
    if (this.split) this.applySplit();
    this.dataset.view = "deep";
    this.dispatchEvent(new CustomEvent("pc-deep", { detail: { url } }));
  }

  point(position, kind) {
    const p = this.viewer.viewport.pointFromPixel(position);
    this.emit(p.x, p.y / this.aspect, kind);
  }

  emit(x, y, kind) {
    if (x < 0 || y < 0 || x > 1 || y > 1) return;
    this.dispatchEvent(new CustomEvent("pc-point", { detail: { x, y, kind } }));
  }
}
customElements.define("pc-deep-zoom", PcDeepZoom);
