// Thin client for /api: session cookie + CSRF header, RFC 9457 problem documents as ApiError.

import { problemText } from "./words.js";

export class ApiError extends Error {
  constructor(status, problem) {
    const p = problem || {};
    super(problemText(status, p));
    this.status = status;
    this.problem = p;
  }
}

export function csrfToken() {
  const m = document.cookie.match(/(?:^|;\s*)refbike_csrf=([^;]+)/);
  return m ? decodeURIComponent(m[1]) : "";
}

function problemOf(text) {
  try {
    const p = JSON.parse(text);
    return p && typeof p === "object" && !Array.isArray(p) ? p : { detail: "the server's answer could not be read" };
  } catch { return { detail: text && text.length < 300 && !/[<{]/.test(text) ? text : "the server's answer could not be read" }; }
}

export async function api(path, { method = "GET", body, signal, raw = false } = {}) {
  const headers = {};
  if (method !== "GET" && method !== "HEAD") headers["X-CSRF-Token"] = csrfToken();
  let payload;
  if (body instanceof FormData) payload = body;
  else if (body !== undefined) { headers["Content-Type"] = "application/json"; payload = JSON.stringify(body); }
  const res = await fetch("/api" + path, { method, headers, body: payload, signal, credentials: "same-origin" });
  if (res.status === 401 && !path.startsWith("/auth/login")) {
    window.dispatchEvent(new CustomEvent("refbike:unauthenticated"));
  }
  if (!res.ok) throw new ApiError(res.status, problemOf(await res.text()));
  if (raw) return res;
  if (res.status === 204) return null;
  const type = res.headers.get("content-type") || "";
  return type.includes("json") ? res.json() : res.text();
}

// Upload with progress (fetch has no upload progress): onProgress(fraction 0..1).
export function upload(path, formData, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", "/api" + path);
    xhr.setRequestHeader("X-CSRF-Token", csrfToken());
    // onProgress(1) once every byte is sent; the server's parsing follows until the answer arrives
    xhr.upload.onprogress = (e) => { if (e.lengthComputable && e.loaded < e.total) onProgress(e.loaded / e.total); };
    xhr.upload.onload = () => onProgress(1);
    xhr.onload = () => {
      if (xhr.status >= 200 && xhr.status < 300) resolve(JSON.parse(xhr.responseText));
      else reject(new ApiError(xhr.status, problemOf(xhr.responseText)));
    };
    xhr.onerror = () => reject(new ApiError(0, { title: "Network error", detail: "the upload did not reach the server" }));
    xhr.send(formData);
  });
}

// Poll a job until it is terminal; onProgress(job) after each poll.
export async function waitForJob(jobId, onProgress, { interval = 300, signal } = {}) {
  for (;;) {
    const job = await api(`/jobs/${jobId}`, { signal });
    onProgress?.(job);
    if (["succeeded", "failed", "cancelled"].includes(job.status)) return job;
    await new Promise((r) => setTimeout(r, interval));
  }
}
