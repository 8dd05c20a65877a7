// Starts ReDoc on /redoc (a file, not an inline script). The spec URL and the style nonce
// (ReDoc's styled-components put it on the <style> elements they add) come from the page:
// <div id="redoc" data-spec-url data-nonce>.
"use strict";
(function () {
  const box = document.getElementById("redoc");
  Redoc.init(box.dataset.specUrl, { nonce: box.dataset.nonce }, box);
})();
