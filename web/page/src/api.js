// The gateway's HTTP API (docs/web.md): JSON endpoints and two event streams.

// GET a JSON endpoint; throws an Error carrying the gateway's {error: {code, message}}.
export async function getJson(path, params = {}) {
  const query = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== undefined && v !== null && v !== '') query.set(k, v);
  const url = query.toString() ? `${path}?${query}` : path;
  let res;
  try {
    res = await fetch(url, { cache: 'no-store' });
  } catch (e) {
    const err = new Error('the gateway is unreachable');
    err.code = 'GATEWAY';
    throw err;
  }
  const body = await res.json().catch(() => ({}));
  if (!res.ok) {
    const err = new Error(body.error ? `${body.error.code}: ${body.error.message}` : `HTTP ${res.status}`);
    err.code = body.error ? body.error.code : `HTTP ${res.status}`;
    throw err;
  }
  return body;
}

// An event stream (Server-Sent Events); the browser reconnects it by itself after an error.
export function stream(path, params, onEvent, onError, onOpen) {
  const query = new URLSearchParams(params);
  const source = new EventSource(query.toString() ? `${path}?${query}` : path);
  source.onmessage = (m) => onEvent(JSON.parse(m.data));
  source.onerror = () => onError && onError();
  source.onopen = () => onOpen && onOpen();
  return source;
}
