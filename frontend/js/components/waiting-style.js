// The stylesheet of the "while waiting" pieces (pc-eta, pc-error-legend, the pass
// lightbox), added to the page once by whichever of them is used first.
export function useWaitingStyle() {
  if (document.getElementById("waiting-css")) return;
  const link = document.createElement("link");
  link.id = "waiting-css";
  link.rel = "stylesheet";
  link.href = "/css/waiting.css";
  document.head.append(link);
}
