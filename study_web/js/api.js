// The page's one way to talk to the server. Writes carry a request id that
// survives a reload (localStorage), and are retried with the same id until the
// server confirms them: the server stores each request id once, so a retry of
// a write that did land returns what the first one did.

export class ApiError extends Error {
  constructor(status, body) {
    super(body?.detail || `the server answered ${status}`);
    this.status = status;
    this.errors = body?.errors || [];
    this.body = body || {};
  }
}

/** A random id (hex), for request ids and the like. */
export function randomId() {
  // crypto.randomUUID needs a secure context; getRandomValues works everywhere.
  const bytes = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

/** The request id for one write (say "choice:3"), the same across reloads until forgotten. */
export function requestId(scope, key) {
  const name = `rid:${scope}:${key}`;
  let id = localStorage.getItem(name);
  if (!id) {
    id = randomId();
    localStorage.setItem(name, id);
  }
  return id;
}

export function forgetRequestId(scope, key) {
  localStorage.removeItem(`rid:${scope}:${key}`);
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

export class Api {
  /**
   * @param {object} options
   * @param {(offline: boolean) => void} [options.onConnection] told when retries start and stop
   * @param {() => Record<string, string>} [options.headers] extra headers per request
   */
  constructor({ onConnection = () => {}, headers = () => ({}) } = {}) {
    this.onConnection = onConnection;
    this.headers = headers;
  }

  get(path) {
    return this.request("GET", path);
  }

  post(path, body) {
    return this.request("POST", path, body);
  }

  put(path, body) {
    return this.request("PUT", path, body);
  }

  /**
   * Resolve with the JSON answer; reject with ApiError on 4xx. Network failures and 5xx
   * are retried with backoff, or after the server's Retry-After when it sends one.
   */
  async request(method, path, body, { raw = false } = {}) {
    let delay = 500;
    for (let attempt = 0; ; attempt += 1) {
      let response;
      try {
        response = await fetch(path, {
          method,
          headers: {
            accept: "application/json",
            ...(body === undefined ? {} : { "content-type": "application/json" }),
            ...this.headers(),
          },
          body: body === undefined ? undefined : JSON.stringify(body),
          cache: "no-store",
        });
      } catch {
        response = null; // the connection failed: the request may or may not have landed
      }
      if (response && response.status < 500) {
        if (attempt > 0) this.onConnection(false);
        if (!response.ok) {
          const detail = await response.json().catch(() => ({}));
          throw new ApiError(response.status, detail);
        }
        return raw ? response : response.json();
      }
      this.onConnection(true);
      await sleep(retryAfter(response) ?? delay);
      delay = Math.min(delay * 2, 5000);
    }
  }
}

/**
 * How long a busy server (503) asked us to wait, in ms (at most a minute, spread a
 * little so that everyone it refused does not come back at the same instant); null
 * when it did not say.
 */
function retryAfter(response) {
  const header = response?.headers.get("retry-after");
  const seconds = header === null || header === undefined || header === "" ? NaN : Number(header);
  if (!Number.isFinite(seconds) || seconds < 0) return null;
  return Math.min(seconds, 60) * 1000 + Math.random() * 250;
}
