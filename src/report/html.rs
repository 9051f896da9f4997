//! `report.html`: the report's [`Block`]s as one self-contained HTML page (the plots inline).

use super::doc::Block;
use super::svg::esc;

/// The page's style: up to 1400 px wide; plots two to a row, each scaled to half the page (one
/// to a row below 900 px), so they fill a wide page at a readable size.
const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:24px auto;padding:0 12px;color:#222}\
     table{border-collapse:collapse;margin:8px 0 16px}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}\
     th:first-child,td:first-child{text-align:left}\
     .plots{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:10px}\
     .plots svg{width:100%;height:auto}\
     @media (max-width:900px){.plots{grid-template-columns:1fr}}\
     .note{color:#555;font-size:90%}\
     figure{margin:8px 0 16px}figure svg{width:100%;height:auto}figcaption{color:#333;font-size:90%}";

/// The HTML page of `blocks`, titled `title`.
pub fn render(title: &str, blocks: &[Block]) -> String {
    let mut html = format!(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}</style></head><body>",
        esc(title)
    );
    for b in blocks {
        match b {
            Block::Heading(level, text) => {
                html.push_str(&format!("<h{level}>{}</h{level}>", inline(text)))
            }
            Block::Para(text) => html.push_str(&format!("<p>{}</p>", inline(text))),
            Block::Note(text) => html.push_str(&format!("<p class=\"note\">{}</p>", inline(text))),
            Block::List(items) => {
                html.push_str("<ul>");
                for i in items {
                    html.push_str(&format!("<li>{}</li>", inline(i)));
                }
                html.push_str("</ul>");
            }
            Block::Table { head, rows } => {
                html.push_str("<table><tr>");
                for h in head {
                    html.push_str(&format!("<th>{}</th>", inline(h)));
                }
                html.push_str("</tr>");
                for r in rows {
                    html.push_str("<tr>");
                    for c in r {
                        html.push_str(&format!("<td>{}</td>", inline(c)));
                    }
                    html.push_str("</tr>");
                }
                html.push_str("</table>");
            }
            Block::Figure { svg, caption } => html.push_str(&format!(
                "<figure>{svg}<figcaption>{}</figcaption></figure>",
                inline(caption)
            )),
            Block::Plots(plots) => {
                html.push_str("<div class=\"plots\">");
                for p in plots {
                    html.push_str(p);
                }
                html.push_str("</div>");
            }
        }
    }
    html.push_str("</body></html>\n");
    html
}

/// Escaped text with the Markdown inline marks rendered: `` `x` `` as `<code>x</code>` and
/// `**x**` as `<b>x</b>`; an unpaired mark stays as written.
pub fn inline(text: &str) -> String {
    let code = pairs(&esc(text), "`", "code");
    pairs(&code, "**", "b")
}

/// `text` with each pair of `mark`s around a span replaced by the `tag` element.
fn pairs(text: &str, mark: &str, tag: &str) -> String {
    let parts: Vec<&str> = text.split(mark).collect();
    let mut out = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i % 2 == 0 {
            out.push_str(p);
        } else if i + 1 < parts.len() {
            out.push_str(&format!("<{tag}>{p}</{tag}>"));
        } else {
            // An unpaired last mark.
            out.push_str(mark);
            out.push_str(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_marks_become_tags_and_text_is_escaped() {
        assert_eq!(
            inline("`paired.csv` has **p < 0.05** & more"),
            "<code>paired.csv</code> has <b>p &lt; 0.05</b> &amp; more"
        );
        assert_eq!(inline("a ` b"), "a ` b", "an unpaired mark stays");
        assert_eq!(inline("`a` ` b"), "<code>a</code> ` b");
        assert_eq!(inline("2 * 3"), "2 * 3");
        assert_eq!(inline("**a** and **b**"), "<b>a</b> and <b>b</b>");
    }

    #[test]
    fn every_block_kind() {
        let html = render(
            "Suite <s>",
            &[
                Block::Heading(1, "Suite `s`".into()),
                Block::Note("n".into()),
                Block::List(vec!["x".into()]),
                Block::Table {
                    head: vec!["a".into()],
                    rows: vec![vec!["**1**".into()]],
                },
                Block::Plots(vec!["<svg></svg>".into()]),
            ],
        );
        assert!(html.contains("<title>Suite &lt;s&gt;</title>"), "{html}");
        assert!(html
            .contains("<h1>Suite <code>s</code></h1><p class=\"note\">n</p><ul><li>x</li></ul>"));
        assert!(html.contains("<table><tr><th>a</th></tr><tr><td><b>1</b></td></tr></table>"));
        assert!(html.ends_with("<div class=\"plots\"><svg></svg></div></body></html>\n"));
    }
}
