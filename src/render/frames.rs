//! Frames of the part on the table: its pose per frame, the labelled grasps carried into the
//! image as planar 2D grasps, and the images written as files.

use std::path::Path;

use anyhow::{Context, Result};
use parry3d_f64::math::{Pose3, Rot3, Vector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::camera::Intrinsics;
use super::depth::{Frame, TABLE_ID};
use crate::spec::invalid::{Checked, non_negative, ordered};

/// Where the part may lie in the frames: its resting pose moved to a random (x, y) and yaw.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    pub x_range: [f64; 2],
    pub y_range: [f64; 2],
}

impl Placement {
    pub fn validate(&self) -> Checked {
        ordered("x_range", self.x_range)?;
        ordered("y_range", self.y_range)
    }
}

/// T_world_object of a frame drawn from its pose stream (`frame_rng(POSE, k)`, seeded by the
/// frame index alone, so frame k is the same in every run and every experiment with the same
/// placement).
pub fn frame_pose(t_table_object: &Pose3, placement: &Placement, rng: &mut ChaCha8Rng) -> Pose3 {
    let mut within = |[lo, hi]: [f64; 2]| lo + (hi - lo) * rng.random::<f64>();
    let x = within(placement.x_range);
    let y = within(placement.y_range);
    let yaw = within([0.0, std::f64::consts::TAU]);
    // Yaw about the vertical through the centre of mass, which the resting pose puts at x = y = 0.
    Pose3::from_parts(Vector::new(x, y, 0.0), Rot3::from_rotation_z(yaw)) * *t_table_object
}

/// The part pose's purpose among a frame's streams ([`frame_rng`]).
pub const POSE: &str = "frame";

/// A purpose's name in training replicate `replicate`: the purpose itself in replicate 0, so
/// that every frame stays what it was, else a stream of its own, so that a replicate trains
/// on other frames (`replicate:` of the experiment).
pub fn in_replicate(purpose: &str, replicate: u64) -> String {
    if replicate == 0 {
        purpose.to_string()
    } else {
        format!("{purpose}@replicate-{replicate}")
    }
}

/// The random stream of frame `k` for one purpose (part pose, camera jitter, noise): each
/// purpose has its own, so turning noise on moves no part.
pub fn frame_rng(purpose: &str, k: u64) -> ChaCha8Rng {
    let h = blake3::hash(format!("{purpose}/{k}").as_bytes());
    ChaCha8Rng::seed_from_u64(u64::from_le_bytes(
        h.as_bytes()[..8].try_into().expect("8 bytes"),
    ))
}

/// Per-frame randomisation of the camera pose (m, uniform in +-): off unless asked for; the
/// paper names it as the remedy for its different-extrinsics weakness.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraJitter {
    pub position_m: f64,
    #[serde(default)]
    pub target_m: f64,
}

impl CameraJitter {
    pub fn validate(&self) -> Checked {
        non_negative("position_m", self.position_m)?;
        non_negative("target_m", self.target_m)
    }
}

/// A grasp as the image sees it (Dex-Net's planar grasp).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grasp2d {
    /// Centre pixel (u along image x, v along image y).
    pub u: f64,
    pub v: f64,
    /// Image angle of the grasp axis (rad, from +u towards +v).
    pub angle: f64,
    /// Depth of the grasp centre along the optical axis (m).
    pub depth: f64,
    /// Jaw opening at the contacts, in pixels at that depth.
    pub width_px: f64,
    pub valid: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProjectionCounts {
    pub projected: usize,
    pub out_of_view: usize,
    pub hidden: usize,
}

/// A labelled grasp in the object frame.
pub struct LabelledGrasp {
    pub t_object_grasp: Pose3,
    pub width: f64,
    pub valid: bool,
}

