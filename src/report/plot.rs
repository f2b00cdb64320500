//! The sweep report's figures, drawn with plotters once to SVG (inlined in the HTML page) and
//! once to PNG (for the results pages and other documents). A figure is a grid of panels (small
//! multiples: one per evaluation set and criterion) sharing one legend below them, so that no
//! legend covers data; swept values are categories, evenly spaced and labelled at their
//! centres; every text is measured and the figure sized to hold it.
//!
//! Text needs a font that every machine has: plotters' ab_glyph backend draws with egui's
//! embedded Ubuntu Light, registered once, so no system font is looked up.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::render::frames::write_rgb_png;

const FONT: &str = "sans-serif";
const PANEL_WIDTH: u32 = 440;
const PANEL_HEIGHT: u32 = 300;
const TITLE_SIZE: u32 = 18;
const CAPTION_SIZE: u32 = 15;
const LABEL_SIZE: u32 = 13;
const LEGEND_SIZE: u32 = 13;
const LEGEND_LINE: u32 = 22;
/// Space around the legend and between its entries, and the width of an entry's marker.
const LEGEND_PAD: u32 = 12;
const MARKER: u32 = 26;
/// A browser may draw the SVG's text in a wider face than the one measured here.
const TEXT_SLACK: f64 = 1.15;

/// Tableau's ten colours (matplotlib's default cycle): distinct and colour-blind aware.
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .unwrap_or_else(|_| panic!("the embedded font parses"));
    });
}

/// The width and height of `text` at `size` px, with room for a wider face.
fn text_size(text: &str, size: u32) -> (u32, u32) {
    register_font();
    let (w, h) = (FONT, size).into_font().box_size(text).unwrap_or((0, 0));
    ((w as f64 * TEXT_SLACK).ceil() as u32, h)
}

/// The largest size up to `size` (and at least 9 px) at which `text` fits in `width` px.
fn fitting_size(text: &str, size: u32, width: u32) -> u32 {
    (9..=size)
        .rev()
        .find(|&s| text_size(text, s).0 <= width)
        .unwrap_or(9)
}

/// One line of a panel: `(x, y, interval)` points, the interval drawn as a bar; `legend`
/// indexes the figure's legend (and so picks the colour).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub legend: usize,
    pub points: Vec<(f64, f64, Option<[f64; 2]>)>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum PanelKind {
    /// Values with interval bars over categories (`x` is a category's index); the series of
    /// one category stand side by side.
    Categories {
        categories: Vec<String>,
        y_range: [f64; 2],
        series: Vec<Series>,
    },
    /// Lines over a number (an epoch).
    Curves {
        y_range: [f64; 2],
        series: Vec<Series>,
    },
    /// Cells of values in [0, 1] (none: not built), columns and rows labelled.
    HeatMap {
        columns: Vec<String>,
        rows: Vec<String>,
        values: Vec<Vec<Option<f64>>>,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub kind: PanelKind,
}

/// Panels in a grid of `columns`, row by row, and the legend they share.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    pub title: String,
    pub columns: usize,
    pub panels: Vec<Panel>,
    pub legend: Vec<String>,
}

/// Where the parts of a figure go, in pixels.
#[derive(Clone, Debug, PartialEq)]
struct Layout {
    width: u32,
    height: u32,
    title_height: u32,
    rows: usize,
    /// The legend's entries as lines of `(entry, x)`.
    legend_lines: Vec<Vec<(usize, u32)>>,
}

impl Figure {
    fn layout(&self) -> Layout {
        let columns = self.columns.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(columns);
        let legend_widths: Vec<u32> = self
            .legend
            .iter()
            .map(|l| MARKER + 6 + text_size(l, LEGEND_SIZE).0 + LEGEND_PAD)
            .collect();
        let widest = legend_widths.iter().copied().max().unwrap_or(0);
        let title_width = text_size(&self.title, TITLE_SIZE).0 + 2 * LEGEND_PAD;
        let width = (columns as u32 * PANEL_WIDTH)
            .max(widest + 2 * LEGEND_PAD)
            .max(title_width.min(1600));
        let mut legend_lines: Vec<Vec<(usize, u32)>> = Vec::new();
        let mut x = LEGEND_PAD;
        for (i, &w) in legend_widths.iter().enumerate() {
            if legend_lines.is_empty() || x + w > width - LEGEND_PAD {
                legend_lines.push(Vec::new());
                x = LEGEND_PAD;
            }
            legend_lines.last_mut().unwrap().push((i, x));
            x += w;
        }
        let legend_height = if legend_lines.is_empty() {
            0
        } else {
            legend_lines.len() as u32 * LEGEND_LINE + LEGEND_PAD
        };
        let title_height = if self.title.is_empty() {
            0
        } else {
            TITLE_SIZE + 16
        };
        Layout {
            width,
            height: title_height + rows as u32 * PANEL_HEIGHT + legend_height,
            title_height,
            rows,
            legend_lines,
        }
    }

