// New collage: a target (upload with preview, or an earlier one), a library, a preset on an
// accuracy <-> discernibility slider and every engine parameter from GET /params/schema.
import { api, paramSchema } from "../api.js";
import { confirmDialog, h, mount, toast } from "../ui.js";
import { session, sessionEvents, workspace } from "../session.js";
import { inWorkspace, ownerText } from "./libraries.js";
import { PRESETS, inForce, labelOf, presetName, tooltipOf } from "../settings.js";

const PRESET_TEXT = {
  discernible: "Few, large tiles: every photo easy to recognise",
  balanced: "A balance of likeness and recognisable photos",
  accurate: "More, smaller tiles: the target reads best",
};
const GROUP_TITLES = {
  output: "Output", features: "Target features", tiling: "Tiles", matching: "Matching", refinement: "Refinement",
  compositing: "Seams and blending", postprocess: "Colour correction",
};

/** " · team X" for a library that is not my own. */
function ownedBy(lib) {
  const who = ownerText(lib);
  return who && who !== "you" ? ` · ${who}` : "";
}

/** Photos a collage can use now or once indexed (the server counts the same). */
const usable = (lib) => lib.states.indexed + lib.states.pending;
const MIN_PHOTOS = 2;

/** Why "Make the collage" cannot be pressed yet, in words (or null). */
function blocker({ hasTarget, lib, hasLibraries, settingsOk }) {
  if (!hasTarget) return "Choose a target first: upload one, drop one on the target card or pick an earlier one.";
  if (!lib) return hasLibraries ? "Choose a library first." : "Create a library with your photos first.";
  if (usable(lib) === 0) return `The library ${lib.name} has no photos yet: add some on its page, or choose another.`;
  if (usable(lib) < MIN_PHOTOS) return `The library ${lib.name} has only 1 photo; a collage needs at least ${MIN_PHOTOS}.`;
  if (!settingsOk) return "Fix the settings marked in red first.";
  return null;
}

/** The libraries of the chosen workspace (plus `keep`, the one asked for), and the one
 * to preselect: `keep`, else the newest with photos, else the newest. */
function pickLibraries(all, keep) {
  const space = workspace();
  const list = all.filter((lib) => inWorkspace(lib, space) || lib.id === keep);
  const chosen = list.find((lib) => lib.id === keep) || list.find((lib) => usable(lib) >= MIN_PHOTOS) || list[0];
  return [list, chosen ? chosen.id : ""];
}

/** Why ``raw`` is not a valid value of property ``spec`` (or null). */
export function problem(name, spec, raw) {
  if (raw === "") return null; // the preset's value
  const value = Number(raw);
  if (!Number.isFinite(value)) return `${name} must be a number`;
  if (spec.type === "integer" && !Number.isInteger(value)) return `${name} must be a whole number`;
  if (value < spec.minimum || value > spec.maximum) {
    return `${name} must be between ${spec.minimum} and ${spec.maximum}`;
  }
  return null;
}

