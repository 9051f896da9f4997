//! `report.md`: the report's [`Block`]s as Markdown.

use super::doc::Block;

/// The Markdown text of `blocks`: every block followed by a blank line; plots are a pointer to
/// `report.html`.
pub fn render(blocks: &[Block]) -> String {
    let mut md = String::new();
    for b in blocks {
        match b {
            Block::Heading(level, text) => {
                md.push_str(&"#".repeat(usize::from(*level)));
                md.push(' ');
                md.push_str(text);
                md.push('\n');
            }
            Block::Para(text) | Block::Note(text) => {
                md.push_str(text);
                md.push('\n');
            }
            Block::List(items) => {
                for i in items {
                    md.push_str("- ");
                    md.push_str(i);
                    md.push('\n');
                }
            }
            Block::Table { head, rows } => {
                row(&mut md, head);
                md.push('|');
                md.push_str(&"---|".repeat(head.len()));
                md.push('\n');
                for r in rows {
                    row(&mut md, r);
                }
            }
            Block::Plots(_) => md.push_str("Plots: see `report.html`.\n"),
            Block::Figure { caption, .. } => {
                md.push_str(caption);
                md.push('\n');
            }
        }
        md.push('\n');
    }
    md
}

fn row(md: &mut String, cells: &[String]) {
    md.push_str("| ");
    md.push_str(&cells.join(" | "));
    md.push_str(" |\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_block_kind() {
        let md = render(&[
            Block::Heading(2, "e (`toy/line`)".into()),
            Block::Para("Intro:".into()),
            Block::Table {
                head: vec!["a".into(), "b".into()],
                rows: vec![vec!["1".into(), "**2**".into()]],
            },
            Block::List(vec!["x".into(), "y".into()]),
            Block::Note("n".into()),
            Block::Plots(vec!["<svg/>".into()]),
        ]);
        assert_eq!(
            md,
            "## e (`toy/line`)\n\nIntro:\n\n| a | b |\n|---|---|\n| 1 | **2** |\n\n- x\n- y\n\n\
             n\n\nPlots: see `report.html`.\n\n"
        );
    }
}
