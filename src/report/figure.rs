//! Pictures of trials for people: an RGB canvas with lines, discs and 8x8 bitmap text, a
//! colour map for depth, and contact sheets of tiles.

use std::path::Path;

use anyhow::Result;

use crate::evaluate::{Standing, Trial, Verdict};
use crate::render::camera::Intrinsics;
use crate::render::depth::PART_ID;

pub type Colour = [u8; 3];

pub const GREEN: Colour = [40, 200, 60];
pub const AMBER: Colour = [240, 170, 30];
pub const RED: Colour = [230, 40, 40];
pub const WHITE: Colour = [255, 255, 255];
const BACKGROUND: Colour = [24, 24, 24];

/// An RGB image, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width: usize, height: usize) -> Canvas {
        Canvas {
            width,
            height,
            rgb: BACKGROUND.repeat(width * height),
        }
    }

    pub fn get(&self, x: usize, y: usize) -> Colour {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Sets a pixel; outside the canvas, nothing.
    pub fn set(&mut self, x: i64, y: i64, c: Colour) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = 3 * (y as usize * self.width + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// A line `thickness` pixels wide from (x0, y0) to (x1, y1), sampled every half pixel.
    pub fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), thickness: i64, c: Colour) {
        let steps = (2.0 * (x1 - x0).hypot(y1 - y0)).ceil().max(1.0) as usize;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.disc((x, y), thickness as f64 / 2.0, c);
        }
    }

    pub fn disc(&mut self, (cx, cy): (f64, f64), radius: f64, c: Colour) {
        let r = radius.ceil() as i64;
        let (x0, y0) = (cx.round() as i64, cy.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                if ((dx * dx + dy * dy) as f64) <= radius * radius + 0.25 {
                    self.set(x0 + dx, y0 + dy, c);
                }
            }
        }
    }

    /// `text` in the 8x8 IBM font at (x, y) (its top left), on a dark box so it reads over any
    /// image; characters outside ASCII print as `?`.
    pub fn text(&mut self, x: i64, y: i64, text: &str, c: Colour) {
        let n = text.chars().count() as i64;
        for yy in y - 1..y + 9 {
            for xx in x - 1..x + 8 * n + 1 {
                self.set(xx, yy, BACKGROUND);
            }
        }
        for (i, ch) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY[if ch.is_ascii() {
                ch as usize
            } else {
                b'?' as usize
            }];
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    // The font's least significant bit is the leftmost pixel.
                    if bits >> col & 1 == 1 {
                        self.set(x + 8 * i as i64 + col, y + row as i64, c);
                    }
                }
            }
        }
    }

    /// `tile` copied in with its top left at (x, y).
    pub fn blit(&mut self, tile: &Canvas, x: usize, y: usize) {
        for row in 0..tile.height.min(self.height.saturating_sub(y)) {
            let w = tile.width.min(self.width.saturating_sub(x));
            let from = 3 * row * tile.width;
            let to = 3 * ((y + row) * self.width + x);
            self.rgb[to..to + 3 * w].copy_from_slice(&tile.rgb[from..from + 3 * w]);
        }
    }

    pub fn write_png(&self, path: &Path) -> Result<()> {
        crate::render::frames::write_rgb_png(path, self.width, self.height, &self.rgb)
    }
}

/// A depth in [near, far] as a colour: near warm, far cool (a five-stop ramp after turbo), so
/// a centimetre of height on the part reads at arm's length. Beyond the range, the ends.
pub fn depth_colour(depth: f64, near: f64, far: f64) -> Colour {
    const STOPS: [Colour; 5] = [
        [180, 4, 38],
        [244, 154, 60],
        [220, 220, 70],
        [60, 180, 200],
        [48, 18, 59],
    ];
    if !depth.is_finite() || far <= near {
        return STOPS[4];
    }
    let t = ((depth - near) / (far - near)).clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [mix(a[0], b[0]), mix(a[1], b[1]), mix(a[2], b[2])]
}

/// Tiles of one size in rows of `columns`, two pixels apart.
pub fn contact_sheet(tiles: &[Canvas], columns: usize) -> Canvas {
    const GAP: usize = 2;
    let Some(first) = tiles.first() else {
        return Canvas::new(1, 1);
    };
    let columns = columns.clamp(1, tiles.len());
    let rows = tiles.len().div_ceil(columns);
    let (w, h) = (first.width, first.height);
    let mut sheet = Canvas::new(
        columns * w + (columns - 1) * GAP,
        rows * h + (rows - 1) * GAP,
    );
    for (i, tile) in tiles.iter().enumerate() {
        sheet.blit(tile, (i % columns) * (w + GAP), (i / columns) * (h + GAP));
    }
    sheet
}

