// The words for a collage's settings, one vocabulary for every page: the presets' names,
// each parameter's value in force and where it comes from (the default, the preset, or
// changed by you), and a job's settings in short ("Balanced, 2 settings changed").
// Labels and sentences come from GET /params/schema (title, x-help); the API name and the
// thesis's terms (description) go in a tooltip.

/** The presets from left (recognisable photos) to right (likeness), as on the slider. */
export const PRESETS = ["discernible", "balanced", "accurate"];
export const PRESET_NAMES = { discernible: "Discernible", balanced: "Balanced", accurate: "Accurate" };

export const presetName = (preset) => PRESET_NAMES[preset] || preset;

/** The label a person reads (the schema's title; the API name only if it has none). */
export const labelOf = (name, spec) => spec.title || name.replaceAll("_", " ");

/** The tooltip: the API name and the technical explanation. */
export const tooltipOf = (name, spec) => `${name}: ${spec.description}`;

/** "The settings changed": [{name, label, value, preset}] where `params` differ from `preset`'s. */
export function changedSettings(params, preset, schema) {
  const base = schema["x-presets"][preset];
  if (!base || !params) return [];
  return Object.entries(schema.properties)
    .filter(([name]) => name in params && name in base && params[name] !== base[name])
    .map(([name, spec]) => ({ name, label: labelOf(name, spec), value: params[name], preset: base[name] }));
}

/** "Balanced preset" or "Balanced, 2 settings changed". */
export function settingsSummary(params, preset, schema) {
  const n = changedSettings(params, preset, schema).length;
  if (!n) return `${presetName(preset)} preset`;
  return `${presetName(preset)}, ${n} ${n === 1 ? "setting" : "settings"} changed`;
}

/** "Passes 2 (preset 3), Collage size 384 (preset 1024)". */
export function changesText(changes) {
  return changes.map((c) => `${c.label} ${c.value} (preset ${c.preset})`).join(", ");
}

/**
 * The value in force of parameter `spec` and where it comes from: `raw` is what the person
 * typed ("" for nothing, or a value that is not valid: then the preset's is in force).
 * @returns {{value: number, source: "default"|"preset"|"changed", text: string}}
 */
export function inForce(spec, preset, presetValue, raw, valid) {
  const name = presetName(preset);
  if (raw !== "" && valid) {
    const value = Number(raw);
    if (value !== presetValue) {
      return { value, source: "changed", text: `In force: ${value}, changed by you (the ${name} preset's is ${presetValue}).` };
    }
  }
  if (presetValue !== spec.default) {
    return { value: presetValue, source: "preset", text: `In force: ${presetValue}, from the ${name} preset (default ${spec.default}).` };
  }
  return { value: presetValue, source: "default", text: `In force: ${presetValue}, the default.` };
}
