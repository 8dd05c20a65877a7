// <pc-eta>: "About 40 s left" while a collage runs. The worker sends an estimate with its
// stage, progress and pass events (eta_seconds, from the stage times it measured and
// recent collages'); between events this counts down by itself, once a second, and says
// "Almost done" when the count reaches the last few seconds. null: "Estimating the time
// left…". `update(seconds)` takes a new estimate, `stop()` hides it (the job ended).
import { useWaitingStyle } from "./waiting-style.js";

const TICK_MS = 1000;

/** "About 45 s left", "About 3 min left", "Almost done". */
export function etaText(seconds) {
  if (seconds === null || seconds === undefined) return "Estimating the time left…";
  if (seconds < 5) return "Almost done";
  if (seconds < 20) return `About ${Math.round(seconds)} s left`;
  if (seconds < 90) return `About ${Math.round(seconds / 5) * 5} s left`;
  return `About ${Math.round(seconds / 60)} min left`;
}

class PcEta extends HTMLElement {
  connectedCallback() {
    useWaitingStyle();
    this.classList.add("eta");
    // a timer: read on demand, not announced every second
    this.setAttribute("role", "timer");
    this.setAttribute("aria-label", "Time left");
    if (!this.textContent) this.textContent = etaText(null);
  }

  disconnectedCallback() { clearInterval(this.timer); }

  update(seconds) {
    if (this.stopped) return;
    this.hidden = false;
    this.estimate = seconds ?? null;
    this.at = performance.now();
    this.dataset.estimate = this.estimate === null ? "" : String(this.estimate);
    this.draw();
    clearInterval(this.timer);
    if (this.estimate !== null) this.timer = setInterval(() => this.draw(), TICK_MS);
  }

  draw() {
    const left = this.estimate === null ? null : Math.max(0, this.estimate - (performance.now() - this.at) / 1000);
    this.textContent = etaText(left);
  }

  stop() {
    this.stopped = true;
    clearInterval(this.timer);
    this.hidden = true;
  }
}

customElements.define("pc-eta", PcEta);
