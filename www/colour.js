// Colour fields for the viewer. All colours are linear floats in [0, 1], #V*3.

/** Smooth colour field on a mesh: its position normalised to its bounding box, read as RGB. */
export function targetColours(positions) {
  const n = positions.length / 3;
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < n; i++) for (let d = 0; d < 3; d++) {
    const x = positions[3 * i + d];
    if (x < lo[d]) lo[d] = x;
    if (x > hi[d]) hi[d] = x;
  }
  const out = new Float32Array(3 * n);
  for (let i = 0; i < n; i++) for (let d = 0; d < 3; d++) {
    const span = hi[d] - lo[d];
    out[3 * i + d] = 0.05 + 0.9 * (span > 0 ? (positions[3 * i + d] - lo[d]) / span : 0.5);
  }
  return out;
}

/**
 * Pulls target colours back to the source through the forward map: source vertex i gets the barycentric
 * interpolation (weights bary[3i..3i+3]) of the colours of the corners of target face faces[i].
 */
export function pullBack(tgtColours, tgtIndices, faces, bary) {
  const n = faces.length;
  const out = new Float32Array(3 * n);
  for (let i = 0; i < n; i++) {
    const f = faces[i];
    for (let k = 0; k < 3; k++) {
      const v = tgtIndices[3 * f + k], w = bary[3 * i + k];
      for (let d = 0; d < 3; d++) out[3 * i + d] += w * tgtColours[3 * v + d];
    }
  }
  return out;
}

// A perceptually ordered map (viridis-like), a few stops, linearly interpolated.
const STOPS = [[0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551], [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]];
export function heat(t) {
  const x = Math.min(1, Math.max(0, t)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x)), f = x - i;
  return STOPS[i].map((a, d) => a + f * (STOPS[i + 1][d] - a));
}

/** Error heatmap: per-vertex error (NaN = no ground truth, shown grey) scaled to [0, 99th percentile]. */
export function errorColours(err) {
  const vals = Array.from(err).filter(Number.isFinite).sort((a, b) => a - b);
  const max = vals.length ? Math.max(1e-9, vals[Math.min(vals.length - 1, Math.floor(0.99 * vals.length))]) : 1;
  const out = new Float32Array(3 * err.length);
  for (let i = 0; i < err.length; i++) {
    const c = Number.isFinite(err[i]) ? heat(err[i] / max) : [0.5, 0.5, 0.5];
    out.set(c, 3 * i);
  }
  return { colours: out, max };
}

/** Draws the heat colour bar into a canvas (left = 0, right = max). */
export function drawColourBar(canvas) {
  const ctx = canvas.getContext('2d');
  for (let x = 0; x < canvas.width; x++) {
    const [r, g, b] = heat(x / (canvas.width - 1)).map((c) => Math.round(255 * c));
    ctx.fillStyle = `rgb(${r},${g},${b})`;
    ctx.fillRect(x, 0, 1, canvas.height);
  }
}
