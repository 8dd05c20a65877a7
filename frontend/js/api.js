// The REST API client: JSON in and out, errors as ApiError with the server's code and message.
// The session is an HttpOnly cookie the browser sends by itself; every request that changes
// something also carries the CSRF token (X-CSRF-Token), kept here in memory only.

export class ApiError extends Error {
  /** @param {number} status @param {{code?: string, message?: string, details?: object}} error */
  constructor(status, error, retryAfter = null) {
    super(error.message || `request failed (${status})`);
    this.status = status;
    this.code = error.code || "error";
    this.details = error.details || {};
    /** Seconds to wait (from Retry-After), when the server said so. */
    this.retryAfter = retryAfter;
  }
}

let csrfToken = null;

/** Remember the CSRF token from /auth/login, /auth/signup or /auth/me (null when signed out). */
export function setCsrfToken(token) {
  csrfToken = token || null;
}

const SAFE = new Set(["GET", "HEAD", "OPTIONS"]);
/** Answers whose 401 is the answer itself, not an expired session. */
const NO_REDIRECT = ["/auth/login", "/auth/signup", "/auth/me", "/auth/logout"];

/**
 * A 401 means the session is gone: say so (the session module listens) and go to the
 * login page, coming back to where we were.
 */
function unauthorized(path) {
  if (NO_REDIRECT.some((p) => path.startsWith(p))) return;
  setCsrfToken(null);
  window.dispatchEvent(new CustomEvent("pc-unauthorized"));
  const here = location.hash || "#/";
  if (/^#\/(login|signup)\b/.test(here)) return;
  location.hash = `#/login?next=${encodeURIComponent(here)}`;
}

function retryAfter(value) {
  const seconds = Number(value);
  return value && Number.isFinite(seconds) ? seconds : null;
}

async function parse(response, path) {
  const type = response.headers.get("content-type") || "";
  const body = type.includes("json") ? await response.json() : null;
  if (!response.ok) {
    if (response.status === 401) unauthorized(path);
    throw new ApiError(response.status, (body && body.error) || { message: response.statusText },
      retryAfter(response.headers.get("retry-after")));
  }
  return body;
}

/**
 * @param {string} path
 * @param {{method?: string, json?: any, form?: FormData, signal?: AbortSignal}} [options]
 */
export async function api(path, { method = "GET", json, form, signal } = {}) {
  const init = { method, signal, credentials: "same-origin", headers: { Accept: "application/json" } };
  if (!SAFE.has(method) && csrfToken) init.headers["X-CSRF-Token"] = csrfToken;
  if (json !== undefined) {
    init.body = JSON.stringify(json);
    init.headers["Content-Type"] = "application/json";
  } else if (form) {
    init.body = form;
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (error) {
    throw new ApiError(0, { code: "network", message: "the service does not answer; check your connection" });
  }
  return parse(response, path);
}

/**
 * POST a multipart form with upload progress (fetch has none): resolves with the JSON answer.
 * @param {string} url @param {FormData} form @param {(fraction: number) => void} onProgress
 */
export function uploadForm(url, form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", url);
    xhr.responseType = "json";
    xhr.setRequestHeader("Accept", "application/json");
    if (csrfToken) xhr.setRequestHeader("X-CSRF-Token", csrfToken);
    xhr.upload.addEventListener("progress", (event) => {
      if (event.lengthComputable) onProgress(event.loaded / event.total);
    });
    xhr.addEventListener("load", () => {
      const body = xhr.response;
      if (xhr.status >= 200 && xhr.status < 300) {
        resolve(body);
        return;
      }
      if (xhr.status === 401) unauthorized(url);
      reject(new ApiError(xhr.status, (body && body.error) || { message: `upload failed (${xhr.status})` },
        retryAfter(xhr.getResponseHeader("Retry-After"))));
    });
    xhr.addEventListener("error", () => reject(new ApiError(0, { code: "network", message: "the upload was interrupted" })));
    xhr.send(form);
  });
}

let schemaPromise = null;
/** The engine's parameter schema (cached for the page's life). */
export function paramSchema() {
  schemaPromise ||= api("/params/schema").catch((error) => { schemaPromise = null; throw error; });
  return schemaPromise;
}
