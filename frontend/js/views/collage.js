// One collage job: live progress and passes over SSE (reconnecting by itself), cancel;
// then the result: the deep-zoom viewer (the working image at once, the print-size pyramid
// as soon as it exists), before/after against the target, every tile's source photo at any
// zoom, the metrics, downloads, print renders, the passes as an animation, "tweak and rerun".
import { api, paramSchema } from "../api.js";
import { changedSettings, changesText, settingsSummary } from "../settings.js";
import { formatDate, formatSeconds, h, mount, progressBar, stateBadge, toast } from "../ui.js";
import { deleteCollage, mayDelete } from "./history.js";
import { openLightbox } from "../components/pass-lightbox.js";
import "../components/pc-error-legend.js";
import "../components/pc-eta.js";

const STAGES = {
  starting: "Starting", indexing: "Waiting for the library to be indexed", features: "Reading the target",
  tiling: "Tiling", matching: "Matching photos", compositing: "Compositing", postprocess: "Colour correction",
  metrics: "Measuring", done: "Done", failed: "Failed", cancelled: "Cancelled",
};

function stageText(job, stage, level) {
  const name = STAGES[stage] || stage || "Queued";
  const pass = level !== null && level !== undefined ? ` · pass ${level + 1} of ${job.passes_planned}` : "";
  return `${name}${pass}`;
}

