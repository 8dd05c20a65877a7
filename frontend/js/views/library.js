// One library: drop or pick photos and zips (per-file progress, what was rejected and why),
// the thumbnail grid with each photo's indexing state, live while indexing runs; its owner,
// the teams it is shared with and the Share dialog. Without write permission (a team's
// viewer, a library shared with my team) there is nothing to upload or remove.
import { api, uploadForm } from "../api.js";
import { openShareDialog } from "../components/share-dialog.js";
import { confirmDialog, formatBytes, h, mount, progressBar, toast } from "../ui.js";
import { photoCount, sharingLine } from "./libraries.js";

const PAGE = 120;
const PARALLEL_UPLOADS = 3;

export async function render(view, [libraryId]) {
  let lib = await api(`/libraries/${libraryId}`);
  const perms = lib.permissions || { write: true, share: false, delete: true };
  let offset = 0;
  let timer = null;
  let alive = true;

  const summary = h("p", { class: "muted", id: "library-summary" });
  const grid = h("ul", { class: "thumb-grid", "aria-label": "Photos" });
  const pager = h("div", { class: "pager" });
  const uploads = h("ul", { class: "upload-list", "aria-label": "Uploads" });
  const rejected = h("div", { class: "rejections", hidden: true });
  const input = h("input", { type: "file", id: "photo-input", multiple: true,
    accept: "image/*,.heic,.heif,.zip,application/zip", class: "visually-hidden" });
  const drop = h("div", { class: "dropzone", tabindex: "0", role: "button",
    "aria-describedby": "drop-help", "aria-label": "Add photos: drop files here or press Enter to choose" },
  h("strong", null, "Drop photos or .zip archives here"),
  h("span", { id: "drop-help", class: "muted" }, "or ", h("label", { for: "photo-input", class: "link" }, "choose files"),
    " (JPEG, PNG, WebP, TIFF, HEIC; zips are unpacked)"), input);

  function setSummary() {
    const s = lib.states;
    summary.textContent = `${photoCount(lib)} photos · ${s.indexed} indexed · ${s.pending} waiting to be indexed · ${s.rejected} rejected`;
  }

  async function refresh() {
    lib = await api(`/libraries/${libraryId}`);
    setSummary();
    const page = await api(`/libraries/${libraryId}/images?limit=${PAGE}&offset=${offset}`);
    grid.replaceChildren(...page.items.map(tile));
    if (!page.items.length) grid.replaceChildren(h("li", { class: "empty" }, "No photos yet."));
    pager.replaceChildren(
      offset > 0 ? h("button", { type: "button", class: "ghost", onclick: () => { offset -= PAGE; refresh(); } }, "← Previous") : "",
      page.total > PAGE ? h("span", { class: "muted" }, `${offset + 1}–${Math.min(offset + PAGE, page.total)} of ${page.total}`) : "",
      offset + PAGE < page.total ? h("button", { type: "button", class: "ghost", onclick: () => { offset += PAGE; refresh(); } }, "Next →") : "");
    clearTimeout(timer);
    if (alive && lib.states.pending > 0) timer = setTimeout(refresh, 1500);
  }

  function tile(image) {
    const picture = image.thumbnail_url
      ? h("img", { src: image.thumbnail_url, alt: image.name, loading: "lazy", width: "160", height: "160" })
      : h("div", { class: `thumb-placeholder state-${image.state}`, role: "img", "aria-label": `${image.name}: ${image.state}` },
        image.state === "pending" ? "indexing…" : "✕");
    const remove = !perms.write ? "" : h("button", { type: "button", class: "icon thumb-remove", "aria-label": `Remove ${image.name}`,
      onclick: async (event) => {
        const opener = event.currentTarget;
        if (!await confirmDialog(`Delete ${image.name} from ${lib.name}?`, { opener,
          detail: "This cannot be undone. Collages already made with it keep their picture." })) return;
        try {
          await api(`/libraries/${libraryId}/images/${image.id}`, { method: "DELETE" });
          toast(`Deleted ${image.name}`);
          refresh();
        } catch (error) { toast(error.message, "error"); }
      } }, "×");
    return h("li", { class: `thumb state-${image.state}`, dataset: { state: image.state } },
      h("figure", null, picture, h("figcaption", { title: image.reason || image.name },
        h("span", { class: "thumb-name" }, image.name),
        image.state === "rejected" ? h("span", { class: "thumb-reason" }, image.reason) : "")), remove);
  }

  function addRejections(results) {
    const bad = results.filter((r) => r.status === "rejected");
    if (!bad.length) return;
    rejected.hidden = false;
    let list = rejected.querySelector("ul");
    if (!list) {
      list = h("ul");
      rejected.append(h("h2", null, "Not added"), h("p", { class: "muted" }, "These files were skipped; the rest were kept."), list);
    }
    list.append(...bad.map((r) => h("li", null, h("strong", null, r.name), ": ", r.reason)));
  }

  async function uploadOne(file) {
    const bar = progressBar(`Uploading ${file.name}`);
    const status = h("span", { class: "upload-status" }, "waiting");
    const row = h("li", { class: "upload" }, h("span", { class: "upload-name" }, file.name),
      h("span", { class: "muted" }, formatBytes(file.size)), bar, status);
    uploads.prepend(row);
    const form = new FormData();
    form.append("files", file, file.name);
    status.textContent = "uploading";
    try {
      const answer = await uploadForm(`/libraries/${libraryId}/images`, form, (f) => bar.set(f * 100));
      bar.set(100);
      const parts = [];
      if (answer.accepted) parts.push(`${answer.accepted} added`);
      if (answer.duplicates) parts.push(`${answer.duplicates} already there`);
      if (answer.rejected) parts.push(`${answer.rejected} rejected`);
      status.textContent = parts.join(", ") || "nothing added";
      row.dataset.result = answer.rejected && !answer.accepted ? "rejected" : "ok";
      addRejections(answer.files);
    } catch (error) {
      status.textContent = `failed: ${error.message}`;
      row.dataset.result = "rejected";
      addRejections([{ name: file.name, status: "rejected", reason: error.message }]);
    }
  }

  async function uploadAll(files) {
    const queue = [...files];
    const workers = Array.from({ length: Math.min(PARALLEL_UPLOADS, queue.length) }, async () => {
      while (queue.length) await uploadOne(queue.shift());
    });
    await Promise.all(workers);
    refresh();
  }

  input.addEventListener("change", () => { uploadAll(input.files); input.value = ""; });
  drop.addEventListener("keydown", (event) => {
    if (event.key === "Enter" || event.key === " ") { event.preventDefault(); input.click(); }
  });
  for (const type of ["dragenter", "dragover"]) {
    drop.addEventListener(type, (event) => { event.preventDefault(); drop.classList.add("over"); });
  }
  for (const type of ["dragleave", "drop"]) drop.addEventListener(type, () => drop.classList.remove("over"));
  drop.addEventListener("drop", (event) => {
    event.preventDefault();
    if (event.dataTransfer.files.length) uploadAll(event.dataTransfer.files);
  });

  const owner = h("div", { class: "owner-box" }, sharingLine(lib));
  const share = perms.share ? h("button", { type: "button", class: "ghost", "aria-haspopup": "dialog" }, "Share") : "";
  if (share) {
    share.addEventListener("click", () => openShareDialog(lib, share, (changed) => {
      lib = { ...lib, shared_with: changed.shared_with };
      owner.replaceChildren(sharingLine(lib));
    }));
  }
  const readOnly = perms.write ? "" : h("p", { class: "notice", id: "read-only-note" },
    "You can look at this library and use it in collages; only its owner or the team's editors add or remove photos.");

  mount(view, lib.name,
    h("p", { class: "crumbs" }, h("a", { href: "#/libraries" }, "Libraries"), " / "),
    h("div", { class: "title-row" }, h("h1", null, lib.name),
      h("div", { class: "card-actions" }, share,
        h("a", { class: "button primary", href: `#/new?library=${lib.id}` }, "Make a collage"))),
    owner, summary, readOnly, perms.write ? drop : "", uploads, rejected, grid, pager);
  setSummary();
  await refresh();
  return () => { alive = false; clearTimeout(timer); };
}
