//! The sweep report's plots, drawn with plotters once to SVG (inlined in the HTML page) and
//! once to PNG (for the README and other documents): a rate against a swept number with its
//! interval bars, a heat map over a 2-D grid, and training curves.
//!
//! Text needs a font that every machine has: plotters' ab_glyph backend draws with egui's
//! embedded Ubuntu Light, registered once, so no system font is looked up.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::render::frames::write_rgb_png;

const FONT: &str = "sans-serif";
const WIDTH: u32 = 760;
const HEIGHT: u32 = 420;

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .unwrap_or_else(|_| panic!("the embedded font parses"));
    });
}

/// One line of a chart: `(x, y, interval)` points, the interval drawn as a bar.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64, Option<[f64; 2]>)>,
}

/// A chart, drawn the same way on either backend.
pub enum Chart {
    /// Lines with interval bars over numeric x, y in `y_range`.
    Lines {
        title: String,
        x_label: String,
        y_label: String,
        y_range: [f64; 2],
        series: Vec<Series>,
    },
    /// Cells of values in [0, 1] (none: not built), rows and columns labelled.
    HeatMap {
        title: String,
        x_label: String,
        y_label: String,
        columns: Vec<String>,
        rows: Vec<String>,
        values: Vec<Vec<Option<f64>>>,
    },
}

impl Chart {
    /// Writes `<stem>.svg` and `<stem>.png`; returns the SVG text.
    pub fn write(&self, stem: &Path) -> Result<String> {
        register_font();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(|e| anyhow!("{e}"))?;
        }
        std::fs::write(stem.with_extension("svg"), &svg)?;
        let mut rgb = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(|e| anyhow!("{e}"))?;
        }
        write_rgb_png(
            &stem.with_extension("png"),
            WIDTH as usize,
            HEIGHT as usize,
            &rgb,
        )?;
        Ok(svg)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing a plot: {e}");
        root.fill(&WHITE).map_err(err)?;
        match self {
            Chart::Lines {
                title,
                x_label,
                y_label,
                y_range,
                series,
            } => {
                let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
                let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
                let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
                let pad = ((hi - lo) * 0.08).max(1e-9);
                let mut chart = ChartBuilder::on(root)
                    .caption(title, (FONT, 18))
                    .margin(12)
                    .x_label_area_size(40)
                    .y_label_area_size(50)
                    .build_cartesian_2d(lo - pad..hi + pad, y_range[0]..y_range[1])
                    .map_err(err)?;
                chart
                    .configure_mesh()
                    .x_desc(x_label.as_str())
                    .y_desc(y_label.as_str())
                    .label_style((FONT, 13))
                    .draw()
                    .map_err(err)?;
                for (i, s) in series.iter().enumerate() {
                    let colour = Palette99::pick(i).to_rgba();
                    let style = ShapeStyle::from(colour).stroke_width(2);
                    chart
                        .draw_series(LineSeries::new(s.points.iter().map(|p| (p.0, p.1)), style))
                        .map_err(err)?
                        .label(s.name.as_str())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                        });
                    chart
                        .draw_series(s.points.iter().filter_map(|&(x, y, ci)| {
                            ci.map(|[a, b]| ErrorBar::new_vertical(x, a, y, b, style, 8))
                        }))
                        .map_err(err)?;
                    chart
                        .draw_series(
                            s.points
                                .iter()
                                .map(|&(x, y, _)| Circle::new((x, y), 4, style.filled())),
                        )
                        .map_err(err)?;
                }
                chart
                    .configure_series_labels()
                    .label_font((FONT, 12))
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::LowerRight)
                    .draw()
                    .map_err(err)?;
            }
            Chart::HeatMap {
                title,
                x_label,
                y_label,
                columns,
                rows,
                values,
            } => {
                let mut chart = ChartBuilder::on(root)
                    .caption(title, (FONT, 18))
                    .margin(12)
                    .x_label_area_size(40)
                    .y_label_area_size(80)
                    .build_cartesian_2d(0..columns.len(), 0..rows.len())
                    .map_err(err)?;
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc(x_label.as_str())
                    .y_desc(y_label.as_str())
                    .x_labels(columns.len())
                    .y_labels(rows.len())
                    .x_label_formatter(&|i| columns.get(*i).cloned().unwrap_or_default())
                    .y_label_formatter(&|j| rows.get(*j).cloned().unwrap_or_default())
                    .label_style((FONT, 13))
                    .draw()
                    .map_err(err)?;
                for (j, row) in values.iter().enumerate() {
                    for (i, v) in row.iter().enumerate() {
                        let fill = v.map_or(RGBColor(200, 200, 200), heat);
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(i, j), (i + 1, j + 1)],
                                fill.filled(),
                            )))
                            .map_err(err)?;
                        let text = v.map_or_else(|| "not built".to_string(), |v| format!("{v:.2}"));
                        chart
                            .draw_series(std::iter::once(Text::new(
                                text,
                                (i, j + 1),
                                (FONT, 14).into_font().color(&BLACK),
                            )))
                            .map_err(err)?;
                    }
                }
            }
        }
        Ok(())
    }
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

    #[test]
    fn a_chart_is_written_as_svg_and_png_with_its_text() {
        let dir = std::env::temp_dir().join(format!("orchestrate-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let chart = Chart::Lines {
            title: "Task rate against crop size".into(),
            x_label: "build.crop_size".into(),
            y_label: "task rate".into(),
            y_range: [0.0, 1.0],
            series: vec![Series {
                name: "fine-tuned, same camera".into(),
                points: vec![
                    (64.0, 0.5, Some([0.3, 0.7])),
                    (128.0, 0.8, Some([0.6, 0.9])),
                ],
            }],
        };
        let svg = chart.write(&dir.join("rate")).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("crop_size"),
            "{svg}"
        );
        let png = std::fs::read(dir.join("rate.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let map = Chart::HeatMap {
            title: "t".into(),
            x_label: "a".into(),
            y_label: "b".into(),
            columns: vec!["1".into(), "2".into()],
            rows: vec!["x".into()],
            values: vec![vec![Some(0.25), None]],
        };
        let svg = map.write(&dir.join("map")).unwrap();
        assert!(svg.contains("not built") && svg.contains("0.25"), "{svg}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_heat_colours_run_from_red_to_green() {
        assert_eq!(heat(0.0), RGBColor(230, 80, 70));
        assert_eq!(heat(1.0), RGBColor(90, 200, 100));
        assert_eq!(heat(2.0), heat(1.0));
    }
}
