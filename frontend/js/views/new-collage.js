// New collage: a target (<pc-target-picker>: upload with preview, drop, or an earlier one),
// a library (<pc-library-picker>), a preset on an accuracy <-> discernibility slider
// (<pc-preset-slider>) and every engine parameter from GET /params/schema
// (<pc-param-fields>); "Make the collage" says why it cannot be pressed yet.
import { api, paramSchema } from "../api.js";
import { MIN_PHOTOS, usable } from "../components/pc-library-picker.js";
import "../components/pc-param-fields.js";
import "../components/pc-preset-slider.js";
import "../components/pc-target-picker.js";
import { element, h, mount } from "../ui.js";

/** Why "Make the collage" cannot be pressed yet, in words (or null). */
function blocker({ hasTarget, lib, hasLibraries, settingsOk }) {
  if (!hasTarget) return "Choose a target first: upload one, drop one on the target card or pick an earlier one.";
  if (!lib) return hasLibraries ? "Choose a library first." : "Create a library with your photos first.";
  if (usable(lib) === 0) return `The library ${lib.name} has no photos yet: add some on its page, or choose another.`;
  if (usable(lib) < MIN_PHOTOS) return `The library ${lib.name} has only 1 photo; a collage needs at least ${MIN_PHOTOS}.`;
  if (!settingsOk) return "Fix the settings marked in red first.";
  return null;
}

/** The target to preselect: the collage's we start from; else, on first use, while every
 * target is a sample one ("Sample: …", worker/sample), the newest (the sample's default),
 * so a first collage is one click. */
function preselected(from, targets) {
  const id = from ? from.target_id : null;
  if (id || !targets.length || !targets.every((t) => t.name.startsWith("Sample: "))) return id;
  return targets[0].id;
}

/** Start the collage, or rerun `from` if its target and library are kept; the job. */
function start(from, { file, targetId, libraryId, preset, params, seed }) {
  if (from && targetId === from.target_id && libraryId === from.library_id) {
    return api(`/collages/${from.id}/rerun`, { method: "POST", json: { params, preset, seed, new_seed: seed === null } });
  }
  const data = new FormData();
  data.append("library_id", libraryId);
  data.append("preset", preset);
  data.append("params", JSON.stringify(params));
  if (seed !== null) data.append("seed", String(seed));
  if (file) data.append("target", file, file.name);
  else data.append("target_id", targetId);
  return api("/collages", { method: "POST", form: data });
}

export async function render(view, _match, query) {
  const [schema, libraries, targets] = await Promise.all([
    paramSchema(), api("/libraries?limit=200"), api("/targets?limit=24"),
  ]);
  const from = query.get("from") ? await api(`/collages/${query.get("from")}`) : null;
  const preset = from ? from.preset : "balanced";
  const target = element("pc-target-picker", { targets: targets.items, targetId: preselected(from, targets.items) });
  const library = element("pc-library-picker", { libraries: libraries.items,
    wanted: from ? from.library_id : query.get("library") });
  const slider = h("pc-preset-slider", { preset });
  const params = element("pc-param-fields", { schema, preset, values: from ? from.params : {} });
  const seed = h("input", { type: "number", id: "seed-input", min: "0", step: "1", inputmode: "numeric",
    placeholder: "random", value: from && from.seed !== null ? String(from.seed) : "" });
  const submit = h("button", { type: "submit", class: "primary big", "aria-describedby": "submit-reason" }, from ? "Rerun with these settings" : "Make the collage");
  const submitReason = h("p", { id: "submit-reason", class: "submit-reason muted", "aria-live": "polite", hidden: true });
  const formError = h("p", { class: "form-error", role: "alert", hidden: true });

  function validate() {
    const reason = blocker({ hasTarget: target.hasTarget, lib: library.library, hasLibraries: library.hasLibraries,
      settingsOk: params.check() });
    submitReason.textContent = reason || "";
    submitReason.hidden = !reason;
    submit.disabled = Boolean(reason);
    return !reason;
  }

  const form = h("form", { class: "collage-form", novalidate: true }, target, library,
    h("section", { class: "panel" }, h("h2", null, "3. Look"), slider, params,
      h("div", { class: "field" }, h("label", { for: "seed-input" }, "Seed"), seed,
        h("p", { class: "field-help" }, "The same seed and settings make the same collage."))),
    formError, submit, submitReason);
  for (const type of ["pc-target-changed", "pc-library-changed", "pc-params-changed"]) form.addEventListener(type, validate);
  form.addEventListener("pc-preset-changed", () => {
    params.preset = slider.preset;
    validate();
  });
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    if (!validate()) return;
    submit.disabled = true;
    formError.hidden = true;
    try {
      const job = await start(from, { file: target.file, targetId: target.targetId, libraryId: library.library.id,
        preset: slider.preset, params: params.params, seed: seed.value.trim() === "" ? null : Number(seed.value) });
      location.hash = `#/collages/${job.id}`;
    } catch (error) {
      params.refuse(error.details && error.details.parameter, error.message);
      formError.textContent = error.message;
      formError.hidden = false;
      submit.disabled = false;
    }
  });

  mount(view, from ? "Tweak and rerun" : "New collage",
    h("h1", null, from ? "Tweak and rerun" : "New collage"),
    h("p", { class: "lede" }, "A picture made of your own photos: a few large tiles, cut along the photos' own edges."),
    form);
  validate();
}
