// History: the collages made, newest first, with a thumbnail, state and settings.
import { api, paramSchema } from "../api.js";
import { changedSettings, changesText, settingsSummary } from "../settings.js";
import { formatDate, h, mount, stateBadge } from "../ui.js";

function thumbnail(job) {
  if (job.state === "succeeded") return job.urls.result;
  if (job.passes.length) return job.passes[job.passes.length - 1].urls.collage;
  return job.urls.target || "";
}

/** "Balanced, 2 settings changed · 384 px · 2 passes", the changes named in its tooltip. */
function settingsMeta(job, schema) {
  const changes = changedSettings(job.params, job.preset, schema);
  return h("span", { class: "muted small settings-line", title: changesText(changes) || null, dataset: { changed: String(changes.length) } },
    `${settingsSummary(job.params, job.preset, schema)} · ${job.params.size} px · ${job.params.levels} passes`);
}

export async function render(view) {
  const [page, schema] = await Promise.all([api("/collages?limit=100"), paramSchema()]);
  const list = h("ul", { class: "history-grid", "aria-label": "Collages" },
    ...page.items.map((job) => h("li", { class: "history-card" },
      h("a", { href: `#/collages/${job.id}`, "aria-label": `Collage of ${formatDate(job.created_at)}, ${job.state}, ${settingsSummary(job.params, job.preset, schema)}` },
        h("img", { src: thumbnail(job), alt: "", loading: "lazy" }),
        h("div", { class: "history-meta" }, stateBadge(job.state),
          h("span", null, formatDate(job.created_at)),
          settingsMeta(job, schema))))));
  mount(view, "History", h("h1", null, "History"),
    page.items.length ? list : h("p", { class: "empty" }, "No collages yet. ", h("a", { href: "#/new" }, "Make the first one")));
}