/// The side of the image region a trial's tile shows (px): the part and the hand's opening
/// fit at the peg's depths.
pub const TILE: usize = 160;
/// Each image pixel is this many tile pixels a side, so the part and the jaw can be seen.
const ZOOM: usize = 2;

/// A frame's depth image, its mask and the camera that took it.
pub struct DepthFrame<'a> {
    pub depth: &'a [f32],
    /// (rows, columns)
    pub shape: [usize; 2],
    pub mask: &'a [u8],
    pub intrinsics: &'a Intrinsics,
}

/// One trial to look at: the depth around the part colour-mapped, the planned grasp's jaw at
/// the hand's `opening` (m) with ticks where the pads stop, its centre, in green (both
/// criteria pass), amber (only the geometric) or red (neither), and the frame and the failing
/// steps written on it.
pub fn trial_tile(frame: &DepthFrame, trial: &Trial, opening: f64) -> Canvas {
    let [rows, cols] = frame.shape;
    let centre = trial
        .grasp
        .map(|g| (g.u, g.v))
        .or_else(|| part_centroid(frame.mask, cols))
        .unwrap_or((cols as f64 / 2.0, rows as f64 / 2.0));
    let x0 = (centre.0.round() as i64 - TILE as i64 / 2).clamp(0, (cols - TILE.min(cols)) as i64);
    let y0 = (centre.1.round() as i64 - TILE as i64 / 2).clamp(0, (rows - TILE.min(rows)) as i64);
    let at = |x: usize, y: usize| {
        let (x, y) = (x0 as usize + x, y0 as usize + y);
        (x < cols && y < rows).then(|| (frame.depth[y * cols + x] as f64, frame.mask[y * cols + x]))
    };
    let in_tile: Vec<(f64, u8)> = (0..TILE)
        .flat_map(|y| (0..TILE).map(move |x| (x, y)))
        .filter_map(|(x, y)| at(x, y))
        .collect();
    let far = in_tile
        .iter()
        .map(|p| p.0)
        .filter(|d| d.is_finite())
        .fold(f64::MIN, f64::max);
    // The ramp spans the part's heights, with the table at its cool end.
    let near = in_tile
        .iter()
        .filter(|p| p.1 == PART_ID)
        .map(|p| p.0)
        .fold(far - 0.02, f64::min);
    let side = TILE * ZOOM;
    let mut tile = Canvas::new(side, side);
    for y in 0..side {
        for x in 0..side {
            if let Some((d, _)) = at(x / ZOOM, y / ZOOM) {
                tile.set(x as i64, y as i64, depth_colour(d, near, far));
            }
        }
    }
    let zoom = ZOOM as f64;
    let colour = match trial.standing() {
        Standing::Placed => GREEN,
        Standing::Partly => AMBER,
        Standing::Failed => RED,
    };
    if let Some(g) = trial.grasp {
        let (c, s) = (g.angle.cos(), g.angle.sin());
        // Pixel centres, in the zoomed tile.
        let (u, v) = (
            (g.u - x0 as f64 + 0.5) * zoom,
            (g.v - y0 as f64 + 0.5) * zoom,
        );
        let along = |m: f64| {
            let (pu, pv) = g.jaw_pixel(frame.intrinsics.fx, m);
            ((pu - x0 as f64 + 0.5) * zoom, (pv - y0 as f64 + 0.5) * zoom)
        };
        tile.line(along(-opening / 2.0), along(opening / 2.0), 3, colour);
        if let Some(width) = trial.width {
            for side in [-1.0, 1.0] {
                let (px, py) = along(side * width / 2.0);
                let tick = 5.0 * zoom;
                tile.line(
                    (px - tick * s, py + tick * c),
                    (px + tick * s, py - tick * c),
                    3,
                    colour,
                );
            }
        }
        tile.disc((u, v), 3.0 * zoom, WHITE);
    }
    tile.text(4, 4, &format!("frame {}", trial.frame), WHITE);
    let verdict = |v: &Verdict| {
        v.failed
            .map_or_else(|| "ok".to_string(), |s| format!("fails at {}", s.name()))
    };
    // One line per criterion, the last at the bottom.
    let lines = trial.verdicts.len() as i64;
    for (i, (criterion, v)) in trial.verdicts.iter().enumerate() {
        let y = side as i64 - 12 * (lines - i as i64);
        let line = format!("{}: {}", criterion.name(), verdict(v));
        tile.text(4, y, &line, colour);
    }
    tile
}

