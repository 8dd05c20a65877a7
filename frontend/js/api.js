// The REST API client: JSON in and out, errors as ApiError with the server's code and message.

export class ApiError extends Error {
  /** @param {number} status @param {{code?: string, message?: string, details?: object}} error */
  constructor(status, error) {
    super(error.message || `request failed (${status})`);
    this.status = status;
    this.code = error.code || "error";
    this.details = error.details || {};
  }
}

async function parse(response) {
  const type = response.headers.get("content-type") || "";
  const body = type.includes("json") ? await response.json() : null;
  if (!response.ok) {
    throw new ApiError(response.status, (body && body.error) || { message: response.statusText });
  }
  return body;
}

/**
 * @param {string} path
 * @param {{method?: string, json?: any, form?: FormData, signal?: AbortSignal}} [options]
 */
export async function api(path, { method = "GET", json, form, signal } = {}) {
  const init = { method, signal, headers: { Accept: "application/json" } };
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
  return parse(response);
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
    xhr.upload.addEventListener("progress", (event) => {
      if (event.lengthComputable) onProgress(event.loaded / event.total);
    });
    xhr.addEventListener("load", () => {
      const body = xhr.response;
      if (xhr.status >= 200 && xhr.status < 300) resolve(body);
      else reject(new ApiError(xhr.status, (body && body.error) || { message: `upload failed (${xhr.status})` }));
    });
    xhr.addEventListener("error", () => reject(new ApiError(0, { code: "network", message: "the upload was interrupted" })));
    xhr.send(form);
  });
}

let schemaPromise = null;
/** The engine's parameter schema (cached for the page's life). */
export function paramSchema() {
  schemaPromise ||= api("/params/schema");
  return schemaPromise;
}
