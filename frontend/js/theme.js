// The colour theme: the browser's (prefers-color-scheme) unless the person chose the other
// one with the header's switch, kept in localStorage. Choosing the browser's own theme again
// forgets the choice, so the page follows the browser once more. A classic script in
// <head>: the theme is set on <html data-theme> before the first paint.
(() => {
  const KEY = "photocollage.theme";
  const light = window.matchMedia("(prefers-color-scheme: light)");
  const browserTheme = () => (light.matches ? "light" : "dark");
  const storage = {
    get() { try { return localStorage.getItem(KEY); } catch { return null; } },
    set(value) { try { if (value) localStorage.setItem(KEY, value); else localStorage.removeItem(KEY); } catch { /* private mode */ } },
  };
  const chosen = () => { const v = storage.get(); return v === "light" || v === "dark" ? v : null; };

  function apply() {
    const theme = chosen() || browserTheme();
    document.documentElement.dataset.theme = theme;
    const button = document.getElementById("theme-switch");
    if (!button) return;
    button.setAttribute("aria-checked", String(theme === "light"));
    button.dataset.theme = theme;
    button.title = `${theme === "light" ? "Light" : "Dark"} theme, ${chosen() ? "your choice" : "as your browser is set"}`
      + ` — switch to ${theme === "light" ? "dark" : "light"}`;
  }

  apply();
  light.addEventListener("change", apply);
  document.addEventListener("DOMContentLoaded", () => {
    const button = document.getElementById("theme-switch");
    if (!button) return;
    button.addEventListener("click", () => {
      const next = document.documentElement.dataset.theme === "light" ? "dark" : "light";
      storage.set(next === browserTheme() ? null : next);
      apply();
    });
    apply();
  });
})();
