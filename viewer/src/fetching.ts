// Fetching bundle parts with messages that name the part (404 / refused / truncated /
// corrupt), and the bundle's CRC-32 checks (bundle.json "files", btf.json "crc32").
import { BundleError } from './errors';

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

/** zlib.crc32 of bytes, as 8 lowercase hex digits. */
export function crc32Hex(bytes: Uint8Array): string {
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return ((c ^ 0xffffffff) >>> 0).toString(16).padStart(8, '0');
}

async function get(url: string, part: string): Promise<Response> {
  let res: Response;
  try {
    res = await fetch(url, { cache: 'no-store' });
  } catch (e) {
    throw new BundleError(part, `could not be fetched (${(e as Error).message}); is \`takigi view\` still running?`);
  }
  if (res.status === 404) throw new BundleError(part, 'missing from the bundle; rebuild it (`takigi scene build`) or restore the file');
  if (res.status === 403) throw new BundleError(part, 'refused by the server: the path leaves the bundle directory; bundle paths must be relative and inside it');
  if (!res.ok) throw new BundleError(part, `HTTP ${res.status} ${await res.text()}`);
  return res;
}

export interface FileCheck { bytes?: number; crc32?: string }

export async function fetchBytes(url: string, part: string, check?: FileCheck): Promise<ArrayBuffer> {
  const buf = await (await get(url, part)).arrayBuffer();
  if (check?.bytes !== undefined && buf.byteLength !== check.bytes)
    throw new BundleError(part, `has ${buf.byteLength} bytes, the bundle says ${check.bytes}: truncated or replaced; rebuild the bundle`);
  if (check?.crc32) {
    const crc = crc32Hex(new Uint8Array(buf));
    if (crc !== check.crc32.toLowerCase())
      throw new BundleError(part, `CRC-32 ${crc} does not match the bundle's ${check.crc32}: the file is corrupt; rebuild the bundle`);
  }
  return buf;
}

export async function fetchJson(url: string, part: string, check?: FileCheck): Promise<any> {
  const buf = await fetchBytes(url, part, check);
  try {
    return JSON.parse(new TextDecoder().decode(buf));
  } catch (e) {
    throw new BundleError(part, `is not valid JSON (${(e as Error).message}); rebuild the bundle`);
  }
}

/** Validation helpers: each names the entry and what was expected. */
export function req<T = any>(obj: any, key: string, part: string, kind: 'string' | 'number' | 'object' | 'array' | 'boolean'): T {
  const v = obj?.[key];
  const ok = kind === 'array' ? Array.isArray(v) : kind === 'object' ? v !== null && typeof v === 'object' && !Array.isArray(v) : typeof v === kind;
  if (!ok) throw new BundleError(part, `entry "${key}" ${v === undefined ? 'is missing' : `must be ${kind === 'array' ? 'an' : 'a'} ${kind}, got ${JSON.stringify(v)?.slice(0, 60)}`}`);
  return v as T;
}

export function vec3(obj: any, key: string, part: string): [number, number, number] {
  const v = req<number[]>(obj, key, part, 'array');
  if (v.length !== 3 || !v.every((x) => typeof x === 'number' && Number.isFinite(x)))
    throw new BundleError(part, `entry "${key}" must be 3 finite numbers, got ${JSON.stringify(v).slice(0, 60)}`);
  return [v[0], v[1], v[2]];
}
