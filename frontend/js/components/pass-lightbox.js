// A pass image enlarged: a modal <dialog> with the image at up to the window's size, its
// caption, the error map's legend when it shows one, and the passes before and after one
// arrow key (or button) away. Escape, the close button or a click beside the image close
// it; the focus goes back to the thumbnail that opened it.
import { h, openDialog } from "../ui.js";
import "./pc-error-legend.js";
import { useWaitingStyle } from "./waiting-style.js";

/**
 * @param {{src: string, alt: string, view: string, last: boolean}[]} items every pass as
 *   shown now (`last`: the pass had no next one)
 * @param {number} index the one to show first
 * @param {HTMLElement} opener the element to give the focus back to
 */
export function openLightbox(items, index, opener) {
  useWaitingStyle();
  let at = index;
  const img = h("img", { class: "lightbox-image" });
  const caption = h("figcaption", { class: "lightbox-caption" });
  let legend = h("pc-error-legend");
  const prev = h("button", { type: "button", class: "ghost", "aria-label": "Previous pass", onclick: () => go(-1) }, "‹ Previous");
  const next = h("button", { type: "button", class: "ghost", "aria-label": "Next pass", onclick: () => go(1) }, "Next ›");
  const close = h("button", { type: "button", class: "icon dialog-close", "aria-label": "Close" }, "×");
  const dialog = h("dialog", { class: "dialog lightbox", "aria-label": "Enlarged pass" },
    h("div", { class: "dialog-head" }, caption, close),
    h("figure", { class: "lightbox-figure" }, img),
    legend,
    h("div", { class: "lightbox-nav" }, prev, next));
  close.addEventListener("click", () => dialog.close());
  // a click on the backdrop (the dialog itself, outside its content) closes it
  dialog.addEventListener("click", (event) => { if (event.target === dialog) dialog.close(); });
  dialog.addEventListener("keydown", (event) => {
    if (event.key === "ArrowLeft") go(-1);
    if (event.key === "ArrowRight") go(1);
  });

  function draw() {
    const item = items[at];
    img.src = item.src;
    img.alt = item.alt;
    caption.textContent = item.alt;
    const fresh = h("pc-error-legend", { view: item.view, last: item.last });
    legend.replaceWith(fresh);
    legend = fresh;
    prev.disabled = at === 0;
    next.disabled = at === items.length - 1;
  }

  function go(step) {
    at = Math.min(items.length - 1, Math.max(0, at + step));
    draw();
  }

  draw();
  openDialog(dialog, opener);
  close.focus();
  return dialog;
}
