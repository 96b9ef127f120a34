//! Summary statistics of normalised geodesic errors and Correspondence Quality Characteristic (CQC) curves.
//!
//! The CQC curve of a set of errors `e_1..e_n` is `F(r) = #{i : e_i <= r} / n`, the fraction of matches whose
//! normalised geodesic error is at most `r` (Kim, Lipman, Funkhouser 2011, "Blended intrinsic maps"; the
//! Princeton protocol). It is sampled on `r in [0, 0.25]`.
//!
//! Non-finite errors (`NaN`, `inf`) count as failed matches: they are treated as `+inf`, lie beyond every
//! threshold, and make `mean`, `p99`, `max` infinite when present.

use serde::Serialize;

/// The upper end of the CQC range used by the Princeton protocol and the seed paper (NGE units).
pub const CQC_MAX_R: f64 = 0.25;

/// Statistics of a set of normalised geodesic errors (NGE, dimensionless: distance / sqrt(area)).
///
/// Percentiles use linear interpolation between order statistics (position `(n - 1) q` in the sorted array,
/// numpy's default). For an empty input `count` is 0 and every other field is `NaN` (serialised as `null`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorSummary {
    /// Number of errors summarised.
    pub count: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// 50th percentile.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest error.
    pub max: f64,
    /// CQC at r = 0.025: fraction of errors `<= 0.025`.
    pub cqc_025: f64,
    /// CQC at r = 0.05.
    pub cqc_05: f64,
    /// CQC at r = 0.10.
    pub cqc_10: f64,
    /// Normalised area under the CQC curve on `[0, 0.25]`: `(1/0.25) * integral_0^0.25 F(r) dr`, in `[0, 1]`
    /// (1 = every error is 0). Computed exactly as `mean_i max(0, 1 - e_i / 0.25)`, not by sampling.
    pub cqc_area: f64,
}

