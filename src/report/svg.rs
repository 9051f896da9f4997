//! Small self-contained SVG charts: lines with interval bands, grouped bars with error bars,
//! horizontal interval plots. Every chart is plain SVG text, inlined in the HTML report.

use std::fmt::Write;

const W: f64 = 560.0;
const H: f64 = 320.0;
const ML: f64 = 64.0;
const MR: f64 = 150.0;
const MT: f64 = 30.0;
const MB: f64 = 44.0;

/// Series colours, colour-blind safe: Okabe & Ito's eight (black last), then Tableau 10's
/// others. A series' colour follows its name ([`colour`]), so a method or learner has the same
/// colour in every plot of a report, whichever others a plot shows.
pub const PALETTE: &[&str] = &[
    "#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#F0E442", "#000000",
    "#9467BD", "#8C564B", "#7F7F7F", "#BCBD22", "#17BECF", "#E377C2",
];

/// The names with a fixed colour: the EFT methods, then the learners of `eftb algos`; entry `i`
/// takes `PALETTE[i]` (the pale yellow goes to `policy`, which no plot draws thin).
const NAMED: &[&str] = &[
    "proposed", "without", "fce", "oracle", "eft", "td3", "policy", "qmix", "mappo", "maddpg",
    "ippo", "iql", "vdn", "iddpg",
];

/// The colour of the series called `name`: its fixed entry for a method or learner of
/// the fixed list (also as the first word of a longer label, e.g. `proposed n=3`), else one picked
/// from the palette by a hash of the name (FNV-1a), the same in every plot and every report.
pub fn colour(name: &str) -> &'static str {
    let key = name.split([' ', '(', '/']).next().unwrap_or(name);
    if let Some(i) = NAMED.iter().position(|&n| n == key) {
        return PALETTE[i % PALETTE.len()];
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    PALETTE[(h % PALETTE.len() as u64) as usize]
}

/// Escape text for SVG/HTML ([`eftb_api::xml_escape`]).
pub fn esc(s: &str) -> String {
    eftb_api::xml_escape(s)
}

/// A point with an optional interval.
#[derive(Clone, Copy, Debug)]
pub struct Pt {
    /// Position on the x axis, in data units.
    pub x: f64,
    /// Value, in data units.
    pub y: f64,
    /// Low end of the interval; NaN (not finite) draws no band or error bar.
    pub lo: f64,
    /// High end of the interval; NaN (not finite) draws no band or error bar.
    pub hi: f64,
}

/// One named line of a chart, its colour from its name ([`colour`]).
pub struct Series {
    /// Legend label.
    pub name: String,
    /// The points, in drawing order.
    pub points: Vec<Pt>,
}

struct Scale {
    min: f64,
    max: f64,
    a: f64,
    b: f64,
}

impl Scale {
    fn new(vals: impl Iterator<Item = f64>, a: f64, b: f64, zero: bool) -> Scale {
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals.filter(|v| v.is_finite()) {
            min = min.min(v);
            max = max.max(v);
        }
        if zero {
            min = min.min(0.0);
            max = max.max(0.0);
        }
        if !min.is_finite() {
            (min, max) = (0.0, 1.0);
        }
        if max - min < 1e-12 {
            let d = if min.abs() > 0.0 {
                min.abs() * 0.1
            } else {
                1.0
            };
            min -= d;
            max += d;
        }
        let pad = (max - min) * 0.05;
        Scale {
            min: min - pad,
            max: max + pad,
            a,
            b,
        }
    }

    fn map(&self, v: f64) -> f64 {
        self.a + (v - self.min) / (self.max - self.min) * (self.b - self.a)
    }

    fn ticks(&self) -> Vec<f64> {
        let span = self.max - self.min;
        let raw = span / 5.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| span / s <= 6.0)
            .unwrap_or(10.0 * mag);
        let mut t = (self.min / step).ceil() * step;
        let mut out = Vec::new();
        while t <= self.max + 1e-9 {
            out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
            t += step;
        }
        out
    }
}