/// Carries grasps object -> world -> camera and into the image; a grasp whose centre falls
/// outside the image, or on a pixel that does not see the part `part_id`, is dropped and counted.
pub fn project_grasps(
    k: &Intrinsics,
    t_camera_object: &Pose3,
    grasps: &[LabelledGrasp],
    frame: &Frame,
    part_id: u8,
) -> (Vec<Grasp2d>, ProjectionCounts) {
    let mut counts = ProjectionCounts::default();
    let mut out = Vec::new();
    for g in grasps {
        let t_camera_grasp = *t_camera_object * g.t_object_grasp;
        let centre = t_camera_grasp.translation;
        let (u, v, depth) = k.project(centre);
        let (iu, iv) = (u.round(), v.round());
        if depth <= 0.0
            || iu < 0.0
            || iv < 0.0
            || iu >= frame.width as f64
            || iv >= frame.height as f64
        {
            counts.out_of_view += 1;
            continue;
        }
        if frame.mask[iv as usize * frame.width + iu as usize] != part_id {
            counts.hidden += 1;
            continue;
        }
        let axis = t_camera_grasp.rotation * Vector::Y;
        let (u2, v2, _) = k.project(centre + axis * 0.01);
        out.push(Grasp2d {
            u,
            v,
            angle: (v2 - v).atan2(u2 - u),
            depth,
            width_px: g.width * k.fx / depth,
            valid: g.valid,
        });
        counts.projected += 1;
    }
    (out, counts)
}

/// A grey PNG.
pub fn write_gray_png(path: &Path, width: usize, height: usize, data: &[u8]) -> Result<()> {
    write_png(path, width, height, png::ColorType::Grayscale, data)
}

pub fn write_rgb_png(path: &Path, width: usize, height: usize, rgb: &[u8]) -> Result<()> {
    write_png(path, width, height, png::ColorType::Rgb, rgb)
}

/// A grey PNG's pixels and its [height, width].
pub fn read_gray_png(path: &Path) -> Result<(Vec<u8>, Vec<usize>)> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .with_context(|| format!("{} is not a PNG image", path.display()))?;
    let mut data = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut data)
        .with_context(|| format!("{}: cannot decode", path.display()))?;
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Eight {
        anyhow::bail!(
            "{}: expected an 8-bit grey image, found {:?} at {:?}",
            path.display(),
            info.color_type,
            info.bit_depth
        );
    }
    data.truncate(info.buffer_size());
    Ok((data, vec![info.height as usize, info.width as usize]))
}

/// The shaded frame with each grasp drawn along its axis: green if valid, red if not.
pub fn write_preview(path: &Path, frame: &Frame, grasps: &[Grasp2d]) -> Result<()> {
    let mut image = Rgb::grey(frame.width, frame.height, &frame.shade);
    for g in grasps {
        let half = (g.width_px / 2.0).max(4.0);
        let (du, dv) = (g.angle.cos() * half, g.angle.sin() * half);
        image.segment(
            (g.u - du, g.v - dv),
            (g.u + du, g.v + dv),
            grasp_colour(g),
            1,
        );
    }
    write_rgb_png(path, frame.width, frame.height, &image.rgb)
}

/// The largest side (px) a close-up scales the part's region to.
const CLOSEUP_PX: usize = 360;