/// Errors with non-finite values replaced by `+inf`, sorted ascending.
fn sorted_errors(errors: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = errors.iter().map(|&e| if e.is_nan() { f64::INFINITY } else { e }).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Linear-interpolation percentile of a sorted, non-empty array; `q` in `[0, 1]`.
fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let h = (n - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    let frac = h - lo as f64;
    if frac == 0.0 || sorted[lo] == sorted[hi] {
        sorted[lo]
    } else {
        sorted[lo] + frac * (sorted[hi] - sorted[lo])
    }
}

/// Fraction of a sorted array that is `<= r`.
fn fraction_at_most(sorted: &[f64], r: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = sorted.partition_point(|&e| e <= r);
    k as f64 / sorted.len() as f64
}

/// Summarises normalised geodesic errors (any length; see [`ErrorSummary`] for the definitions).
pub fn summarize(errors: &[f64]) -> ErrorSummary {
    let s = sorted_errors(errors);
    if s.is_empty() {
        let nan = f64::NAN;
        return ErrorSummary {
            count: 0,
            mean: nan,
            median: nan,
            p95: nan,
            p99: nan,
            max: nan,
            cqc_025: nan,
            cqc_05: nan,
            cqc_10: nan,
            cqc_area: nan,
        };
    }
    let n = s.len() as f64;
    let mean = s.iter().sum::<f64>() / n;
    let cqc_area = s.iter().map(|&e| (1.0 - e / CQC_MAX_R).max(0.0)).sum::<f64>() / n;
    ErrorSummary {
        count: s.len(),
        mean,
        median: percentile_sorted(&s, 0.5),
        p95: percentile_sorted(&s, 0.95),
        p99: percentile_sorted(&s, 0.99),
        max: s[s.len() - 1],
        cqc_025: fraction_at_most(&s, 0.025),
        cqc_05: fraction_at_most(&s, 0.05),
        cqc_10: fraction_at_most(&s, 0.10),
        cqc_area,
    }
}

/// Samples the CQC curve `F(r)` at `samples` equally spaced `r` from 0 to `max_r` inclusive.
///
/// - `errors`: normalised geodesic errors (any length).
/// - `max_r`: end of the range (the protocol uses [`CQC_MAX_R`] = 0.25); negative or non-finite values give
///   an empty curve.
/// - `samples`: number of points; 1 gives the single point `(max_r, F(max_r))`, 0 an empty curve.
///
/// Returns `(r, F(r))` pairs, `r` ascending, `F` non-decreasing in `[0, 1]` (`NaN` for no errors).
pub fn cqc_curve(errors: &[f64], max_r: f64, samples: usize) -> Vec<(f64, f64)> {
    if samples == 0 || !max_r.is_finite() || max_r < 0.0 {
        return Vec::new();
    }
    let s = sorted_errors(errors);
    if samples == 1 {
        return vec![(max_r, fraction_at_most(&s, max_r))];
    }
    (0..samples)
        .map(|j| {
            let r = max_r * j as f64 / (samples - 1) as f64;
            (r, fraction_at_most(&s, r))
        })
        .collect()
}

/// A CQC curve as CSV text: the header `r,fraction` and one `r,F(r)` line per sample.
pub fn cqc_csv(curve: &[(f64, f64)]) -> String {
    let mut out = String::from("r,fraction\n");
    for &(r, f) in curve {
        out.push_str(&format!("{r},{f}\n"));
    }
    out
}

/// Escapes text for XML element content and attribute values.
fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Line colours of successive curves (colour-blind friendly, Okabe-Ito).
const PALETTE: [&str; 8] = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442"];

/// A self-contained SVG plot of one or more CQC curves.
///
/// - `curves`: `(label, points)` per curve, points `(r, F(r))` as from [`cqc_curve`]. The x axis spans
///   `[0, max r over all curves]` (0.25 when there are no points), the y axis `[0, 100]` percent.
///
/// Returns an SVG 1.1 document (640 x 420 user units) with axes, ticks, axis labels ("NGE r" and
/// "% correct matches"), one `<polyline>` per curve and a legend. Labels are XML-escaped; non-finite points are
/// skipped.
pub fn cqc_svg(curves: &[(&str, &[(f64, f64)])]) -> String {
    let (w, h) = (640.0, 420.0);
    let (left, right, top, bottom) = (70.0, 20.0, 20.0, 60.0);
    let pw = w - left - right;
    let ph = h - top - bottom;
    let xmax = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.0))
        .filter(|r| r.is_finite() && *r > 0.0)
        .fold(0.0f64, f64::max);
    let xmax = if xmax > 0.0 { xmax } else { CQC_MAX_R };
    let sx = |r: f64| left + pw * (r / xmax).clamp(0.0, 1.0);
    let sy = |f: f64| top + ph * (1.0 - f.clamp(0.0, 1.0));

    let mut s = String::new();
    s.push_str(&format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n"
    ));
    s.push_str(&format!("<rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"));
    // Grid and ticks.
    for k in 0..=5 {
        let r = xmax * k as f64 / 5.0;
        let x = sx(r);
        s.push_str(&format!(
            "<line x1=\"{x:.2}\" y1=\"{top}\" x2=\"{x:.2}\" y2=\"{:.2}\" stroke=\"#dddddd\"/>\n",
            top + ph
        ));
        s.push_str(&format!(
            "<text x=\"{x:.2}\" y=\"{:.2}\" text-anchor=\"middle\">{}</text>\n",
            top + ph + 18.0,
            trim_number(r)
        ));
    }
    for k in 0..=5 {
        let f = k as f64 / 5.0;
        let y = sy(f);
        s.push_str(&format!(
            "<line x1=\"{left}\" y1=\"{y:.2}\" x2=\"{:.2}\" y2=\"{y:.2}\" stroke=\"#dddddd\"/>\n",
            left + pw
        ));
        s.push_str(&format!(
            "<text x=\"{:.2}\" y=\"{:.2}\" text-anchor=\"end\">{}</text>\n",
            left - 6.0,
            y + 4.0,
            (f * 100.0).round()
        ));
    }
    // Axes.
    s.push_str(&format!(
        "<line x1=\"{left}\" y1=\"{:.2}\" x2=\"{:.2}\" y2=\"{:.2}\" stroke=\"black\"/>\n",
        top + ph,
        left + pw,
        top + ph
    ));
    s.push_str(&format!("<line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{:.2}\" stroke=\"black\"/>\n", top + ph));
    s.push_str(&format!(
        "<text x=\"{:.2}\" y=\"{:.2}\" text-anchor=\"middle\">normalised geodesic error r</text>\n",
        left + pw / 2.0,
        h - 18.0
    ));
    s.push_str(&format!(
        "<text x=\"18\" y=\"{:.2}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {:.2})\">% correct matches</text>\n",
        top + ph / 2.0,
        top + ph / 2.0
    ));
    // Curves and legend.
    for (i, (label, pts)) in curves.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let points: Vec<String> = pts
            .iter()
            .filter(|(r, f)| r.is_finite() && f.is_finite())
            .map(|&(r, f)| format!("{:.2},{:.2}", sx(r), sy(f)))
            .collect();
        s.push_str(&format!(
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>\n",
            points.join(" ")
        ));
        let ly = top + ph - 12.0 - 18.0 * (curves.len() - 1 - i) as f64;
        let lx = left + pw - 170.0;
        s.push_str(&format!(
            "<line x1=\"{lx:.2}\" y1=\"{ly:.2}\" x2=\"{:.2}\" y2=\"{ly:.2}\" stroke=\"{colour}\" stroke-width=\"2\"/>\n",
            lx + 24.0
        ));
        s.push_str(&format!("<text x=\"{:.2}\" y=\"{:.2}\">{}</text>\n", lx + 30.0, ly + 4.0, xml_escape(label)));
    }
    s.push_str("</svg>\n");
    s
}

/// Formats a tick value without trailing zeros (0.05, 0.1, 0.25).
fn trim_number(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() { "0".to_string() } else { s.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_interpolates() {
        let s = [0.0, 1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile_sorted(&s, 0.5), 2.0);
        assert!((percentile_sorted(&s, 0.95) - 3.8).abs() < 1e-12);
        assert_eq!(percentile_sorted(&[7.0], 0.3), 7.0);
    }

    #[test]
    fn trim() {
        assert_eq!(trim_number(0.05), "0.05");
        assert_eq!(trim_number(0.0), "0");
        assert_eq!(trim_number(0.25), "0.25");
    }

    #[test]
    fn escape() {
        assert_eq!(xml_escape("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
