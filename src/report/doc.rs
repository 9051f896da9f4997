//! The report's content, independent of its format: a list of [`Block`]s that
//! [`super::markdown`] writes as `report.md` and [`super::html`] as `report.html`, so both files
//! say the same thing.
//!
//! Text is written with two Markdown inline marks, `` `code` `` and `**bold**`; the HTML writer
//! renders them as `<code>` and `<b>`.

/// One block of the report.
#[derive(Clone, Debug, PartialEq)]
pub enum Block {
    /// A heading: level 1 (`#`, the suite) or 2 (`##`, an experiment).
    Heading(u8, String),
    /// A paragraph.
    Para(String),
    /// A paragraph set apart (a caveat on the numbers around it): grey in the HTML.
    Note(String),
    /// A bulleted list.
    List(Vec<String>),
    /// A table: its header cells and its rows.
    Table {
        /// The header cells.
        head: Vec<String>,
        /// The body rows, each as long as `head`.
        rows: Vec<Vec<String>>,
    },
    /// SVG plots: inline in the HTML; the Markdown points to the HTML.
    Plots(Vec<String>),
    /// One picture the page's width (an episode's animation): inline in the HTML with its
    /// caption; the Markdown has the caption.
    Figure {
        /// The SVG picture.
        svg: String,
        /// What it shows (Markdown inline marks).
        caption: String,
    },
}

/// What one experiment's sections add to the report: blocks in reading order, and plots, which
/// go together after the blocks.
#[derive(Clone, Debug, Default)]
pub struct Page {
    /// The blocks in reading order.
    pub blocks: Vec<Block>,
    /// SVG plots, placed after all the blocks.
    pub plots: Vec<String>,
}

impl Page {
    /// A paragraph.
    pub fn para(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Para(text.into()));
    }

    /// A note.
    pub fn note(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Note(text.into()));
    }

    /// A table.
    pub fn table(&mut self, head: Vec<String>, rows: Vec<Vec<String>>) {
        self.blocks.push(Block::Table { head, rows });
    }

    /// A paragraph introducing a table, then the table.
    pub fn text_table(
        &mut self,
        intro: impl Into<String>,
        head: Vec<String>,
        rows: Vec<Vec<String>>,
    ) {
        self.para(intro);
        self.table(head, rows);
    }

    /// A plot (SVG text).
    pub fn plot(&mut self, svg: String) {
        self.plots.push(svg);
    }

    /// The blocks, then the plots as one block where there are any.
    pub fn into_blocks(mut self) -> Vec<Block> {
        if !self.plots.is_empty() {
            self.blocks.push(Block::Plots(self.plots));
        }
        self.blocks
    }
}