/// Tick labels: integers when every tick is a whole number below 1e5 (`20`, not `20.0`, on an
/// axis that counts), else [`fmt_num`]'s.
fn tick_labels(ticks: &[f64]) -> Vec<String> {
    let whole = ticks.iter().all(|t| t.fract() == 0.0 && t.abs() < 1e5);
    ticks
        .iter()
        .map(|&t| if whole { format!("{t:.0}") } else { fmt_num(t) })
        .collect()
}

/// A tick or cell label with about 3 significant digits: `–` for NaN, `∞`, `12k` from 1e5 up.
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if v.is_nan() {
        "–".into()
    } else if v.is_infinite() {
        if v > 0.0 { "∞" } else { "-∞" }.into()
    } else if a == 0.0 {
        "0".into()
    } else if a >= 1e5 {
        format!("{:.0}k", v / 1e3)
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

fn frame(
    s: &mut String,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    xs: &Scale,
    ys: &Scale,
    xticks: bool,
) {
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="11"><rect width="{W}" height="{H}" fill="white"/><text x="{}" y="18" font-size="13" text-anchor="middle" font-weight="bold">{}</text>"#,
        (ML + W - MR) / 2.0,
        esc(title)
    );
    let yt = ys.ticks();
    for (t, label) in yt.iter().zip(tick_labels(&yt)) {
        let y = ys.map(*t);
        let _ = write!(
            s,
            r##"<line x1="{ML}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#e5e5e5"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
            W - MR,
            ML - 4.0,
            y + 4.0,
            label
        );
    }
    if xticks {
        let xt = xs.ticks();
        for (t, label) in xt.iter().zip(tick_labels(&xt)) {
            let x = xs.map(*t);
            let _ = write!(
                s,
                r#"<text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"#,
                H - MB + 14.0,
                label
            );
        }
    }
    let _ = write!(
        s,
        r#"<rect x="{ML}" y="{MT}" width="{}" height="{}" fill="none" stroke="black"/><text x="{}" y="{}" text-anchor="middle">{}</text><text transform="translate(14,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
        W - MR - ML,
        H - MT - MB,
        (ML + W - MR) / 2.0,
        H - 8.0,
        esc(xlabel),
        (MT + H - MB) / 2.0,
        esc(ylabel)
    );
}

fn legend(s: &mut String, names: &[String]) {
    for (i, n) in names.iter().enumerate() {
        let y = MT + 8.0 + i as f64 * 16.0;
        let c = colour(n);
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="12" height="10" fill="{c}"/><text x="{}" y="{}">{}</text>"#,
            W - MR + 8.0,
            y - 8.0,
            W - MR + 24.0,
            y + 1.0,
            esc(n)
        );
    }
}

/// Lines (mean) with shaded interval bands.
pub fn line_chart(title: &str, xlabel: &str, ylabel: &str, series: &[Series]) -> String {
    let pts = || series.iter().flat_map(|s| s.points.iter());
    let xs = Scale::new(pts().map(|p| p.x), ML, W - MR, false);
    let ys = Scale::new(pts().flat_map(|p| [p.y, p.lo, p.hi]), H - MB, MT, false);
    let mut s = String::new();
    frame(&mut s, title, xlabel, ylabel, &xs, &ys, true);
    for se in series {
        let c = colour(&se.name);
        let band: Vec<&Pt> = se
            .points
            .iter()
            .filter(|p| p.lo.is_finite() && p.hi.is_finite())
            .collect();
        if band.len() > 1 {
            let mut d = String::new();
            for (k, p) in band.iter().enumerate() {
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if k == 0 { "M" } else { "L" },
                    xs.map(p.x),
                    ys.map(p.hi)
                );
            }
            for p in band.iter().rev() {
                let _ = write!(d, "L{:.1},{:.1} ", xs.map(p.x), ys.map(p.lo));
            }
            let _ = write!(
                s,
                r#"<path d="{d}Z" fill="{c}" fill-opacity="0.18" stroke="none"/>"#
            );
        }
        let mut d = String::new();
        for (k, p) in se.points.iter().filter(|p| p.y.is_finite()).enumerate() {
            let _ = write!(
                d,
                "{}{:.1},{:.1} ",
                if k == 0 { "M" } else { "L" },
                xs.map(p.x),
                ys.map(p.y)
            );
        }
        let _ = write!(
            s,
            r#"<path d="{d}" fill="none" stroke="{c}" stroke-width="1.8"/>"#
        );
        if se.points.len() <= 12 {
            for p in &se.points {
                let _ = write!(
                    s,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{c}"/>"#,
                    xs.map(p.x),
                    ys.map(p.y)
                );
            }
        }
    }
    legend(
        &mut s,
        &series.iter().map(|x| x.name.clone()).collect::<Vec<_>>(),
    );
    s.push_str("</svg>");
    s
}

