//! A table as text cells, written as Markdown or as HTML from the one model, so that a page
//! and its Markdown cannot disagree.

use std::fmt::Write as _;

/// A header and rows of cells.
pub struct Grid {
    pub header: Vec<String>,
    pub rows: Vec<GridRow>,
}

pub enum GridRow {
    Cells(Vec<String>),
    /// The leading cells, then one note across the rest (`not built yet`).
    Note {
        lead: Vec<String>,
        note: &'static str,
    },
}

/// Text as HTML writes it.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Grid {
    pub fn markdown(&self) -> String {
        let mut out = format!("| {} |\n", self.header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(self.header.len()));
        for row in &self.rows {
            match row {
                GridRow::Cells(cells) => {
                    let _ = writeln!(out, "| {} |", cells.join(" | "));
                }
                GridRow::Note { lead, note } => {
                    let rest = self.header.len() - lead.len() - 1;
                    let _ = writeln!(
                        out,
                        "| {} | {note} |{}",
                        lead.join(" | "),
                        " |".repeat(rest)
                    );
                }
            }
        }
        out
    }

    pub fn html(&self) -> String {
        let cells = |tag: &str, cells: &[String]| -> String {
            cells
                .iter()
                .map(|c| format!("<{tag}>{}</{tag}>", escape(c)))
                .collect()
        };
        let mut out = format!("<table><tr>{}</tr>\n", cells("th", &self.header));
        for row in &self.rows {
            match row {
                GridRow::Cells(c) => {
                    let _ = writeln!(out, "<tr>{}</tr>", cells("td", c));
                }
                GridRow::Note { lead, note } => {
                    let _ = writeln!(
                        out,
                        "<tr>{}<td colspan=\"{}\" class=\"missing\">{}</td></tr>",
                        cells("td", lead),
                        self.header.len() - lead.len(),
                        escape(note)
                    );
                }
            }
        }
        out.push_str("</table>\n");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        let s = |v: &[&str]| v.iter().map(|c| c.to_string()).collect::<Vec<_>>();
        Grid {
            header: s(&["crop", "Set", "Task"]),
            rows: vec![
                GridRow::Cells(s(&["64", "a<b", "0.90"])),
                GridRow::Note {
                    lead: s(&["96"]),
                    note: "not built yet",
                },
            ],
        }
    }

    #[test]
    fn a_note_spans_the_cells_after_the_lead_in_both_forms() {
        assert_eq!(
            grid().markdown(),
            "| crop | Set | Task |\n|---|---|---|\n| 64 | a<b | 0.90 |\n| 96 | not built yet | |\n"
        );
        assert_eq!(
            grid().html(),
            "<table><tr><th>crop</th><th>Set</th><th>Task</th></tr>\n\
             <tr><td>64</td><td>a&lt;b</td><td>0.90</td></tr>\n\
             <tr><td>96</td><td colspan=\"2\" class=\"missing\">not built yet</td></tr>\n</table>\n"
        );
    }
}