export async function render(view, [collageId]) {
  let [job, schema] = await Promise.all([api(`/collages/${collageId}`), paramSchema()]);
  let source = null;
  const finished = () => ["succeeded", "failed", "cancelled"].includes(job.state);

  const badge = h("span", null, stateBadge(job.state));
  const bar = progressBar("Collage progress");
  const status = h("p", { class: "status-line", id: "job-status" });
  const eta = h("pc-eta", { id: "job-eta", hidden: finished() });
  const connection = h("p", { class: "muted small", hidden: true });
  const cancel = h("button", { type: "button", class: "ghost danger", onclick: async () => {
    cancel.disabled = true;
    try { job = await api(`/collages/${collageId}/cancel`, { method: "POST" }); update(); } catch (error) { toast(error.message, "error"); }
  } }, "Cancel");
  // not while it runs: the server refuses (409), Cancel comes first
  const remove = h("button", { type: "button", class: "ghost danger", onclick: (e) => deleteCollage(job, e.currentTarget, {
    stop: () => resultSection.querySelector("pc-deep-zoom")?.viewer?.destroy(), restore: () => job.state === "succeeded" && showResult() }) }, "Delete");
  const passes = h("ol", { class: "passes", "aria-label": "Passes" });
  const resultSection = h("section", { class: "result", "aria-label": "Result", hidden: true });
  const errorBox = h("div", { class: "error-box", role: "alert", hidden: true });
  const seenPasses = new Set();

  function update(percent, text) {
    badge.replaceChildren(stateBadge(job.state));
    const pct = percent ?? job.percent;
    const line = text || (job.state === "queued" ? "Queued: waiting for a worker" : stageText(job, job.stage, job.pass_index === null ? null : job.pass_index - 1));
    bar.set(job.state === "succeeded" ? 100 : pct, `${Math.round(pct)}% · ${line}`);
    status.textContent = `${line} · ${Math.round(job.state === "succeeded" ? 100 : pct)}%`;
    cancel.hidden = finished();
    remove.hidden = job.state === "running" || !mayDelete(job);
    if (finished()) eta.stop();
    if (job.state === "failed") {
      errorBox.hidden = false;
      errorBox.replaceChildren(h("strong", null, "The collage failed: "), job.error || "no reason given",
        h("p", null, h("a", { href: `#/new?from=${job.id}` }, "Change the settings and try again")));
    }
    if (job.state === "cancelled") {
      errorBox.hidden = false;
      errorBox.replaceChildren("This collage was cancelled. ", h("a", { href: `#/new?from=${job.id}` }, "Start it again"));
    }
  }

  function addPass(level, urls, metrics) {
    if (seenPasses.has(level)) return;
    seenPasses.add(level);
    const img = h("img", { src: urls.collage, alt: `Pass ${level + 1}: collage`, loading: "lazy" });
    const legend = h("pc-error-legend", { view: "collage", last: !urls.tiles });
    const enlarge = h("button", { type: "button", class: "enlarge", "aria-label": `Enlarge pass ${level + 1}`,
      onclick: () => {
        const shown = [...passes.querySelectorAll(".pass img")];
        openLightbox(shown.map((i) => ({ src: i.src, alt: i.alt, view: i.dataset.view || "collage",
          last: i.closest(".pass").querySelector("pc-error-legend").hasAttribute("last") })), shown.indexOf(img), enlarge);
      } }, img);
    const name = `pass-${level}-view`;
    const choices = [["collage", "Collage"], ["error", "Error map"], ["tiles", "Tiles to refine"]].filter(([k]) => urls[k]);
    const toggles = h("fieldset", { class: "toggle" }, h("legend", { class: "visually-hidden" }, `Pass ${level + 1} view`),
      ...choices.map(([key, label], i) => {
        const id = `${name}-${key}`;
        const radio = h("input", { type: "radio", name, id, value: key, checked: i === 0 });
        radio.addEventListener("change", () => {
          img.src = urls[key];
          img.alt = `Pass ${level + 1}: ${label.toLowerCase()}`;
          img.dataset.view = key;
          legend.show(key);
        });
        return h("span", null, radio, h("label", { for: id }, label));
      }));
    const psnr = metrics && metrics.psnr_y
      ? h("span", { class: "muted", title: LIKENESS_TECH }, ` · likeness ${dB(metrics.psnr_y)} before colour correction`) : "";
    const item = h("li", { class: "pass", dataset: { level: String(level) } },
      h("h3", null, `Pass ${level + 1}`, psnr), enlarge, toggles, legend);
    const after = [...passes.children].find((li) => Number(li.dataset.level) > level);
    passes.insertBefore(item, after || null);
  }

  function listen() {
    if (finished()) return;
    source = new EventSource(`/collages/${collageId}/events`);
    source.onopen = () => { connection.hidden = true; };
    source.onerror = () => {
      if (finished()) return;
      connection.hidden = false;
      connection.textContent = "Connection lost; reconnecting…";
    };
    const on = (type, fn) => source.addEventListener(type, (e) => fn(JSON.parse(e.data)));
    on("state", (d) => { job.state = d.state; update(); });
    on("stage", (d) => { job.state = "running"; job.stage = d.stage; update(d.percent, stageText(job, d.stage, d.level)); eta.update(d.eta_seconds); });
    on("progress", (d) => { update(d.percent, `${stageText(job, d.stage, d.level)} (${d.done}/${d.total})`); eta.update(d.eta_seconds); });
    on("pass", (d) => { addPass(d.level, d.urls, d.metrics); update(d.percent); eta.update(d.eta_seconds); });
    const end = async () => {
      source.close();
      job = await api(`/collages/${collageId}`);
      update();
      if (job.state === "succeeded") await showResult();
    };
    on("done", end);
    on("failed", end);
    on("cancelled", end);
  }

  async function showResult() {
    const plan = await api(job.urls.plan);
    resultSection.hidden = false;
    resultSection.replaceChildren(...resultParts(job, plan));
    setupTiles(resultSection, job, plan);
    watchPyramid(job, resultSection);
    if (measuring(job, plan.metrics)) waitForMeasure(collageId, resultSection);
  }

  const header = h("div", { class: "title-row" },
    h("h1", null, "Collage ", badge),
    h("div", { class: "card-actions" }, h("a", { class: "button ghost", href: `#/new?from=${job.id}` }, "Tweak and rerun"), cancel, remove));
  mount(view, "Collage",
    h("p", { class: "crumbs" }, h("a", { href: "#/history" }, "History"), " / "),
    header,
    h("p", { class: "muted" }, `Started ${formatDate(job.created_at)} · seed ${job.seed}`),
    settingsLine(job, schema),
    bar, status, eta, connection, errorBox, resultSection,
    h("h2", null, "Passes"), h("p", { class: "muted" }, "Each pass redoes the tiles where the match was poorest. "
      + "A pass's likeness is measured on the photos as laid, before the colour correction the result gets."), passes);
  for (const p of job.passes) addPass(p.level, p.urls, p.metrics);
  update();
  if (job.state === "succeeded") await showResult();
  listen();
  return () => { if (source) source.close(); };
}