/// Grouped bars: one group per category, one bar per series, with interval whiskers.
pub fn bar_chart(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    categories: &[String],
    series: &[(String, Vec<Option<Pt>>)],
) -> String {
    let vals = series
        .iter()
        .flat_map(|(_, v)| v.iter().flatten().flat_map(|p| [p.y, p.lo, p.hi]));
    let ys = Scale::new(vals, H - MB, MT, true);
    let xs = Scale::new([0.0, 1.0].into_iter(), ML, W - MR, false);
    let mut s = String::new();
    frame(&mut s, title, xlabel, ylabel, &xs, &ys, false);
    let gw = (W - MR - ML) / categories.len().max(1) as f64;
    let bw = gw * 0.8 / series.len().max(1) as f64;
    let y0 = ys.map(0.0);
    for (g, cat) in categories.iter().enumerate() {
        let gx = ML + g as f64 * gw;
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#,
            gx + gw / 2.0,
            H - MB + 14.0,
            esc(cat)
        );
        for (k, (name, v)) in series.iter().enumerate() {
            let Some(p) = v.get(g).copied().flatten() else {
                continue;
            };
            let c = colour(name);
            let x = gx + gw * 0.1 + k as f64 * bw;
            let y = ys.map(p.y);
            let _ = write!(
                s,
                r#"<rect x="{x:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{c}"/>"#,
                y.min(y0),
                bw * 0.9,
                (y - y0).abs()
            );
            if p.lo.is_finite() && p.hi.is_finite() {
                let cx = x + bw * 0.45;
                let _ = write!(
                    s,
                    r#"<line x1="{cx:.1}" x2="{cx:.1}" y1="{:.1}" y2="{:.1}" stroke="black"/>"#,
                    ys.map(p.lo),
                    ys.map(p.hi)
                );
            }
        }
    }
    legend(
        &mut s,
        &series.iter().map(|x| x.0.clone()).collect::<Vec<_>>(),
    );
    s.push_str("</svg>");
    s
}

