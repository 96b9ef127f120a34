// Fetching a mesh named by a URL parameter: http(s) only, no credentials, no referrer, and a hard size limit
// checked against Content-Length and again while streaming (a server may omit or understate it).

/** Largest mesh file the page fetches or reads (bytes). */
export const MAX_MESH_BYTES = 64 * 1024 * 1024;

/**
 * Fetches `url` (absolute, or relative to `base`) and returns {bytes: Uint8Array, fileName}.
 * Throws an Error with a one-line reason on a bad URL, an HTTP error, or more than `limit` bytes.
 */
export async function fetchLimited(url, limit = MAX_MESH_BYTES, base = undefined) {
  let u;
  try { u = new URL(url, base); } catch (_) { throw new Error(`not a valid URL: ${url}`); }
  if (u.protocol !== 'https:' && u.protocol !== 'http:') throw new Error(`only http(s) URLs can be fetched, not ${u.protocol}`);
  const controller = new AbortController();
  let res;
  try {
    res = await fetch(u.href, { credentials: 'omit', referrerPolicy: 'no-referrer', signal: controller.signal, redirect: 'follow' });
  } catch (e) { throw new Error(`could not fetch ${u.href}: ${e.message}`); }
  if (!res.ok) throw new Error(`could not fetch ${u.href}: HTTP ${res.status}`);
  const declared = Number(res.headers.get('content-length'));
  if (Number.isFinite(declared) && declared > limit) {
    controller.abort();
    throw new Error(`${u.href} is too large (${declared} bytes; limit ${limit})`);
  }
  const chunks = [];
  let total = 0;
  if (res.body && res.body.getReader) {
    const reader = res.body.getReader();
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      total += value.byteLength;
      if (total > limit) {
        controller.abort();
        throw new Error(`${u.href} is too large (more than ${limit} bytes)`);
      }
      chunks.push(value);
    }
  } else {
    const buf = new Uint8Array(await res.arrayBuffer());
    if (buf.byteLength > limit) throw new Error(`${u.href} is too large (${buf.byteLength} bytes; limit ${limit})`);
    chunks.push(buf); total = buf.byteLength;
  }
  const bytes = new Uint8Array(total);
  let o = 0;
  for (const c of chunks) { bytes.set(c, o); o += c.byteLength; }
  const last = decodeURIComponent(u.pathname.split('/').filter(Boolean).pop() || 'mesh');
  return { bytes, fileName: last };
}