/** The settings a job ran with: its preset and what was changed from it, named. */
function settingsLine(job, schema) {
  const changes = changedSettings(job.params, job.preset, schema);
  return h("p", { class: "settings-line", dataset: { changed: String(changes.length) } },
    h("strong", null, settingsSummary(job.params, job.preset, schema)),
    changes.length ? h("span", { class: "muted" }, `: ${changesText(changes)}`) : "");
}

// One vocabulary for the figures: "likeness" is how close the collage is to the target
// seen from afar (PSNR of brightness after a blur of 2% of the diagonal), always said with
// "after" or "before colour correction"; "photos" are library photos, "tiles" the places.
const LIKENESS_TECH = "PSNR of brightness (Y), both images blurred by 2% of their diagonal";
const dB = (psnr) => `${psnr["0.02"].toFixed(1)} dB`;

function metric(label, value, hint, tech) {
  return h("div", { class: "metric", title: tech || null }, h("dt", null, label), h("dd", null, value), hint ? h("dd", { class: "muted small" }, hint) : "");
}

/** "160 tiles from 32 photos: each photo appears 5 times on average". */
function photosHint(tiles) {
  const n = tiles.tile_count;
  const photos = tiles.distinct_photos;
  const once = n - tiles.repeats; // photos placed in one tile only
  if (!tiles.repeats) return `${n} tiles, each with a photo of its own`;
  if (!once) return `${n} tiles from ${photos} photos: each photo appears ${(n / photos).toFixed(1).replace(/\.0$/, "")} times on average`;
  return `${n} tiles from ${photos} photos: ${once} ${once === 1 ? "photo appears" : "photos appear"} once, the other ${photos - once} in ${tiles.repeats} tiles`;
}

function likeness(m) {
  const before = m.uncorrected || m.accuracy_uncorrected;
  return metric("Likeness from afar", dB(m.accuracy.psnr_y),
    `after colour correction${before ? `; ${dB(before.psnr_y)} before it` : ""}. Higher is closer to the target seen from a distance`,
    LIKENESS_TECH);
}

// The discernibility measure arrives a few seconds after the collage (the worker takes it
// after publishing): "measuring…" until then, for a collage that has just finished.
const MEASURE_WAIT_MS = 5 * 60 * 1000;

function measuring(job, m) {
  return !("discernibility" in m) && job.finished_at && Date.now() - new Date(job.finished_at) < MEASURE_WAIT_MS;
}

function recognisable(job, m) {
  const d = m.discernibility;
  const label = "Recognisable photos";
  let item = "";
  if (d) {
    const pct = (x) => `${Math.round(x * 100)}%`;
    const large = d.corrected.levels["0"];
    item = metric(label, pct(d.corrected.area_share), `${pct(d.corrected.area_share)} of the picture is in tiles whose photo can be recognised up close (${pct(d.uncorrected.area_share)} before colour correction${large ? `; the largest tiles ${pct(large.area_share)}` : ""})`);
  } else if (d === null) {
    item = metric(label, "not measured", "the library was indexed by an older version; adding a photo re-indexes it");
  } else if (measuring(job, m)) {
    item = metric(label, "measuring…", "whether each tile's photo can be found again from what the print shows");
  }
  if (item) item.dataset.metric = "discernibility";
  return item;
}

async function waitForMeasure(collageId, section) {
  for (let i = 0; i < 60; i++) {
    await new Promise((r) => setTimeout(r, 2000));
    const fresh = await api(`/collages/${collageId}`).catch(() => null);
    if (fresh && fresh.metrics && "discernibility" in fresh.metrics) {
      const old = section.querySelector('[data-metric="discernibility"]');
      if (old) old.replaceWith(recognisable(fresh, fresh.metrics));
      return;
    }
  }
}

