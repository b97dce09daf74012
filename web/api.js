// The API client of the page: one place that knows the token, turns problem documents into errors a
// person can read, and builds websocket URLs (browsers cannot set headers on a websocket, so the
// token goes in `access_token`, as the server accepts).

const TOKEN_KEY = 'sitetwin-token';

/** An API answer that was not 2xx: `status` and the problem document's `detail`. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

export class Api {
  constructor() {
    // sessionStorage: the token lives as long as the tab, never on disk beyond it.
    this.token = sessionStorage.getItem(TOKEN_KEY) || '';
    /** Called with no argument when the server answers 401; the page asks for a token. */
    this.onUnauthorized = null;
  }

  setToken(token) {
    this.token = token;
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
  }

  headers(extra = {}) {
    return this.token ? { ...extra, Authorization: `Bearer ${this.token}` } : extra;
  }

  async request(method, path, { json, body, headers, signal } = {}) {
    const init = { method, headers: this.headers(headers), signal };
    if (json !== undefined) {
      init.body = JSON.stringify(json);
      init.headers['Content-Type'] = 'application/json';
    } else if (body !== undefined) {
      init.body = body;
    }
    const response = await fetch(path, init);
    if (!response.ok) throw await problem(response, this);
    return response;
  }

  async json(path, options) {
    const response = await this.request('GET', path, options);
    return response.json();
  }

  async arrayBuffer(path) {
    const response = await this.request('GET', path);
    return response.arrayBuffer();
  }

  async send(method, path, json) {
    const response = await this.request(method, path, { json });
    return response.status === 204 ? null : response.json();
  }

  /** `ws(s)://…path` with the token as `access_token`. */
  websocketUrl(path, params = {}) {
    const url = new URL(path, location.href);
    url.protocol = location.protocol === 'https:' ? 'wss:' : 'ws:';
    for (const [k, v] of Object.entries(params)) if (v !== undefined && v !== null && v !== '') url.searchParams.set(k, v);
    if (this.token) url.searchParams.set('access_token', this.token);
    return url.toString();
  }

  /**
   * Uploads a file as the raw request body (what the clouds endpoint takes), reporting progress:
   * fetch cannot report upload progress, XMLHttpRequest can.
   */
  upload(path, file, onProgress) {
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open('POST', path);
      xhr.setRequestHeader('Content-Type', 'application/octet-stream');
      if (this.token) xhr.setRequestHeader('Authorization', `Bearer ${this.token}`);
      xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded, e.total); };
      xhr.onerror = () => reject(new ApiError(0, 'the upload failed: the connection to the server was lost'));
      xhr.onload = () => {
        let doc = null;
        try { doc = JSON.parse(xhr.responseText); } catch { /* not JSON: reported below */ }
        if (xhr.status >= 200 && xhr.status < 300) resolve(doc);
        else {
          if (xhr.status === 401 && this.onUnauthorized) this.onUnauthorized();
          reject(new ApiError(xhr.status, doc?.detail || `the server answered ${xhr.status}`));
        }
      };
      xhr.send(file);
    });
  }
}

async function problem(response, api) {
  if (response.status === 401 && api.onUnauthorized) api.onUnauthorized();
  let detail = `${response.status} ${response.statusText}`;
  try {
    const doc = await response.json();
    detail = doc.detail || doc.title || detail;
  } catch { /* keep the status line */ }
  return new ApiError(response.status, detail);
}

/** Seconds since the epoch → `YYYY-MM-DD HH:MM:SS.s` UTC. */
export function utcText(t) {
  return new Date(t * 1000).toISOString().replace('T', ' ').slice(0, 21);
}

/** Seconds since the epoch → the value of a `datetime-local` input, read as UTC. */
export function toLocalInput(t) {
  return new Date(t * 1000).toISOString().slice(0, 19);
}

/** A `datetime-local` value, read as UTC → seconds since the epoch (NaN when empty or invalid). */
export function fromLocalInput(value) {
  return value ? Date.parse(`${value}Z`) / 1000 : NaN;
}

/** A small element builder: `el('td', {class: 'x'}, 'text', child…)`. */
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (k === 'dataset') Object.assign(e.dataset, v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  e.append(...children.filter((c) => c !== undefined && c !== null));
  return e;
}