/// The part's region of a frame, enlarged by a whole factor so that the part spans about
/// `CLOSEUP_PX` (in the full frame it is some 25 px across and its grasps merge), each grasp
/// drawn as a jaw: the line between its two contacts at its real opening, and a finger mark
/// across each end.
pub fn write_closeup(path: &Path, frame: &Frame, grasps: &[Grasp2d]) -> Result<()> {
    let Some([u0, v0, u1, v1]) = part_region(frame) else {
        anyhow::bail!("no part in view for {}", path.display());
    };
    let side = (u1 - u0).max(v1 - v0) + 1;
    let margin = (side / 4).max(8);
    let (u0, v0) = (u0.saturating_sub(margin), v0.saturating_sub(margin));
    let (u1, v1) = (
        (u1 + margin).min(frame.width - 1),
        (v1 + margin).min(frame.height - 1),
    );
    let (w, h) = (u1 - u0 + 1, v1 - v0 + 1);
    let scale = (CLOSEUP_PX / w.max(h)).clamp(1, 12);
    let mut shade = Vec::with_capacity(w * h * scale * scale);
    for y in 0..h * scale {
        let row = (v0 + y / scale) * frame.width;
        shade.extend((0..w * scale).map(|x| frame.shade[row + u0 + x / scale]));
    }
    let mut image = Rgb::grey(w * scale, h * scale, &shade);
    let to_closeup = |u: f64, v: f64| {
        (
            (u - u0 as f64 + 0.5) * scale as f64,
            (v - v0 as f64 + 0.5) * scale as f64,
        )
    };
    let finger = 2.0 * scale as f64;
    for g in grasps {
        let (c, s) = (g.angle.cos(), g.angle.sin());
        let half = g.width_px / 2.0;
        let a = to_closeup(g.u - c * half, g.v - s * half);
        let b = to_closeup(g.u + c * half, g.v + s * half);
        image.jaw(a, b, (c, s), finger, grasp_colour(g));
    }
    write_rgb_png(path, image.width, image.height, &image.rgb)
}

/// A planar grasp's jaw on an image: its centre, the jaw axis' angle from the image's u axis
/// (rad) and how wide it opens (px).
pub struct Jaw {
    pub centre_px: [f64; 2],
    pub angle: f64,
    pub width_px: f64,
}

/// A depth image in grey (nearer is lighter, 0 black) with `jaw` drawn on it: what
/// `orchestrate grasp --draw` writes.
pub fn write_depth_with_grasp(
    path: &Path,
    width: usize,
    height: usize,
    depth: &[f32],
    jaw: Option<&Jaw>,
) -> Result<()> {
    let seen = depth.iter().copied().filter(|&d| d > 0.0);
    let (near, far) = seen.fold((f32::INFINITY, 0.0f32), |(n, f), d| (n.min(d), f.max(d)));
    let span = (far - near).max(1e-6);
    let shade: Vec<u8> = depth
        .iter()
        .map(|&d| {
            if d > 0.0 {
                (255.0 - 200.0 * (d - near) / span) as u8
            } else {
                0
            }
        })
        .collect();
    let mut image = Rgb::grey(width, height, &shade);
    if let Some(jaw) = jaw {
        let (c, s) = (jaw.angle.cos(), jaw.angle.sin());
        let half = (jaw.width_px / 2.0).max(4.0);
        let [u, v] = jaw.centre_px;
        let (a, b) = ((u - c * half, v - s * half), (u + c * half, v + s * half));
        image.jaw(a, b, (c, s), 4.0, [40, 220, 40]);
    }
    write_rgb_png(path, width, height, &image.rgb)
}

/// The pixel bounds `[u0, v0, u1, v1]` of the part in the frame's mask.
fn part_region(frame: &Frame) -> Option<[usize; 4]> {
    let mut bounds: Option<[usize; 4]> = None;
    for (i, _) in frame
        .mask
        .iter()
        .enumerate()
        .filter(|(_, m)| **m != TABLE_ID)
    {
        let (u, v) = (i % frame.width, i / frame.width);
        let b = bounds.get_or_insert([u, v, u, v]);
        *b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
    }
    bounds
}

fn grasp_colour(g: &Grasp2d) -> [u8; 3] {
    if g.valid {
        [40, 220, 40]
    } else {
        [230, 40, 40]
    }
}

/// An RGB image to draw grasps on.
struct Rgb {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Rgb {
    fn grey(width: usize, height: usize, shade: &[u8]) -> Rgb {
        Rgb {
            width,
            height,
            rgb: shade.iter().flat_map(|&s| [s, s, s]).collect(),
        }
    }