/// Horizontal intervals, one row per name (rliable's aggregate plots).
pub fn interval_chart(title: &str, xlabel: &str, rows: &[(String, Pt)]) -> String {
    let xs = Scale::new(
        rows.iter().flat_map(|(_, p)| [p.x, p.lo, p.hi]),
        ML + 60.0,
        W - MR + 100.0,
        false,
    );
    let h = MT + 26.0 * rows.len() as f64 + MB;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" viewBox="0 0 {W} {h}" font-family="sans-serif" font-size="11"><rect width="{W}" height="{h}" fill="white"/><text x="{}" y="18" font-size="13" text-anchor="middle" font-weight="bold">{}</text>"#,
        W / 2.0,
        esc(title)
    );
    let xt = xs.ticks();
    for (t, label) in xt.iter().zip(tick_labels(&xt)) {
        let x = xs.map(*t);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" x2="{x:.1}" y1="{MT}" y2="{:.1}" stroke="#e5e5e5"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            h - MB,
            h - MB + 14.0,
            label
        );
    }
    for (i, (name, p)) in rows.iter().enumerate() {
        let y = MT + 13.0 + i as f64 * 26.0;
        let c = colour(name);
        let _ = write!(
            s,
            r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
            ML + 52.0,
            y + 4.0,
            esc(name)
        );
        if p.lo.is_finite() && p.hi.is_finite() {
            let _ = write!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="14" fill="{c}" fill-opacity="0.45"/>"#,
                xs.map(p.lo),
                y - 7.0,
                (xs.map(p.hi) - xs.map(p.lo)).max(1.0)
            );
        }
        let _ = write!(
            s,
            r#"<line x1="{:.1}" x2="{:.1}" y1="{:.1}" y2="{:.1}" stroke="black" stroke-width="2"/>"#,
            xs.map(p.x),
            xs.map(p.x),
            y - 8.0,
            y + 8.0
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text></svg>"#,
        W / 2.0,
        h - 8.0,
        esc(xlabel)
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The legend's `(name, colour)` pairs of one chart.
    fn legend_colours(svg: &str) -> Vec<(String, String)> {
        svg.split(r#"height="10" fill=""#)
            .skip(1)
            .map(|part| {
                let colour = part[..7].to_string();
                let name = part.split('>').nth(2).unwrap().split('<').next().unwrap();
                (name.to_string(), colour)
            })
            .collect()
    }

    fn series(names: &[&str]) -> Vec<Series> {
        names
            .iter()
            .map(|n| Series {
                name: n.to_string(),
                points: vec![Pt {
                    x: 0.0,
                    y: 1.0,
                    lo: f64::NAN,
                    hi: f64::NAN,
                }],
            })
            .collect()
    }

    #[test]
    fn ticks_that_count_are_labelled_as_integers() {
        assert_eq!(tick_labels(&[0.0, 20.0, 40.0]), ["0", "20", "40"]);
        assert_eq!(tick_labels(&[-20.0, -15.0]), ["-20", "-15"]);
        assert_eq!(tick_labels(&[0.0, 2.5, 5.0]), ["0", "2.5", "5.0"]);
        assert_eq!(tick_labels(&[0.0, 200_000.0]), ["0", "200k"]);
        let pt = |x: f64| Pt {
            x,
            y: x / 2.0,
            lo: f64::NAN,
            hi: f64::NAN,
        };
        let counted = Series {
            name: "td3".into(),
            points: vec![pt(0.0), pt(20.0), pt(40.0)],
        };
        let chart = line_chart("t", "iterations", "y", &[counted]);
        assert!(
            chart.contains(">20</text>") && !chart.contains(">20.0<"),
            "{chart}"
        );
    }

    #[test]
    fn a_method_keeps_its_colour_whichever_others_a_plot_shows() {
        let all = line_chart(
            "t",
            "x",
            "y",
            &series(&["proposed", "fce", "without", "oracle"]),
        );
        let some = line_chart("t", "x", "y", &series(&["oracle", "without"]));
        let a = legend_colours(&all);
        let b = legend_colours(&some);
        assert_eq!(a.len(), 4);
        for (name, c) in &b {
            let (_, ca) = a.iter().find(|(n, _)| n == name).unwrap();
            assert_eq!(c, ca, "{name}");
        }
        // Every named method and learner has its own colour; a longer label keeps the first
        // word's; an unknown name gets the same colour every time.
        let mut cs: Vec<&str> = NAMED.iter().map(|n| colour(n)).collect();
        cs.sort();
        cs.dedup();
        assert_eq!(cs.len(), NAMED.len());
        assert_eq!(colour("proposed n=3"), colour("proposed"));
        assert_eq!(colour("mappo (rnn)"), colour("mappo"));
        // An unknown name: a palette colour that does not depend on the series beside it.
        let alone = legend_colours(&line_chart("t", "x", "y", &series(&["my_learner"])));
        let second = legend_colours(&line_chart("t", "x", "y", &series(&["td3", "my_learner"])));
        assert_eq!(alone[0], second[1]);
        assert!(PALETTE.contains(&colour("my_learner")));
        // The bars and the interval rows use the same colours.
        let bars = bar_chart(
            "t",
            "x",
            "y",
            &["n = 1".into()],
            &[("td3".into(), vec![None]), ("qmix".into(), vec![None])],
        );
        assert_eq!(
            legend_colours(&bars),
            vec![
                ("td3".to_string(), colour("td3").to_string()),
                ("qmix".to_string(), colour("qmix").to_string())
            ]
        );
    }
}