function resultParts(job, plan) {
  const m = plan.metrics;
  const tiles = m.tiles;
  const targetUrl = job.urls.target;
  const [height, width] = plan.size;
  const viewer = h("pc-deep-zoom", { class: "viewer", image: job.urls.result, before: targetUrl, width: String(width), height: String(height),
    "aria-label": "The collage: hover or tap a tile to see its photo; + and - zoom, arrows pan, Enter picks the tile in the middle" },
    outlineLayer(width, height));
  const zoomNote = h("p", { class: "muted small zoom-note", role: "status" }, "The working image; the print-size view follows.");
  const tileInfo = h("aside", { class: "tile-info", "aria-live": "polite" },
    h("p", { class: "muted" }, "Hover or tap a tile to see which photo it came from."));
  const views = h("fieldset", { class: "toggle" }, h("legend", { class: "visually-hidden" }, "Compare"),
    ...[["zoom", "Explore"], ["compare", "Before / after"], ["side", "Side by side"]].map(([key, label], i) => {
      const radio = h("input", { type: "radio", name: "result-view", id: `view-${key}`, value: key, checked: i === 0 });
      radio.addEventListener("change", () => {
        for (const panel of document.querySelectorAll("[data-panel]")) panel.hidden = panel.dataset.panel !== key;
      });
      return h("span", null, radio, h("label", { for: `view-${key}` }, label));
    }));
  return [
    h("h2", null, "Result"),
    views,
    h("div", { class: "result-grid" },
      h("div", { dataset: { panel: "zoom" } }, viewer, zoomNote),
      h("div", { dataset: { panel: "compare" }, hidden: true }, h("pc-compare", { before: targetUrl, after: job.urls.result })),
      h("div", { dataset: { panel: "side" }, class: "side-by-side", hidden: true },
        h("figure", null, h("img", { src: targetUrl, alt: "The target image" }), h("figcaption", null, "Target")),
        h("figure", null, h("img", { src: job.urls.result, alt: "The photocollage" }), h("figcaption", null, "Collage"))),
      tileInfo),
    h("dl", { class: "metrics", "aria-label": "Metrics" },
      likeness(m),
      metric("Colour difference from afar", m.accuracy.ciede2000_2pct.toFixed(1), "after colour correction; below 5 is hard to tell apart, 0 is identical",
        "CIEDE2000, both images blurred by 2% of their diagonal"),
      metric("Tiles", String(tiles.tile_count), `the places photos are laid; the median one is ${tiles.median_area_cells.toFixed(1)}× a 32 px square`),
      metric("Photos used", String(tiles.distinct_photos), photosHint(tiles)),
      recognisable(job, "discernibility" in plan.metrics ? plan.metrics : (job.metrics || plan.metrics)),
      m.detail_retention
        ? metric("Photo detail kept", `${Math.round(m.detail_retention.area_mean * 100)}%`, "how much of each photo's own detail (its contrast, not only its pattern) survives the colour correction at screen size")
        : m.detail_correlation ? metric("Photo detail kept", `${Math.round(m.detail_correlation.median * 100)}%`, "how much of each photo's own detail survives the colour correction") : "",
      job.started_at && job.finished_at ? metric("Time", formatSeconds((new Date(job.finished_at) - new Date(job.started_at)) / 1000)) : ""),
    h("div", { class: "downloads" },
      h("a", { class: "button primary", href: job.urls.result, download: `collage-${job.id}.png` }, "Download PNG"),
      h("a", { class: "button ghost", href: job.urls.plan, download: `collage-${job.id}.json` }, "Download plan"),
      h("a", { class: "button ghost", href: job.urls.animation, download: `collage-${job.id}.gif` }, "Passes animation (GIF)"),
      h("a", { class: "button ghost", href: job.urls.passes_zip, download: `collage-${job.id}-passes.zip` }, "Download all passes (zip)"),
      h("pc-prints", { prints: job.urls.prints, collage: job.id })),
    h("figure", { class: "animation" }, h("img", { src: job.urls.animation, alt: "The passes, one after another", loading: "lazy" }),
      h("figcaption", { class: "muted small" }, "The passes, then the result")),
  ];
}

const PYRAMID_POLL_MS = 2000;

/**
 * The deep-zoom pyramid: show the largest finished one in the viewer, and while one is
 * being made (the one started after the collage succeeded, or a deeper one asked for
 * here) say so and look again. A button asks for the deepest the install allows.
 */
