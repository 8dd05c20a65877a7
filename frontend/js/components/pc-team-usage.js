// <pc-team-usage>: a team's quotas and what it uses of them (storage, photos, collages
// running), each as a labelled meter. Set `team` (as GET /teams/{id} answers).
import { formatBytes, h } from "../ui.js";

/** One quota: its label, "used of max" (or "(no limit)") and a meter, full from 90 %. */
function quota(label, used, max, format = String) {
  const limited = max !== null && max !== undefined;
  const percent = limited && max > 0 ? Math.min(100, (used / max) * 100) : 0;
  const text = limited ? `${format(used)} of ${format(max)}` : `${format(used)} (no limit)`;
  const meter = h("div", { class: "progress", role: "meter", "aria-label": label, "aria-valuemin": "0",
    "aria-valuemax": String(limited ? max : used), "aria-valuenow": String(used), "aria-valuetext": text },
  h("div", { class: `progress-fill${percent >= 90 ? " full" : ""}`, style: `width: ${percent}%` }));
  return h("div", { class: "quota" }, h("div", { class: "quota-line" }, h("span", null, label), h("span", { class: "muted" }, text)), meter);
}

class PcTeamUsage extends HTMLElement {
  /** @param {object} team the team as GET /teams/{id} answers */
  set team(team) {
    const q = team.quotas || {};
    const u = team.usage || {};
    this.replaceChildren(h("section", { class: "panel", "aria-labelledby": "usage-heading" },
      h("h2", { id: "usage-heading" }, "Quotas and usage"),
      quota("Storage", u.storage_bytes || 0, q.max_storage_bytes, formatBytes),
      quota("Photos", u.photos || 0, q.max_photos, (n) => n.toLocaleString()),
      quota("Collages running", u.active_jobs || 0, q.max_concurrent_jobs)));
  }
}

customElements.define("pc-team-usage", PcTeamUsage);