    /// Writes `<stem>.svg` and `<stem>.png`; returns the SVG text.
    pub fn write(&self, stem: &Path) -> Result<String> {
        register_font();
        let layout = self.layout();
        let (w, h) = (layout.width, layout.height);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            self.draw(&root, &layout)?;
            root.present().map_err(|e| anyhow!("{e}"))?;
        }
        std::fs::write(stem.with_extension("svg"), &svg)?;
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.draw(&root, &layout)?;
            root.present().map_err(|e| anyhow!("{e}"))?;
        }
        write_rgb_png(&stem.with_extension("png"), w as usize, h as usize, &rgb)?;
        Ok(svg)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, layout: &Layout) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing a plot: {e}");
        root.fill(&WHITE).map_err(err)?;
        let (top, rest) = root.split_vertically(layout.title_height);
        if layout.title_height > 0 {
            let size = fitting_size(&self.title, TITLE_SIZE, layout.width - 2 * LEGEND_PAD);
            top.draw_text(
                &self.title,
                &(FONT, size)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
                (layout.width as i32 / 2, layout.title_height as i32 / 2),
            )
            .map_err(err)?;
        }
        let (grid, legend) = rest.split_vertically(layout.rows as u32 * PANEL_HEIGHT);
        let columns = self.columns.clamp(1, self.panels.len().max(1));
        let cells = grid.split_evenly((layout.rows, columns));
        for (panel, area) in self.panels.iter().zip(&cells) {
            panel
                .draw(area)
                .map_err(|e| anyhow!("panel `{}`: {e}", panel.title))?;
        }
        for (line, entries) in layout.legend_lines.iter().enumerate() {
            let y = (LEGEND_PAD / 2 + line as u32 * LEGEND_LINE + LEGEND_LINE / 2) as i32;
            for &(i, x) in entries {
                let c = colour(i);
                let x = x as i32;
                legend
                    .draw(&PathElement::new(
                        vec![(x, y), (x + MARKER as i32, y)],
                        c.stroke_width(2),
                    ))
                    .map_err(err)?;
                legend
                    .draw(&Circle::new((x + MARKER as i32 / 2, y), 4, c.filled()))
                    .map_err(err)?;
                legend
                    .draw_text(
                        &self.legend[i],
                        &(FONT, LEGEND_SIZE)
                            .into_font()
                            .color(&BLACK)
                            .pos(Pos::new(HPos::Left, VPos::Center)),
                        (x + MARKER as i32 + 6, y),
                    )
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}

impl Panel {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
        let (width, _) = area.dim_in_pixel();
        let caption = fitting_size(&self.title, CAPTION_SIZE, width - 20);
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(&self.title, (FONT, caption))
            .margin(10)
            .margin_right(18)
            .x_label_area_size(42);
        match &self.kind {
            PanelKind::Categories {
                categories,
                y_range,
                series,
            } => {
                let n = categories.len().max(1);
                let label = fitting_size(
                    categories.iter().max_by_key(|c| c.len()).map_or("", |c| c),
                    LABEL_SIZE,
                    width.saturating_sub(80) / n as u32,
                );
                let mut chart = builder
                    .y_label_area_size(56)
                    .build_cartesian_2d(Categories(n), y_range[0]..y_range[1])
                    .map_err(err)?;
                chart
                    .configure_mesh()
                    .disable_x_mesh()
                    .y_labels(6)
                    .max_light_lines(1)
                    .x_desc(self.x_label.as_str())
                    .y_desc(self.y_label.as_str())
                    .x_label_formatter(&|x| {
                        categories
                            .get(x.round().max(0.0) as usize)
                            .cloned()
                            .unwrap_or_default()
                    })
                    .x_label_style((FONT, label))
                    .y_label_style((FONT, LABEL_SIZE))
                    .axis_desc_style((FONT, LABEL_SIZE))
                    .draw()
                    .map_err(err)?;
                // Side by side within a category, so that no interval hides another.
                let step = (0.6 / series.len().max(1) as f64).min(0.12);
                for (k, s) in series.iter().enumerate() {
                    let dx = (k as f64 - (series.len() as f64 - 1.0) / 2.0) * step;
                    let shifted: Vec<(f64, f64, Option<[f64; 2]>)> =
                        s.points.iter().map(|&(x, y, ci)| (x + dx, y, ci)).collect();
                    draw_series(&mut chart, colour(s.legend), &shifted).map_err(err)?;
                }
            }
            PanelKind::Curves { y_range, series } => {
                let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
                let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
                let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
                let mut chart = builder
                    .y_label_area_size(56)
                    .build_cartesian_2d(lo..hi.max(lo + 1e-9), y_range[0]..y_range[1])
                    .map_err(err)?;
                chart
                    .configure_mesh()
                    .max_light_lines(1)
                    .x_desc(self.x_label.as_str())
                    .y_desc(self.y_label.as_str())
                    .label_style((FONT, LABEL_SIZE))
                    .axis_desc_style((FONT, LABEL_SIZE))
                    .draw()
                    .map_err(err)?;
                for s in series {
                    chart
                        .draw_series(LineSeries::new(
                            s.points.iter().map(|p| (p.0, p.1)),
                            colour(s.legend).stroke_width(2),
                        ))
                        .map_err(err)?;
                }
            }
            PanelKind::HeatMap {
                columns,
                rows,
                values,
            } => {
                let widest_row = rows
                    .iter()
                    .map(|r| text_size(r, LABEL_SIZE).0)
                    .max()
                    .unwrap_or(0);
                let (nc, nr) = (columns.len().max(1), rows.len().max(1));
                let column_label = fitting_size(
                    columns.iter().max_by_key(|c| c.len()).map_or("", |c| c),
                    LABEL_SIZE,
                    width.saturating_sub(widest_row + 60) / nc as u32,
                );
                let mut chart = builder
                    .y_label_area_size(widest_row + 34)
                    .build_cartesian_2d(Categories(nc), Categories(nr))
                    .map_err(err)?;
                let pick = |labels: &[String], v: f64| {
                    labels
                        .get(v.round().max(0.0) as usize)
                        .cloned()
                        .unwrap_or_default()
                };
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc(self.x_label.as_str())
                    .y_desc(self.y_label.as_str())
                    .x_label_formatter(&|x| pick(columns, *x))
                    .y_label_formatter(&|y| pick(rows, *y))
                    .x_label_style((FONT, column_label))
                    .y_label_style((FONT, LABEL_SIZE))
                    .axis_desc_style((FONT, LABEL_SIZE))
                    .draw()
                    .map_err(err)?;
                for (j, row) in values.iter().enumerate() {
                    for (i, v) in row.iter().enumerate() {
                        let (x, y) = (i as f64, j as f64);
                        let fill = v.map_or(RGBColor(200, 200, 200), heat);
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                                fill.filled(),
                            )))
                            .map_err(err)?;
                        let text = v.map_or_else(|| "not built".to_string(), |v| format!("{v:.2}"));
                        chart
                            .draw_series(std::iter::once(Text::new(
                                text,
                                (x, y),
                                (FONT, 16)
                                    .into_font()
                                    .color(&BLACK)
                                    .pos(Pos::new(HPos::Center, VPos::Center)),
                            )))
                            .map_err(err)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// An axis of `n` categories, evenly spaced: category `i` sits at `i`, its cell spans
/// `i - 0.5 .. i + 0.5`, and its tick (the label) at its centre.
#[derive(Clone, Copy, Debug)]
struct Categories(usize);

impl Ranged for Categories {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value + 0.5) / self.0.max(1) as f64;
        limit.0 + ((limit.1 - limit.0) as f64 * t).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<f64> {
        (0..self.0).map(|i| i as f64).collect()
    }

    fn range(&self) -> Range<f64> {
        -0.5..self.0 as f64 - 0.5
    }
}

/// A series' line, interval bars and points.
fn draw_series<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    c: RGBColor,
    points: &[(f64, f64, Option<[f64; 2]>)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
    DB::ErrorType: 'static,
{
    let style = ShapeStyle::from(c).stroke_width(2);
    chart.draw_series(LineSeries::new(points.iter().map(|p| (p.0, p.1)), style))?;
    chart.draw_series(
        points.iter().filter_map(|&(x, y, ci)| {
            ci.map(|[a, b]| ErrorBar::new_vertical(x, a, y, b, style, 8))
        }),
    )?;
    chart.draw_series(
        points
            .iter()
            .map(|&(x, y, _)| Circle::new((x, y), 4, style.filled())),
    )?;
    Ok(())
}

/// Red (0) through amber to green (1).
fn heat(v: f64) -> RGBColor {
    let v = v.clamp(0.0, 1.0);
    let mix = |a: u8, b: u8, t: f64| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    if v < 0.5 {
        let t = v / 0.5;
        RGBColor(mix(230, 240, t), mix(80, 200, t), mix(70, 80, t))
    } else {
        let t = (v - 0.5) / 0.5;
        RGBColor(mix(240, 90, t), mix(200, 200, t), mix(80, 100, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rates(legend: Vec<String>) -> Figure {
        Figure {
            title: "Task success against crop_size".into(),
            columns: 2,
            panels: ["same-camera", "other-camera"]
                .into_iter()
                .map(|set| Panel {
                    title: format!("{set}, geometric"),
                    x_label: "build.crop_size".into(),
                    y_label: "task success rate".into(),
                    kind: PanelKind::Categories {
                        categories: vec!["64".into(), "128".into()],
                        y_range: [0.0, 1.0],
                        series: (0..legend.len())
                            .map(|i| Series {
                                legend: i,
                                points: vec![
                                    (0.0, 0.5, Some([0.3, 0.7])),
                                    (1.0, 0.8, Some([0.6, 0.9])),
                                ],
                            })
                            .collect(),
                    },
                })
                .collect(),
            legend,
        }
    }

    #[test]
    fn a_figure_is_written_as_svg_and_png_with_its_text() {
        let dir = std::env::temp_dir().join(format!("orchestrate-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let svg = rates(vec!["finetuned".into(), "base".into()])
            .write(&dir.join("rate"))
            .unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("crop_size") && svg.contains("finetuned"),
            "{svg}"
        );
        let png = std::fs::read(dir.join("rate.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let map = Figure {
            title: String::new(),
            columns: 1,
            legend: Vec::new(),
            panels: vec![Panel {
                title: "t".into(),
                x_label: "a".into(),
                y_label: "b".into(),
                kind: PanelKind::HeatMap {
                    columns: vec!["1".into(), "2".into()],
                    rows: vec!["x".into()],
                    values: vec![vec![Some(0.25), None]],
                },
            }],
        };
        let svg = map.write(&dir.join("map")).unwrap();
        assert!(svg.contains("not built") && svg.contains("0.25"), "{svg}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_legend_sits_below_the_panels_and_wraps_to_the_width() {
        let short = rates(vec!["finetuned".into(), "base".into()]).layout();
        assert_eq!(short.width, 2 * PANEL_WIDTH);
        assert_eq!(short.legend_lines.len(), 1);
        assert_eq!(
            short.height,
            short.title_height + PANEL_HEIGHT + LEGEND_LINE + LEGEND_PAD
        );
        let many: Vec<String> = (0..12)
            .map(|i| format!("finetuned, camera_jitter=on, camera={i}"))
            .collect();
        let wrapped = rates(many).layout();
        assert!(wrapped.legend_lines.len() > 1);
        for line in &wrapped.legend_lines {
            let &(last, x) = line.last().unwrap();
            let w = MARKER
                + 6
                + text_size(
                    &format!("finetuned, camera_jitter=on, camera={last}"),
                    LEGEND_SIZE,
                )
                .0;
            assert!(x + w <= wrapped.width, "entry {last} runs off the image");
        }
    }

    #[test]
    fn a_long_text_is_set_smaller_to_fit() {
        let long = "Fine-tuned GQCNN (peg), Table 1: the training camera's extrinsics (20 frames)";
        let size = fitting_size(long, CAPTION_SIZE, PANEL_WIDTH - 20);
        assert!(size < CAPTION_SIZE);
        assert!(text_size(long, size).0 <= PANEL_WIDTH - 20 || size == 9);
        assert_eq!(
            fitting_size("geometric", CAPTION_SIZE, PANEL_WIDTH),
            CAPTION_SIZE
        );
    }

    #[test]
    fn categories_sit_at_the_centres_of_equal_cells() {
        let axis = Categories(4);
        assert_eq!(axis.map(&-0.5, (0, 400)), 0);
        assert_eq!(axis.map(&0.0, (0, 400)), 50);
        assert_eq!(axis.map(&3.0, (0, 400)), 350);
        assert_eq!(axis.map(&3.5, (0, 400)), 400);
        assert_eq!(axis.key_points(4usize), [0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn the_heat_colours_run_from_red_to_green() {
        assert_eq!(heat(0.0), RGBColor(230, 80, 70));
        assert_eq!(heat(1.0), RGBColor(90, 200, 100));
        assert_eq!(heat(2.0), heat(1.0));
    }
}
