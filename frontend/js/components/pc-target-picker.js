// <pc-target-picker>: the target card of a new collage: upload an image (or drop one on the
// card), or pick an earlier target (each with its Delete), with a preview of the choice.
// Set `targets` (the items of GET /targets) and `targetId` (the one to preselect, or null)
// before it is connected. `file` or `targetId` is the choice (`hasTarget`: either); a
// bubbling "pc-target-changed" follows each change.
import { api } from "../api.js";
import { confirmDialog, h, toast } from "../ui.js";

const isImage = (file) => file.type.startsWith("image/") || /\.(heic|heif)$/i.test(file.name);

class PcTargetPicker extends HTMLElement {
  constructor() {
    super();
    this.targets = [];
    this.targetId = null;
    this.file = null;
  }

  get hasTarget() { return Boolean(this.file || this.targetId); }

  connectedCallback() {
    if (this.card) return;
    this.preview = h("img", { class: "target-preview", alt: "Target preview", hidden: true });
    this.fileInput = h("input", { type: "file", id: "target-input", accept: "image/*,.heic,.heif",
      "aria-describedby": "target-help", onchange: () => this.useFile(this.fileInput.files[0]) });
    this.fileName = h("p", { class: "muted small target-file-name", "aria-live": "polite", hidden: true });
    this.choices = h("div", { class: "target-choices", role: "radiogroup", "aria-label": "Earlier targets" },
      ...this.targets.map((t) => this.choice(t)));
    // the card is also a drop zone: an image dragged onto it becomes the target
    this.card = h("section", { class: "panel target-card", "aria-describedby": "target-drop-help" }, h("h2", null, "1. Target"),
      h("label", { for: "target-input" }, "Upload a target image"), this.fileInput,
      h("p", { id: "target-help", class: "muted" }, "The picture the collage should show from a distance."),
      h("p", { id: "target-drop-help", class: "muted small drop-hint" }, "You can also drop an image file on this card."),
      this.fileName,
      this.targets.length ? h("p", null, "or pick an earlier one:") : "", this.choices, this.preview);
    this.takeDrops();
    this.replaceChildren(this.card);
    if (this.targetId) {
      const t = this.targets.find((x) => x.id === this.targetId);
      this.show(t ? t.url : `/targets/${this.targetId}/image`);
    }
  }

  /** An earlier target: a radio button with its picture and name, and its Delete. */
  choice(t) {
    const radio = h("input", { type: "radio", name: "target-choice", value: t.id, id: `target-${t.id}`,
      class: "visually-hidden", checked: t.id === this.targetId, onchange: () => this.choose(t) });
    const item = h("div", { class: "target-item", dataset: { targetId: t.id } },
      h("label", { for: `target-${t.id}`, class: "target-choice", title: t.name }, radio,
        h("img", { src: t.url, alt: t.name, loading: "lazy" }), h("span", { class: "target-name" }, t.name)),
      h("button", { type: "button", class: "icon target-remove", "aria-label": `Delete the target ${t.name}`,
        onclick: (e) => this.deleteTarget(t, item, e.currentTarget) }, "×"));
    return item;
  }

  takeDrops() {
    const card = this.card;
    for (const type of ["dragenter", "dragover"]) {
      card.addEventListener(type, (event) => { event.preventDefault(); card.classList.add("over"); });
    }
    card.addEventListener("dragleave", (event) => {
      if (!card.contains(event.relatedTarget)) card.classList.remove("over");
    });
    card.addEventListener("drop", (event) => {
      event.preventDefault();
      card.classList.remove("over");
      const file = [...event.dataTransfer.files].find(isImage);
      if (file) this.useFile(file);
      else if (event.dataTransfer.files.length) toast("That is not an image: drop a JPEG, PNG, WebP or HEIC file", "error");
    });
  }

  show(url) {
    this.preview.src = url;
    this.preview.hidden = false;
  }

  changed() {
    this.dispatchEvent(new CustomEvent("pc-target-changed", { bubbles: true }));
  }

  choose(t) {
    this.targetId = t.id;
    this.file = null;
    this.fileInput.value = "";
    this.fileName.hidden = true;
    this.show(t.url);
    this.changed();
  }

  useFile(file) {
    if (!file) return;
    this.file = file;
    this.targetId = null;
    for (const radio of this.choices.querySelectorAll("input")) radio.checked = false;
    this.show(URL.createObjectURL(file));
    this.fileName.textContent = `Chosen: ${file.name}`;
    this.fileName.hidden = false;
    this.changed();
  }

  async deleteTarget(t, item, opener) {
    if (!await confirmDialog(`Delete the target ${t.name}?`, { opener,
      detail: "Collages made from it keep their own copy and stay as they are; they can no longer be rerun." })) return;
    try {
      await api(`/targets/${t.id}`, { method: "DELETE" });
    } catch (error) { toast(error.message, "error"); return; }
    item.remove();
    toast(`Deleted the target ${t.name}`);
    if (this.targetId === t.id) {
      this.targetId = null;
      this.preview.hidden = true;
      this.changed();
    }
  }
}

customElements.define("pc-target-picker", PcTargetPicker);