    /// A jaw from contact `a` to contact `b` (along the unit direction `(c, s)`), with a finger
    /// mark `finger` pixels long across each end.
    fn jaw(
        &mut self,
        a: (f64, f64),
        b: (f64, f64),
        (c, s): (f64, f64),
        finger: f64,
        colour: [u8; 3],
    ) {
        self.segment(a, b, colour, 1);
        for end in [a, b] {
            self.segment(
                (end.0 + s * finger, end.1 - c * finger),
                (end.0 - s * finger, end.1 + c * finger),
                colour,
                1,
            );
        }
    }

    /// A straight segment, `thickness` pixels either side of the line, clipped to the image.
    fn segment(&mut self, a: (f64, f64), b: (f64, f64), colour: [u8; 3], thickness: i64) {
        let steps = (b.0 - a.0).hypot(b.1 - a.1).ceil().max(1.0) as i64;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            for dy in 1 - thickness..thickness {
                for dx in 1 - thickness..thickness {
                    let (px, py) = (x as i64 + dx, y as i64 + dy);
                    if px >= 0
                        && py >= 0
                        && (px as usize) < self.width
                        && (py as usize) < self.height
                    {
                        let i = 3 * (py as usize * self.width + px as usize);
                        self.rgb[i..i + 3].copy_from_slice(&colour);
                    }
                }
            }
        }
    }
}

fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    colour: png::ColorType,
    data: &[u8],
) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
    encoder.set_color(colour);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(data)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::camera::{IntrinsicsSpec, look_at};
    use crate::render::depth::{Drawable, render};
    use crate::scene::{Part, PoseSpec, Primitive, Solid};

    #[test]
    fn grey_pngs_read_back_as_written() {
        let dir = std::env::temp_dir().join(format!("orchestrate-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mask.png");
        let data: Vec<u8> = (0..12).map(|i| (i % 2) as u8).collect();
        write_gray_png(&path, 4, 3, &data).unwrap();
        assert_eq!(read_gray_png(&path).unwrap(), (data, vec![3, 4]));
        write_preview(
            &path,
            &crate::render::depth::Frame {
                width: 1,
                height: 1,
                depth: vec![0.5],
                mask: vec![0],
                shade: vec![9],
            },
            &[],
        )
        .unwrap();
        assert!(
            read_gray_png(&path)
                .unwrap_err()
                .to_string()
                .contains("8-bit grey")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_closeup_enlarges_the_part_and_draws_each_grasp_at_its_width() {
        // A 10 x 6 px part in a 64 x 48 frame, one valid grasp 8 px wide across it.
        let (w, h) = (64, 48);
        let mut mask = vec![TABLE_ID; w * h];
        for v in 20..26 {
            for u in 30..40 {
                mask[v * w + u] = 1;
            }
        }
        let frame = crate::render::depth::Frame {
            width: w,
            height: h,
            depth: vec![0.7; w * h],
            mask,
            shade: vec![100; w * h],
        };
        let grasp = Grasp2d {
            u: 35.0,
            v: 23.0,
            angle: 0.0,
            depth: 0.7,
            width_px: 8.0,
            valid: true,
        };
        let dir = std::env::temp_dir().join(format!("orchestrate-closeup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("closeup.png");
        write_closeup(&path, &frame, &[grasp]).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        // The region is the part plus 8 px each side: 26 x 22, scaled 13 times, capped at 12.
        assert_eq!((info.width, info.height), (26 * 12, 22 * 12));
        let at = |x: usize, y: usize| &buf[3 * (y * info.width as usize + x)..][..3];
        // The jaw line runs from u = 31 to 39 (35 -+ 4), at v = 23: in the close-up from
        // (31 - 22 + 0.5) * 12 to (39 - 22 + 0.5) * 12, at y = (23 - 12 + 0.5) * 12.
        let y = ((23.0 - 12.0 + 0.5) * 12.0) as usize;
        assert_eq!(at(((35.0 - 22.0 + 0.5) * 12.0) as usize, y), [40, 220, 40]);
        assert_eq!(
            at(((31.0 - 22.0 + 0.5) * 12.0) as usize - 4, y),
            [100, 100, 100]
        );
        assert_eq!(
            at(((39.0 - 22.0 + 0.5) * 12.0) as usize + 4, y),
            [100, 100, 100]
        );
        // The finger marks stand across the ends.
        assert_eq!(
            at(((31.0 - 22.0 + 0.5) * 12.0) as usize, y + 20),
            [40, 220, 40]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn frames_are_the_same_for_the_same_index_and_inside_the_ranges() {
        let placement = Placement {
            x_range: [0.4, 0.6],
            y_range: [-0.1, 0.1],
        };
        let pose =
            |purpose: &str, k| frame_pose(&Pose3::IDENTITY, &placement, &mut frame_rng(purpose, k));
        let a = pose(POSE, 7);
        assert_eq!(a, pose(POSE, 7));
        assert_ne!(a, pose(POSE, 8));
        assert_eq!(
            pose(&in_replicate(POSE, 0), 7),
            a,
            "replicate 0 draws the frames of an experiment without replicates"
        );
        assert_ne!(pose(&in_replicate(POSE, 1), 7), a);
        assert_ne!(
            pose(&in_replicate(POSE, 1), 7),
            pose(&in_replicate(POSE, 2), 7)
        );
        for k in 0..50 {
            let t = pose(POSE, k).translation;
            assert!((0.4..=0.6).contains(&t.x) && (-0.1..=0.1).contains(&t.y));
        }
    }

    #[test]
    fn a_top_down_grasp_projects_to_the_part_with_its_image_angle() {
        let k = IntrinsicsSpec::Primesense.resolve().unwrap();
        let t_world_camera = look_at(Vector::new(0.0, 0.0, 0.7), Vector::ZERO).unwrap();
        let solid = Solid::new(&[Part {
            shape: Primitive::Box { size: [0.04; 3] },
            pose: PoseSpec::default(),
        }])
        .unwrap();
        let t_world_object = Pose3::from_translation(Vector::new(0.0, 0.0, 0.02));
        let tris: Vec<[Vector; 3]> = solid.surface_triangles(&t_world_object);
        let frame = render(
            &k,
            &t_world_camera,
            &[Drawable {
                id: 1,
                triangles: &tris,
            }],
        );
        // Closing along world x, approaching down. Looking straight down, the camera's image x is
        // world +y (look_at's convention), so the axis is vertical in the image.
        let down = Rot3::from_mat3(&parry3d_f64::math::Mat3::from_cols(
            Vector::Y,
            Vector::X,
            Vector::NEG_Z,
        ));
        let grasp = |x: f64| LabelledGrasp {
            t_object_grasp: Pose3::from_parts(Vector::new(x, 0.0, 0.0), down),
            width: 0.04,
            valid: true,
        };
        let t_camera_object = t_world_camera.inverse() * t_world_object;
        let (g, counts) =
            project_grasps(&k, &t_camera_object, &[grasp(0.0), grasp(0.5)], &frame, 1);
        assert_eq!(
            (counts.projected, counts.out_of_view, counts.hidden),
            (1, 1, 0)
        );
        assert!((g[0].u - 319.5).abs() < 1e-9 && (g[0].v - 239.5).abs() < 1e-9);
        assert!((g[0].depth - 0.68).abs() < 1e-12);
        assert!(g[0].angle.cos().abs() < 1e-9, "{}", g[0].angle);
        assert!((g[0].width_px - 0.04 * 525.0 / 0.68).abs() < 1e-9);
        // Beside the part: the centre pixel sees the table, so the grasp is hidden.
        let (_, counts) = project_grasps(&k, &t_camera_object, &[grasp(0.1)], &frame, 1);
        assert_eq!(counts.hidden, 1);
    }
}
