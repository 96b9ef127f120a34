// Share links: the page state as URL parameters, read from the query string and the hash (the hash wins), and
// written into the hash (never sent to a server). Values are only ever parsed, never inserted as HTML.
//
//   src, tgt   sample:NAME | url:URL | file:NAME   (a bare http(s) URL also counts as url:)
//   grid       cube | equirect          flow   auto | gpu | cpu
//   refine     zoomout | none (spectral refinement of the maps; zoomout is the default and left out)
//   levels     comma-separated integers, coarse to fine     alpha  number > 0
//   turns      half | quarter (the turns tried besides the alignment's candidates; half is the default and
//              left out; quarter = QUARTER_TURN_OPTIONS)
//   cam        six numbers: camera position and orbit target (view units)
//   pick       s<vertex> or t<vertex>: a picked vertex of the source or target
//   match      0 = load but do not match automatically

const NUM = /^-?\d+(\.\d+)?(e[-+]?\d+)?$/i;

/**
 * The match options behind "half and quarter turns": the library's quarter turns (MatchOptions::quarter_turns,
 * off by default) with the second gate's margin (half_turn_coarse_margin) widened from 0.15 to 0.25, the
 * setting that mended TOSCA michael11 -> michael16 (docs/registration.md section 29; there the right quarter
 * turn's coarse curvature correlation is 0.208 below the best). On TOSCA a margin of 0.1-0.3 changes no half
 * turn's pick.
 */
export const QUARTER_TURN_OPTIONS = Object.freeze({ quarter_turns: true, half_turn_coarse_margin: 0.25 });

/** Parses an input descriptor; returns null when it is malformed. */
export function parseInput(value) {
  if (typeof value !== 'string' || value.length === 0 || value.length > 4096) return null;
  const m = /^(sample|url|file):(.+)$/s.exec(value);
  if (m) return { kind: m[1], [m[1] === 'url' ? 'url' : 'name']: m[2] };
  if (/^https?:\/\//i.test(value)) return { kind: 'url', url: value };
  return null;
}

export function formatInput(input) {
  if (!input) return null;
  if (input.kind === 'url') return `url:${input.url}`;
  return `${input.kind}:${input.name}`;
}

/** Reads the state from a location-like {search, hash}. Unknown or malformed values are dropped. */
export function readLink(loc) {
  const params = new URLSearchParams(loc.search || '');
  const hash = new URLSearchParams((loc.hash || '').replace(/^#/, ''));
  for (const [k, v] of hash) params.set(k, v);
  const out = {};
  for (const slot of ['src', 'tgt']) {
    const v = params.get(slot);
    if (v !== null) { const p = parseInput(v); if (p) out[slot] = p; }
  }
  const opts = {};
  const grid = params.get('grid');
  if (grid === 'cube' || grid === 'equirect') opts.grid = grid;
  const flow = params.get('flow');
  if (flow === 'auto' || flow === 'gpu' || flow === 'cpu') opts.flow = flow;
  const refine = params.get('refine');
  if (refine === 'zoomout' || refine === 'none') opts.refinement = refine;
  const levels = params.get('levels');
  if (levels && /^\d+(,\d+)*$/.test(levels)) opts.levels = levels.split(',').map(Number);
  const alpha = params.get('alpha');
  if (alpha && NUM.test(alpha) && Number(alpha) > 0) opts.alpha = Number(alpha);
  if (params.get('turns') === 'quarter') Object.assign(opts, QUARTER_TURN_OPTIONS);
  out.options = opts;
  const cam = params.get('cam');
  if (cam) {
    const v = cam.split(',').map(Number);
    if (v.length === 6 && v.every(Number.isFinite)) out.camera = v;
  }
  const pick = params.get('pick');
  const pm = pick && /^([st])(\d{1,9})$/.exec(pick);
  if (pm) out.pick = { slot: pm[1] === 's' ? 'src' : 'tgt', vertex: Number(pm[2]) };
  if (params.get('match') === '0') out.noMatch = true;
  return out;
}

/** Builds the hash part (without '#') for a state. */
export function writeLink({ src, tgt, options = {}, camera, pick }) {
  const p = new URLSearchParams();
  if (src) p.set('src', formatInput(src));
  if (tgt) p.set('tgt', formatInput(tgt));
  if (options.grid) p.set('grid', options.grid);
  if (options.flow) p.set('flow', options.flow);
  if (options.refinement) p.set('refine', options.refinement);
  if (options.levels && options.levels.length) p.set('levels', options.levels.join(','));
  if (options.alpha !== undefined) p.set('alpha', String(options.alpha));
  if (options.quarter_turns === true) p.set('turns', 'quarter');
  if (camera) p.set('cam', camera.map((x) => Number(x.toFixed(4))).join(','));
  if (pick) p.set('pick', `${pick.slot === 'src' ? 's' : 't'}${pick.vertex}`);
  return p.toString();
}