/// The mean pixel of the part, as (u, v).
fn part_centroid(mask: &[u8], cols: usize) -> Option<(f64, f64)> {
    let (mut n, mut su, mut sv) = (0usize, 0.0, 0.0);
    for (i, &id) in mask.iter().enumerate() {
        if id == PART_ID {
            n += 1;
            su += (i % cols) as f64;
            sv += (i / cols) as f64;
        }
    }
    (n > 0).then(|| (su / n as f64, sv / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_the_glyphs_left_to_right() {
        let mut c = Canvas::new(20, 10);
        c.text(1, 1, "I", WHITE);
        // 'I' in the IBM font: a bar two pixels wide in columns 2-3 of its cell.
        let lit: Vec<usize> = (0..8).filter(|&x| c.get(1 + x, 4) == WHITE).collect();
        assert_eq!(lit, vec![2, 3]);
        assert_eq!(c.get(15, 4), BACKGROUND);
    }

    #[test]
    fn a_line_joins_its_ends_and_stays_off_the_rest() {
        let mut c = Canvas::new(30, 30);
        c.line((2.0, 2.0), (27.0, 27.0), 1, RED);
        assert_eq!(c.get(2, 2), RED);
        assert_eq!(c.get(27, 27), RED);
        assert_eq!(c.get(14, 14), RED);
        assert_eq!(c.get(27, 2), BACKGROUND);
    }

    #[test]
    fn depths_run_from_warm_to_cool_and_clamp() {
        assert_eq!(depth_colour(0.6, 0.6, 0.7), [180, 4, 38]);
        assert_eq!(depth_colour(0.7, 0.6, 0.7), [48, 18, 59]);
        assert_eq!(depth_colour(0.9, 0.6, 0.7), [48, 18, 59]);
        assert_eq!(depth_colour(0.65, 0.6, 0.7), [220, 220, 70]);
    }

    #[test]
    fn a_trial_tile_is_zoomed_and_spells_its_verdicts() {
        let (rows, cols) = (200, 240);
        let depth = vec![0.7f32; rows * cols];
        let mask = vec![0u8; rows * cols];
        let k = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 120.0,
            cy: 100.0,
            width: cols as u32,
            height: rows as u32,
        };
        let frame = DepthFrame {
            depth: &depth,
            shape: [rows, cols],
            mask: &mask,
            intrinsics: &k,
        };
        let tile = trial_tile(
            &frame,
            &crate::evaluate::Trial::unplanned(1003, &crate::evaluate::Criterion::all()),
            0.08,
        );
        assert_eq!((tile.width, tile.height), (TILE * ZOOM, TILE * ZOOM));
        // "frame 1003" on top, a line per criterion below, in the trial's colour (red: none).
        let lit = |y: usize, c: Colour| (0..tile.width).filter(|&x| tile.get(x, y) == c).count();
        assert!(lit(8, WHITE) > 0);
        let bottom = tile.height;
        assert!(lit(bottom - 20, RED) > 0 && lit(bottom - 8, RED) > 0);
        // "geometric: fails at plan" is 24 glyphs wide, about 192 px of the 320.
        let last = (0..tile.width)
            .rev()
            .find(|&x| tile.get(x, bottom - 20) == RED);
        assert!(last.is_some_and(|x| (150..220).contains(&x)), "{last:?}");
    }

    #[test]
    fn a_contact_sheet_places_tiles_in_rows() {
        let mut red = Canvas::new(4, 3);
        red.rgb = RED.repeat(12);
        let sheet = contact_sheet(&vec![red; 5], 3);
        assert_eq!((sheet.width, sheet.height), (3 * 4 + 2 * 2, 2 * 3 + 2));
        assert_eq!(sheet.get(0, 0), RED);
        assert_eq!(sheet.get(4, 0), BACKGROUND);
        assert_eq!(sheet.get(6, 5), RED);
        assert_eq!(sheet.get(12, 5), BACKGROUND);
    }
}
