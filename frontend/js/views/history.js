// History: the collages of the chosen workspace (Personal or a team, from the header),
// newest first, each with its picture, its target, name, library, state and settings;
// filtered by library and by a text in the target's or library's name; deleted with a
// confirmation (not while it runs).
import { api, paramSchema } from "../api.js";
import { session, sessionEvents, team, workspace } from "../session.js";
import { changedSettings, changesText, settingsSummary } from "../settings.js";
import { confirmDialog, formatDate, h, mount, stateBadge, toast } from "../ui.js";
import { inWorkspace } from "./libraries.js";

const SEARCH_DELAY_MS = 250;

function thumbnail(job) {
  if (job.state === "succeeded") return job.urls.result;
  if (job.passes.length) return job.passes[job.passes.length - 1].urls.collage;
  return job.urls.target || "";
}

/** The name people know a collage by: its target's file name. */
export function collageName(job) {
  return job.target_name || "Target deleted";
}

/** Whether I may delete the collage (as the server decides: its maker, an administrator,
 * an owner or editor of the team it was made in); the button is not offered otherwise. */
export function mayDelete(job) {
  const me = session.user;
  if (!me) return false;
  if (me.is_admin || job.created_by === me.id) return true;
  const role = job.team_id && team(job.team_id)?.role;
  return role === "owner" || role === "editor";
}

/**
 * Ask, then delete the collage; resolves true once it is gone. `stop` runs once confirmed,
 * before the request (the result page stops its viewer, which would ask for tiles of a
 * deleted collage), `restore` if the server refused (a running job: cancel it first).
 */
export async function deleteCollage(job, opener, { stop = () => {}, restore = () => {} } = {}) {
  const ok = await confirmDialog(`Delete the collage of ${collageName(job)}?`, { opener,
    detail: "Its picture, passes and print renders are deleted for good. The target and the library stay." });
  if (!ok) return false;
  stop();
  try {
    await api(`/collages/${job.id}`, { method: "DELETE" });
  } catch (error) {
    toast(error.message, "error");
    restore();
    return false;
  }
  toast(`Deleted the collage of ${collageName(job)}`);
  if (location.hash.startsWith(`#/collages/${job.id}`)) location.hash = "#/history";
  return true;
}

/** "Balanced, 2 settings changed · 384 px · 2 passes", the changes named in its tooltip. */
function settingsMeta(job, schema) {
  const changes = changedSettings(job.params, job.preset, schema);
  return h("span", { class: "muted small settings-line", title: changesText(changes) || null, dataset: { changed: String(changes.length) } },
    `${settingsSummary(job.params, job.preset, schema)} · ${job.params.size} px · ${job.params.levels} ${job.params.levels === 1 ? "pass" : "passes"}`);
}

function card(job, schema, onDeleted) {
  const name = collageName(job);
  const remove = job.state === "running" || !mayDelete(job) ? "" : h("button", { type: "button", class: "ghost danger small history-delete",
    "aria-label": `Delete the collage of ${name}`, onclick: async (e) => { if (await deleteCollage(job, e.currentTarget)) onDeleted(); } }, "Delete");
  return h("li", { class: "history-card", dataset: { collageId: job.id } },
    h("a", { href: `#/collages/${job.id}`, "aria-label": `${name}, ${job.library_name || "library"}, ${formatDate(job.created_at)}, ${job.state}, ${settingsSummary(job.params, job.preset, schema)}` },
      h("div", { class: "history-pictures" },
        h("img", { src: thumbnail(job), alt: "", loading: "lazy" }),
        job.state === "succeeded" || job.passes.length ? h("img", { class: "history-target", src: job.urls.target, alt: "", loading: "lazy", title: "Target" }) : ""),
      h("div", { class: "history-meta" },
        h("strong", { class: "history-name" }, name),
        h("span", { class: "muted small history-library" }, job.library_name || ""),
        h("span", null, stateBadge(job.state), " ", formatDate(job.created_at)),
        settingsMeta(job, schema))),
    remove);
}

export async function render(view) {
  const schema = await paramSchema();
  const where = h("p", { class: "lede" });
  const librarySelect = h("select", { id: "history-library", name: "library_id" });
  const search = h("input", { type: "search", id: "history-search", name: "q", maxlength: "200", autocomplete: "off",
    placeholder: "Target or library name" });
  const filters = h("form", { class: "history-filters", role: "search", "aria-label": "Filter the collages", onsubmit: (e) => e.preventDefault() },
    h("label", { for: "history-library" }, "Library"), librarySelect,
    h("label", { for: "history-search" }, "Search"), search);
  const count = h("p", { class: "muted small", role: "status", id: "history-count" });
  const list = h("ul", { class: "history-grid", "aria-label": "Collages" });
  let asked = 0;

  async function loadLibraries() {
    const space = workspace();
    const page = await api("/libraries?limit=200");
    const mine = page.items.filter((lib) => inWorkspace(lib, space));
    const chosen = librarySelect.value;
    librarySelect.replaceChildren(h("option", { value: "" }, "All libraries"),
      ...mine.map((lib) => h("option", { value: lib.id }, lib.name)));
    librarySelect.value = mine.some((lib) => lib.id === chosen) ? chosen : "";
  }

  async function refresh() {
    const space = workspace();
    const current = space === "personal" ? null : team(space);
    where.textContent = current ? `The collages made in ${current.name}. Choose another workspace at the top.`
      : "Your own collages (those made in a team are under that team's workspace, at the top).";
    const query = new URLSearchParams({ limit: "100", workspace: space });
    if (librarySelect.value) query.set("library_id", librarySelect.value);
    if (search.value.trim()) query.set("q", search.value.trim());
    const mine = ++asked;
    const page = await api(`/collages?${query}`);
    if (mine !== asked) return; // a newer question has been asked
    const filtered = librarySelect.value || search.value.trim();
    list.dataset.ready = query.toString();
    count.textContent = filtered ? `${page.total} collage${page.total === 1 ? "" : "s"} match` : "";
    list.replaceChildren(...(page.items.length ? page.items.map((job) => card(job, schema, () => refresh()))
      : [h("li", { class: "empty" }, filtered ? "No collage matches." : "No collages here yet. ", filtered ? "" : h("a", { href: "#/new" }, "Make the first one"))]));
  }

  let timer = null;
  search.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(() => refresh().catch((error) => toast(error.message, "error")), SEARCH_DELAY_MS);
  });
  librarySelect.addEventListener("change", () => refresh().catch((error) => toast(error.message, "error")));
  const onChange = () => {
    if (session.user) loadLibraries().then(refresh).catch((error) => toast(error.message, "error"));
  };
  sessionEvents.addEventListener("change", onChange);
  mount(view, "History", h("h1", null, "History"), where, filters, count, list);
  await loadLibraries();
  await refresh();
  return () => { clearTimeout(timer); sessionEvents.removeEventListener("change", onChange); };
}