async function watchPyramid(job, section) {
  const viewer = section.querySelector("pc-deep-zoom");
  const note = section.querySelector(".zoom-note");
  for (;;) {
    const list = await api(job.urls.prints).catch(() => null);
    if (!list || !viewer.isConnected) return;
    const pyramids = list.items.filter((p) => p.format === "dzi");
    const done = pyramids.filter((p) => p.state === "succeeded").sort((a, b) => b.size - a.size)[0];
    const making = pyramids.find((p) => p.state === "queued" || p.state === "running");
    if (done && viewer.getAttribute("dzi") !== done.urls.zoom) viewer.setAttribute("dzi", done.urls.zoom);
    const deepest = Math.max(...list.sizes);
    const deeper = !making && (!done || done.size < deepest) ? h("button", { type: "button", class: "ghost small", onclick: async (e) => {
      e.currentTarget.disabled = true;
      try { await api(job.urls.prints, { method: "POST", json: { size: deepest, format: "dzi" } }); watchPyramid(job, section); } catch (error) { note.textContent = error.message; }
    } }, `Zoom deeper (${deepest} px)`) : "";
    const state = making ? `Preparing the ${making.size} px view… ${Math.round(making.percent)}%`
      : done ? `Print-size view: ${done.size} px, every tile's photo up close.` : "The working image.";
    note.replaceChildren(state, " ", deeper);
    if (!making) return;
    await new Promise((r) => setTimeout(r, PYRAMID_POLL_MS));
  }
}

function setupTiles(section, job, plan) {
  const viewer = section.querySelector("pc-deep-zoom");
  const layer = section.querySelector(".tile-outline");
  const info = section.querySelector(".tile-info");
  const [height, width] = plan.size;
  let labels = null;
  const image = new Image();
  image.onload = () => {
    const c = document.createElement("canvas");
    c.width = width;
    c.height = height;
    const ctx = c.getContext("2d", { willReadFrequently: true });
    ctx.drawImage(image, 0, 0);
    const data = ctx.getImageData(0, 0, width, height).data;
    labels = new Uint16Array(width * height);
    for (let i = 0, j = 0; i < labels.length; i += 1, j += 4) labels[i] = data[j] + 256 * data[j + 1];
  };
  image.src = job.urls.labels;
  let current = -1;
  viewer.addEventListener("pc-point", (event) => {
    if (!labels) return;
    const col = Math.min(width - 1, Math.floor(event.detail.x * width));
    const row = Math.min(height - 1, Math.floor(event.detail.y * height));
    const tile = labels[row * width + col];
    if (tile === current && event.detail.kind === "hover") return;
    current = tile;
    outline(layer, labels, width, plan.tiles[tile]);
    describe(info, plan.tiles[tile]);
  });
}

const SVG = "http://www.w3.org/2000/svg";

/** The layer the hovered tile's outline is drawn on: an SVG in working-image pixels, laid
 * over the image at every zoom; its line stays 2 screen pixels wide (non-scaling stroke). */
function outlineLayer(width, height) {
  const svg = document.createElementNS(SVG, "svg");
  svg.setAttribute("class", "tile-outline");
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("preserveAspectRatio", "none");
  svg.setAttribute("aria-hidden", "true");
  const path = document.createElementNS(SVG, "path");
  path.setAttribute("vector-effect", "non-scaling-stroke");
  svg.append(path);
  return svg;
}

/** Outline `tile`: every edge between one of its pixels and a pixel of another tile. */
function outline(layer, labels, width, tile) {
  const height = labels.length / width;
  const [r0, c0, r1, c1] = tile.bbox;
  const id = tile.id;
  const edges = [];
  for (let r = r0; r < r1; r += 1) {
    for (let c = c0; c < c1; c += 1) {
      const k = r * width + c;
      if (labels[k] !== id) continue;
      if (r === 0 || labels[k - width] !== id) edges.push(`M${c} ${r}h1`);
      if (r === height - 1 || labels[k + width] !== id) edges.push(`M${c} ${r + 1}h1`);
      if (c === 0 || labels[k - 1] !== id) edges.push(`M${c} ${r}v1`);
      if (c === width - 1 || labels[k + 1] !== id) edges.push(`M${c + 1} ${r}v1`);
    }
  }
  layer.querySelector("path").setAttribute("d", edges.join(""));
}

function describe(info, tile) {
  const photo = tile.photo;
  info.replaceChildren(
    h("h3", null, "This tile"),
    photo.thumbnail ? h("img", { src: photo.thumbnail, alt: photo.name, class: "tile-thumb" }) : "",
    h("p", { class: "tile-name" }, photo.name),
    h("p", { class: "muted small" }, `Pass ${tile.level + 1} · ${tile.area.toLocaleString()} px · photo scaled to ${Math.round(tile.scale * 100)}%`),
    photo.original ? h("a", { href: photo.original, target: "_blank", rel: "noopener", class: "button ghost" }, "Open the photo") : "");
}