export async function render(view, _match, query) {
  const [schema, libraries, targets] = await Promise.all([
    paramSchema(), api("/libraries?limit=200"), api("/targets?limit=24"),
  ]);
  const from = query.get("from") ? await api(`/collages/${query.get("from")}`) : null;
  let preset = from ? from.preset : "balanced";
  let targetFile = null;
  let targetId = from ? from.target_id : null;
  // first use: while every target is a sample one ("Sample: …", worker/sample), the newest
  // (the sample's default) is preselected, so a first collage is one click
  if (!targetId && targets.items.length && targets.items.every((t) => t.name.startsWith("Sample: "))) {
    targetId = targets.items[0].id;
  }

  // --- target
  const preview = h("img", { class: "target-preview", alt: "Target preview", hidden: true });
  const fileInput = h("input", { type: "file", id: "target-input", accept: "image/*,.heic,.heif",
    "aria-describedby": "target-help" });
  const targetChoices = h("div", { class: "target-choices", role: "radiogroup", "aria-label": "Earlier targets" },
    ...targets.items.map((t) => {
      const radio = h("input", { type: "radio", name: "target-choice", value: t.id, id: `target-${t.id}`,
        class: "visually-hidden", checked: t.id === targetId });
      radio.addEventListener("change", () => choose(t));
      const item = h("div", { class: "target-item", dataset: { targetId: t.id } },
        h("label", { for: `target-${t.id}`, class: "target-choice", title: t.name }, radio,
          h("img", { src: t.url, alt: t.name, loading: "lazy" }), h("span", { class: "target-name" }, t.name)),
        h("button", { type: "button", class: "icon target-remove", "aria-label": `Delete the target ${t.name}`,
          onclick: (e) => removeTarget(t, item, e.currentTarget) }, "×"));
      return item;
    }));
  async function removeTarget(t, item, opener) {
    if (!await confirmDialog(`Delete the target ${t.name}?`, { opener,
      detail: "Collages made from it keep their own copy and stay as they are; they can no longer be rerun." })) return;
    try {
      await api(`/targets/${t.id}`, { method: "DELETE" });
    } catch (error) { toast(error.message, "error"); return; }
    item.remove();
    toast(`Deleted the target ${t.name}`);
    if (targetId === t.id) {
      targetId = null;
      preview.hidden = true;
      validate();
    }
  }
  function choose(t) {
    targetId = t.id;
    targetFile = null;
    fileInput.value = "";
    targetName.hidden = true;
    preview.src = t.url;
    preview.hidden = false;
    validate();
  }
  fileInput.addEventListener("change", () => useFile(fileInput.files[0]));
  function useFile(file) {
    if (!file) return;
    targetFile = file;
    targetId = null;
    for (const radio of targetChoices.querySelectorAll("input")) radio.checked = false;
    preview.src = URL.createObjectURL(file);
    preview.hidden = false;
    targetName.textContent = `Chosen: ${file.name}`;
    targetName.hidden = false;
    validate();
  }
  const targetName = h("p", { class: "muted small target-file-name", "aria-live": "polite", hidden: true });
  if (targetId) {
    const t = targets.items.find((x) => x.id === targetId);
    preview.src = t ? t.url : `/targets/${targetId}/image`;
    preview.hidden = false;
  }

  // --- library
  const librarySelect = h("select", { id: "library-select", name: "library_id", required: true });
  const wanted = from ? from.library_id : query.get("library");
  let shownLibraries = [];
  function fillLibraries(keep) {
    const [list, chosen] = pickLibraries(libraries.items, keep);
    shownLibraries = list;
    librarySelect.replaceChildren(...list.map((lib) => h("option", { value: lib.id },
      `${lib.name} (${lib.states.indexed} photos${lib.states.pending ? `, ${lib.states.pending} indexing` : ""})${ownedBy(lib)}`)));
    librarySelect.value = chosen;
    librarySelect.hidden = !list.length;
    noLibrary.hidden = list.length > 0;
  }
  const noLibrary = h("p", { hidden: true }, "No library in this workspace yet: ", h("a", { href: "#/libraries" }, "create one"));
  librarySelect.addEventListener("change", () => validate());

  // --- preset slider
  const slider = h("input", { type: "range", id: "preset-slider", min: "0", max: String(PRESETS.length - 1), step: "1",
    value: String(PRESETS.indexOf(preset)), "aria-valuetext": presetName(preset), "aria-describedby": "preset-text" });
  const presetText = h("p", { id: "preset-text", class: "muted" }, PRESET_TEXT[preset]);
  // the stops under the slider, named; a click on a name moves the slider there
  const stops = h("div", { class: "slider-stops", "aria-hidden": "true" },
    ...PRESETS.map((name, i) => h("span", { class: "slider-stop", dataset: { preset: name }, onclick: () => {
      slider.value = String(i);
      slider.dispatchEvent(new Event("input"));
    } }, presetName(name))));
  function showPreset() {
    slider.setAttribute("aria-valuetext", presetName(preset));
    presetText.textContent = PRESET_TEXT[preset];
    for (const stop of stops.children) stop.classList.toggle("current", stop.dataset.preset === preset);
  }
  slider.addEventListener("input", () => {
    preset = PRESETS[Number(slider.value)];
    showPreset();
    for (const field of fields.values()) field.input.placeholder = String(presetValue(field.name));
    validate();
  });
  const presetValue = (name) => schema["x-presets"][preset][name];

  // --- advanced parameters, from the schema
  const fields = new Map();
  const groups = new Map();
  for (const [name, spec] of Object.entries(schema.properties)) {
    const group = spec["x-group"] || "other";
    if (!groups.has(group)) groups.set(group, []);
    const id = `param-${name}`;
    const input = h("input", { type: "number", id, name, inputmode: spec.type === "integer" ? "numeric" : "decimal",
      step: spec.type === "integer" ? "1" : "any", min: String(spec.minimum), max: String(spec.maximum),
      placeholder: String(presetValue(name)), "aria-describedby": `${id}-help ${id}-error` });
    const error = h("p", { class: "field-error", id: `${id}-error`, role: "alert", hidden: true });
    const label = labelOf(name, spec);
    const source = h("span", { class: "in-force", id: `${id}-source` });
    const reset = h("button", { type: "button", class: "link reset", hidden: true,
      "aria-label": `${label}: back to the preset's value`, onclick: () => { input.value = ""; validate(); input.focus(); } }, "Reset");
    const field = { name, spec, input, error, label, source, reset };
    fields.set(name, field);
    if (from && from.params[name] !== undefined && from.params[name] !== presetValue(name)) {
      input.value = String(from.params[name]);
    }
    input.addEventListener("input", validate);
    field.el = h("div", { class: "field", dataset: { param: name } },
      h("div", { class: "field-head" }, h("label", { for: id, title: tooltipOf(name, spec) }, label), reset),
      input,
      h("p", { class: "field-help", id: `${id}-help` }, spec["x-help"] || spec.description, " ",
        source, " ", h("span", { class: "muted" }, `Range ${spec.minimum} – ${spec.maximum}.`)),
      error);
    groups.get(group).push(field.el);
  }
  const changedCount = h("span", { class: "changed-count" });
  const advanced = h("details", { class: "advanced" }, h("summary", null, "Advanced parameters", changedCount),
    h("p", { class: "muted" }, "Empty fields take the preset's value (shown greyed). Hover a name to see what the API calls it."),
    ...[...groups].map(([group, items]) => h("fieldset", null, h("legend", null, GROUP_TITLES[group] || group), ...items)));
  const seed = h("input", { type: "number", id: "seed-input", min: "0", step: "1", inputmode: "numeric",
    placeholder: "random", value: from && from.seed !== null ? String(from.seed) : "" });

  const submit = h("button", { type: "submit", class: "primary big", "aria-describedby": "submit-reason" }, from ? "Rerun with these settings" : "Make the collage");
  const submitReason = h("p", { id: "submit-reason", class: "submit-reason muted", "aria-live": "polite", hidden: true });
  const formError = h("p", { class: "form-error", role: "alert", hidden: true });

  function validate() {
    let ok = true;
    for (const field of fields.values()) {
      const message = problem(field.label, field.spec, field.input.value.trim());
      field.error.hidden = !message;
      field.error.textContent = message || "";
      field.input.setAttribute("aria-invalid", message ? "true" : "false");
      if (message) ok = false;
      const now = inForce(field.spec, preset, presetValue(field.name), field.input.value.trim(), !message);
      field.source.textContent = now.text;
      field.source.dataset.source = now.source;
      field.el.classList.toggle("changed", now.source === "changed");
      field.reset.hidden = field.input.value.trim() === "";
    }
    const changed = [...fields.values()].filter((f) => f.el.classList.contains("changed")).length;
    changedCount.textContent = changed ? ` · ${changed} changed` : "";
    const lib = shownLibraries.find((l) => l.id === librarySelect.value);
    const reason = blocker({ hasTarget: Boolean(targetFile || targetId), lib, hasLibraries: shownLibraries.length > 0, settingsOk: ok });
    submitReason.textContent = reason || "";
    submitReason.hidden = !reason;
    submit.disabled = Boolean(reason);
    return !reason;
  }

  function changedParams() {
    const params = {};
    for (const field of fields.values()) {
      const raw = field.input.value.trim();
      if (raw !== "") params[field.name] = Number(raw);
    }
    return params;
  }

  // the target card is also a drop zone: an image dragged onto it becomes the target
  const targetCard = h("section", { class: "panel target-card", "aria-describedby": "target-drop-help" }, h("h2", null, "1. Target"),
    h("label", { for: "target-input" }, "Upload a target image"), fileInput,
    h("p", { id: "target-help", class: "muted" }, "The picture the collage should show from a distance."),
    h("p", { id: "target-drop-help", class: "muted small drop-hint" }, "You can also drop an image file on this card."),
    targetName,
    targets.items.length ? h("p", null, "or pick an earlier one:") : "", targetChoices, preview);
  for (const type of ["dragenter", "dragover"]) {
    targetCard.addEventListener(type, (event) => { event.preventDefault(); targetCard.classList.add("over"); });
  }
  targetCard.addEventListener("dragleave", (event) => {
    if (!targetCard.contains(event.relatedTarget)) targetCard.classList.remove("over");
  });
  targetCard.addEventListener("drop", (event) => {
    event.preventDefault();
    targetCard.classList.remove("over");
    const file = [...event.dataTransfer.files].find((f) => f.type.startsWith("image/") || /\.(heic|heif)$/i.test(f.name));
    if (file) useFile(file);
    else if (event.dataTransfer.files.length) toast("That is not an image: drop a JPEG, PNG, WebP or HEIC file", "error");
  });

  const form = h("form", { class: "collage-form", novalidate: true },
    targetCard,
    h("section", { class: "panel" }, h("h2", null, "2. Photos"),
      h("label", { for: "library-select" }, "Library"), librarySelect, noLibrary,
    ),
    h("section", { class: "panel" }, h("h2", null, "3. Look"),
      h("label", { for: "preset-slider" }, "Recognisable photos ↔ likeness to the target"),
      h("div", { class: "slider-row" }, h("span", null, "Photos"), h("div", { class: "slider-track" }, slider, stops), h("span", null, "Likeness")),
      presetText, advanced,
      h("div", { class: "field" }, h("label", { for: "seed-input" }, "Seed"), seed,
        h("p", { class: "field-help" }, "The same seed and settings make the same collage."))),
    formError, submit, submitReason);

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    if (!validate()) return;
    submit.disabled = true;
    formError.hidden = true;
    try {
      let job;
      const seedValue = seed.value.trim() === "" ? null : Number(seed.value);
      if (from && targetId === from.target_id && librarySelect.value === from.library_id) {
        job = await api(`/collages/${from.id}/rerun`, { method: "POST", json: {
          params: changedParams(), preset, seed: seedValue, new_seed: seedValue === null } });
      } else {
        const data = new FormData();
        data.append("library_id", librarySelect.value);
        data.append("preset", preset);
        data.append("params", JSON.stringify(changedParams()));
        if (seedValue !== null) data.append("seed", String(seedValue));
        if (targetFile) data.append("target", targetFile, targetFile.name);
        else data.append("target_id", targetId);
        job = await api("/collages", { method: "POST", form: data });
      }
      location.hash = `#/collages/${job.id}`;
    } catch (error) {
      const name = error.details && error.details.parameter;
      const field = name && fields.get(name);
      if (field) {
        advanced.open = true;
        field.error.textContent = error.message;
        field.error.hidden = false;
        field.input.setAttribute("aria-invalid", "true");
        field.input.focus();
      }
      formError.textContent = error.message;
      formError.hidden = false;
      submit.disabled = false;
    }
  });

  mount(view, from ? "Tweak and rerun" : "New collage",
    h("h1", null, from ? "Tweak and rerun" : "New collage"),
    h("p", { class: "lede" }, "A picture made of your own photos: a few large tiles, cut along the photos' own edges."),
    form);
  fillLibraries(wanted);
  showPreset();
  validate();
  const onWorkspace = () => {
    if (!session.user) return;
    api("/libraries?limit=200").then((fresh) => {
      libraries.items = fresh.items;
      fillLibraries(null);
      validate();
    }).catch((error) => toast(error.message, "error"));
  };
  sessionEvents.addEventListener("change", onWorkspace);
  return () => sessionEvents.removeEventListener("change", onWorkspace);
}
