// <pc-library-picker>: the "2. Photos" card of a new collage: the libraries of the chosen
// workspace in a select, or a link to create one, following the workspace switcher. Set
// `libraries` (the items of GET /libraries) and `wanted` (the id asked for, or null) before
// it is connected; it preselects `wanted`, else the newest library with photos, else the
// newest. `library` is the chosen one, `hasLibraries` whether any is offered; a bubbling
// "pc-library-changed" follows each change.
import { api } from "../api.js";
import { session, sessionEvents, workspace } from "../session.js";
import { h, toast } from "../ui.js";
import { inWorkspace, ownerText } from "../views/libraries.js";

/** Photos a collage can use now or once indexed (the server counts the same). */
export const usable = (lib) => lib.states.indexed + lib.states.pending;
export const MIN_PHOTOS = 2;

/** " · team X" for a library that is not my own. */
function ownedBy(lib) {
  const who = ownerText(lib);
  return who && who !== "you" ? ` · ${who}` : "";
}

const optionText = (lib) => `${lib.name} (${lib.states.indexed} photos${lib.states.pending
  ? `, ${lib.states.pending} indexing` : ""})${ownedBy(lib)}`;

class PcLibraryPicker extends HTMLElement {
  constructor() {
    super();
    this.libraries = [];
    this.wanted = null;
    this.shown = [];
    this.onWorkspace = () => this.reload();
  }

  get library() { return this.shown.find((lib) => lib.id === this.select.value); }

  get hasLibraries() { return this.shown.length > 0; }

  connectedCallback() {
    sessionEvents.addEventListener("change", this.onWorkspace);
    if (this.select) return;
    this.select = h("select", { id: "library-select", name: "library_id", required: true,
      onchange: () => this.changed() });
    this.none = h("p", { hidden: true }, "No library in this workspace yet: ", h("a", { href: "#/libraries" }, "create one"));
    this.replaceChildren(h("section", { class: "panel" }, h("h2", null, "2. Photos"),
      h("label", { for: "library-select" }, "Library"), this.select, this.none));
    this.fill(this.wanted);
  }

  disconnectedCallback() {
    sessionEvents.removeEventListener("change", this.onWorkspace);
  }

  changed() {
    this.dispatchEvent(new CustomEvent("pc-library-changed", { bubbles: true }));
  }

  /** Offer the workspace's libraries (and `keep`, the one asked for). */
  fill(keep) {
    const space = workspace();
    const list = this.libraries.filter((lib) => inWorkspace(lib, space) || lib.id === keep);
    const chosen = list.find((lib) => lib.id === keep) || list.find((lib) => usable(lib) >= MIN_PHOTOS) || list[0];
    this.shown = list;
    this.select.replaceChildren(...list.map((lib) => h("option", { value: lib.id }, optionText(lib))));
    this.select.value = chosen ? chosen.id : "";
    this.select.hidden = !list.length;
    this.none.hidden = list.length > 0;
  }

  /** The workspace changed: fetch the libraries again and offer its own. */
  reload() {
    if (!session.user) return;
    api("/libraries?limit=200").then((fresh) => {
      this.libraries = fresh.items;
      this.fill(null);
      this.changed();
    }).catch((error) => toast(error.message, "error"));
  }
}

customElements.define("pc-library-picker", PcLibraryPicker);
