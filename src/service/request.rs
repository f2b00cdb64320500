//! A grasp request as a robot cell sends it, and the checks that turn it into a frame to plan
//! on: every problem names the request's field and what was expected, so that a client can
//! fix its request without reading this code.

use base64::Engine as _;
use parry3d_f64::math::Pose3;
use serde::{Deserialize, Serialize};

use crate::dataset::npz::{Npy, npz_array};
use crate::grasp::record::PoseRecord;
use crate::render::camera::Intrinsics;

/// The smallest image side planned on: a grasp crop needs room around its centre.
pub const MIN_SIDE: usize = 32;

/// `POST /grasp`'s body, and what `orchestrate grasp` builds from its files.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Request {
    /// Depths (m) along the optical axis; 0 or NaN where the sensor saw nothing (holes are
    /// filled before planning, as gqcnn inpaints).
    pub depth: Image,
    /// The part's pixels (non-zero); without one, every pixel may hold the grasp's centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<Image>,
    /// The camera's; without them, the server's camera (from its experiment) if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<Intrinsics>,
    /// T_world_camera: with it, the answer gives the grasp in the world too (the table-normal
    /// approach needs it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_world_camera: Option<PoseRecord>,
    /// Seeds the search's draws: the same request gives the same answer. A rendered frame's
    /// index gives the plan the policy stage made on it.
    #[serde(default)]
    pub frame: u64,
}

/// An image, base64-encoded: a NumPy `.npy` or `.npz` array (float32 metres for depth; uint8
/// or bool for a mask), or a PNG (16-bit grey millimetres for depth; 8-bit grey for a mask).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Image {
    Npy(String),
    Npz(String),
    Png(String),
}

impl Image {
    /// The image of a file, by its extension.
    pub fn of_file(path: &std::path::Path) -> anyhow::Result<Image> {
        let bytes = std::fs::read(path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let text = base64::engine::general_purpose::STANDARD.encode(bytes);
        match path.extension().and_then(|e| e.to_str()) {
            Some("npy") => Ok(Image::Npy(text)),
            Some("npz") => Ok(Image::Npz(text)),
            Some("png") => Ok(Image::Png(text)),
            _ => anyhow::bail!("{}: expected a .npy, .npz or .png file", path.display()),
        }
    }
}

/// What is wrong with a request: the field and what was expected there.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Problem {
    pub field: String,
    pub expected: String,
}

impl Problem {
    pub fn new(field: impl Into<String>, expected: impl Into<String>) -> Problem {
        Problem {
            field: field.into(),
            expected: expected.into(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.expected)
    }
}

impl std::error::Error for Problem {}

/// A request's frame, decoded and checked.
#[derive(Clone, Debug)]
pub struct Decoded {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<f32>,
    pub mask: Option<Vec<bool>>,
    pub intrinsics: Intrinsics,
    pub t_world_camera: Option<Pose3>,
    pub frame: u64,
}

/// Whose words a problem is put in: an HTTP client's, by the request's fields, or the user's of
/// `orchestrate grasp`, by its flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Audience {
    Client,
    CommandLine,
}

/// The `orchestrate grasp` flag that gives a request's field.
fn flag_of(field: &str) -> String {
    let top = field.split('.').next().unwrap_or(field);
    match top {
        "depth" => "--depth",
        "mask" => "--mask",
        "intrinsics" => "--intrinsics",
        "t_world_camera" => "--pose",
        "frame" => "--frame",
        _ => return field.to_string(),
    }
    .to_string()
}

/// Decodes and checks `request`; `camera` is the server's own, for requests without one.
pub fn decode(request: &Request, camera: Option<&Intrinsics>) -> Result<Decoded, Problem> {
    decode_for(request, camera, Audience::Client)
}

/// [`decode`], its problems in `audience`'s words.
pub fn decode_for(
    request: &Request,
    camera: Option<&Intrinsics>,
    audience: Audience,
) -> Result<Decoded, Problem> {
    decode_in(request, camera, audience).map_err(|p| match audience {
        Audience::Client => p,
        Audience::CommandLine => Problem {
            field: flag_of(&p.field),
            ..p
        },
    })
}

fn decode_in(
    request: &Request,
    camera: Option<&Intrinsics>,
    audience: Audience,
) -> Result<Decoded, Problem> {
    let (depth, [height, width]) = decode_depth(&request.depth)?;
    check_depths(&depth)?;
    if width < MIN_SIDE || height < MIN_SIDE {
        return Err(Problem::new(
            "depth",
            format!("an image at least {MIN_SIDE} x {MIN_SIDE} pixels, found {width} x {height}"),
        ));
    }
    let mask = match &request.mask {
        None => None,
        Some(image) => {
            let (mask, [mh, mw]) = decode_mask(image)?;
            if [mh, mw] != [height, width] {
                return Err(Problem::new(
                    "mask",
                    format!("the depth image's size, {width} x {height} pixels, found {mw} x {mh}"),
                ));
            }
            if !mask.iter().any(|&m| m) {
                return Err(Problem::new(
                    "mask",
                    "some part pixels (non-zero), found none: leave `mask` out to plan \
                     anywhere on the image",
                ));
            }
            Some(mask)
        }
    };
    let intrinsics = match (&request.intrinsics, camera) {
        (Some(k), _) => *k,
        (None, Some(k)) => *k,
        (None, None) => {
            return Err(Problem::new(
                "intrinsics",
                match audience {
                    Audience::Client => {
                        "the camera's {fx, fy, cx, cy, width, height} (pixels): this server has \
                         no camera of its own"
                    }
                    Audience::CommandLine => {
                        "the camera's intrinsics, `--intrinsics fx,fy,cx,cy,width,height` \
                         (pixels) or `--intrinsics primesense`: without `--experiment` there is \
                         no camera to take them from"
                    }
                },
            ));
        }
    };
    check_intrinsics(
        &intrinsics,
        width,
        height,
        request.intrinsics.is_some(),
        audience,
    )?;
    // Without a pose the table is fitted to the image where the policy needs it.
    let t_world_camera = request
        .t_world_camera
        .as_ref()
        .map(check_pose)
        .transpose()?;
    Ok(Decoded {
        width,
        height,
        depth,
        mask,
        intrinsics,
        t_world_camera,
        frame: request.frame,
    })
}

fn base64(field: &str, text: &str) -> Result<Vec<u8>, Problem> {
    base64::engine::general_purpose::STANDARD
        .decode(text.trim())
        .map_err(|e| Problem::new(field, format!("standard base64, {e}")))
}

/// The depth image's values and [height, width].
fn decode_depth(image: &Image) -> Result<(Vec<f32>, [usize; 2]), Problem> {
    match image {
        Image::Npy(text) => npy_depth("depth.npy", &base64("depth.npy", text)?),
        Image::Npz(text) => {
            let field = "depth.npz";
            let npz = base64(field, text)?;
            let array = npz_member(&npz).map_err(|e| Problem::new(field, e))?;
            npy_depth(field, &array)
        }
        Image::Png(text) => {
            let field = "depth.png";
            let (values, shape, bits) = decode_png(field, &base64(field, text)?)?;
            if bits != 16 {
                return Err(Problem::new(
                    field,
                    format!("a 16-bit grey PNG of millimetres, found {bits}-bit grey"),
                ));
            }
            Ok((values.iter().map(|&mm| mm as f32 / 1000.0).collect(), shape))
        }
    }
}

/// The archive's `depth` or `arr_0` (what `np.savez(f, depth=d)` and `np.savez(f, d)` write).
fn npz_member(npz: &[u8]) -> Result<Vec<u8>, String> {
    npz_array(npz, "depth")
        .or_else(|_| npz_array(npz, "arr_0"))
        .map_err(|e| format!("an .npz archive holding `depth` or `arr_0`: {e:#}"))
}

fn npy_depth(field: &str, bytes: &[u8]) -> Result<(Vec<f32>, [usize; 2]), Problem> {
    let npy = Npy::parse(bytes).map_err(|e| Problem::new(field, format!("a .npy array: {e:#}")))?;
    let shape = image_shape(field, &npy.shape)?;
    let values = npy.to_vec::<f32>().map_err(|e| {
        Problem::new(
            field,
            format!("float32 depths in metres (`depth.astype(np.float32)`): {e:#}"),
        )
    })?;
    Ok((values, shape))
}

/// [height, width] of an (H, W) or (H, W, 1) array.
fn image_shape(field: &str, shape: &[usize]) -> Result<[usize; 2], Problem> {
    match *shape {
        [h, w] | [h, w, 1] => Ok([h, w]),
        _ => Err(Problem::new(
            field,
            format!("a single-channel image, shape (height, width), found {shape:?}"),
        )),
    }
}

fn check_depths(depth: &[f32]) -> Result<(), Problem> {
    let infinite = depth.iter().filter(|d| d.is_infinite()).count();
    if infinite > 0 {
        return Err(Problem::new(
            "depth",
            format!(
                "finite depths in metres, found {infinite} infinite pixels (send 0 or NaN where \
                 the sensor saw nothing)"
            ),
        ));
    }
    let negative = depth.iter().filter(|&&d| d < 0.0).count();
    if negative > 0 {
        return Err(Problem::new(
            "depth",
            format!("depths of at least 0 m, found {negative} negative pixels"),
        ));
    }
    if depth.iter().all(|&d| crate::policy::holes::is_hole(d)) {
        return Err(Problem::new(
            "depth",
            "an image with depths, found every pixel 0 or NaN (nothing seen)",
        ));
    }
    let median = median_depth(depth);
    if median > MAX_MEDIAN_DEPTH_M {
        return Err(Problem::new(
            "depth",
            format!(
                "depths in metres, found a median of {median} m, beyond any depth sensor's \
                 range (a Kinect's ends near 5 m): these look like millimetres; divide them by \
                 1000 (a 16-bit PNG is read as millimetres already)"
            ),
        ));
    }
    Ok(())
}

/// A median depth beyond this (m) is no depth sensor's: most likely millimetres.
const MAX_MEDIAN_DEPTH_M: f32 = 10.0;

/// The median of the pixels with a depth (the upper middle of an even count).
fn median_depth(depth: &[f32]) -> f32 {
    let mut seen: Vec<f32> = depth
        .iter()
        .copied()
        .filter(|&d| !crate::policy::holes::is_hole(d))
        .collect();
    let middle = seen.len() / 2;
    *seen.select_nth_unstable_by(middle, f32::total_cmp).1
}

/// The mask's part pixels and [height, width].
fn decode_mask(image: &Image) -> Result<(Vec<bool>, [usize; 2]), Problem> {
    let npy_mask = |field: &str, bytes: &[u8]| {
        let npy =
            Npy::parse(bytes).map_err(|e| Problem::new(field, format!("a .npy array: {e:#}")))?;
        let shape = image_shape(field, &npy.shape)?;
        if !matches!(npy.descr.as_str(), "|u1" | "|b1") || npy.data.len() != shape[0] * shape[1] {
            return Err(Problem::new(
                field,
                format!(
                    "a uint8 or bool mask, found dtype {} with {} bytes",
                    npy.descr,
                    npy.data.len()
                ),
            ));
        }
        Ok((npy.data.iter().map(|&m| m != 0).collect(), shape))
    };
    match image {
        Image::Npy(text) => npy_mask("mask.npy", &base64("mask.npy", text)?),
        Image::Npz(text) => {
            let npz = base64("mask.npz", text)?;
            let array = npz_array(&npz, "mask")
                .or_else(|_| npz_array(&npz, "arr_0"))
                .map_err(|e| {
                    Problem::new(
                        "mask.npz",
                        format!("an .npz archive holding `mask` or `arr_0`: {e:#}"),
                    )
                })?;
            npy_mask("mask.npz", &array)
        }
        Image::Png(text) => {
            let field = "mask.png";
            let (values, shape, _) = decode_png(field, &base64(field, text)?)?;
            Ok((values.iter().map(|&m| m != 0).collect(), shape))
        }
    }
}

/// A grey PNG's values (8 or 16 bits), [height, width] and bit depth.
fn decode_png(field: &str, bytes: &[u8]) -> Result<(Vec<u16>, [usize; 2], u8), Problem> {
    let bad = |e: String| Problem::new(field, format!("a grey PNG image: {e}"));
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .map_err(|e| bad(e.to_string()))?;
    let mut data = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut data)
        .map_err(|e| bad(e.to_string()))?;
    if info.color_type != png::ColorType::Grayscale {
        return Err(bad(format!("found colour type {:?}", info.color_type)));
    }
    data.truncate(info.buffer_size());
    let shape = [info.height as usize, info.width as usize];
    let (values, bits) = match info.bit_depth {
        png::BitDepth::Eight => (data.iter().map(|&v| u16::from(v)).collect(), 8),
        png::BitDepth::Sixteen => (
            data.chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect(),
            16,
        ),
        other => return Err(bad(format!("found {other:?} bits per pixel"))),
    };
    Ok((values, shape, bits))
}

fn check_intrinsics(
    k: &Intrinsics,
    width: usize,
    height: usize,
    from_request: bool,
    audience: Audience,
) -> Result<(), Problem> {
    let field = |key: &str| {
        if from_request {
            format!("intrinsics.{key}")
        } else {
            "depth".to_string()
        }
    };
    if (k.width as usize, k.height as usize) != (width, height) {
        let expected = if from_request {
            format!(
                "the depth image's {width} x {height} pixels, found {}",
                if k.width as usize != width {
                    k.width
                } else {
                    k.height
                }
            )
        } else {
            let (whose, fix) = match audience {
                Audience::Client => ("the server's", "send `intrinsics`".to_string()),
                Audience::CommandLine => (
                    "the given (`--intrinsics`, else the experiment's)",
                    format!("give `--intrinsics fx,fy,cx,cy,{width},{height}`"),
                ),
            };
            format!(
                "an image of {whose} camera, {} x {} pixels, found {width} x {height}: {fix} \
                 for the camera that took it",
                k.width, k.height
            )
        };
        let key = if k.width as usize != width {
            "width"
        } else {
            "height"
        };
        return Err(Problem::new(field(key), expected));
    }
    for (key, value) in [("fx", k.fx), ("fy", k.fy)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(Problem::new(
                field(key),
                format!("a positive focal length in pixels, found {value}"),
            ));
        }
    }
    for (key, value) in [("cx", k.cx), ("cy", k.cy)] {
        if !value.is_finite() {
            return Err(Problem::new(
                field(key),
                format!("a finite principal point in pixels, found {value}"),
            ));
        }
    }
    Ok(())
}

fn check_pose(pose: &PoseRecord) -> Result<Pose3, Problem> {
    if !pose.position.iter().all(|x| x.is_finite()) {
        return Err(Problem::new(
            "t_world_camera.position",
            "finite metres [x, y, z]",
        ));
    }
    let norm = pose
        .quaternion_xyzw
        .iter()
        .map(|q| q * q)
        .sum::<f64>()
        .sqrt();
    if !(norm.is_finite() && (norm - 1.0).abs() < 1e-3) {
        return Err(Problem::new(
            "t_world_camera.quaternion_xyzw",
            format!("a unit quaternion [x, y, z, w], found one of norm {norm}"),
        ));
    }
    Ok(Pose3::from(pose))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::npz::npy;

    fn b64(bytes: &[u8]) -> String {
        base64::engine::general_purpose::STANDARD.encode(bytes)
    }

    fn primesense() -> Intrinsics {
        crate::render::camera::IntrinsicsSpec::Primesense
            .resolve()
            .unwrap()
    }

    /// A 640 x 480 table 0.7 m away with a box 4 cm nearer in the middle.
    fn table_npy() -> Vec<u8> {
        let depth: Vec<f32> = (0..480 * 640)
            .map(|i| {
                let (u, v) = (i % 640, i / 640);
                if (300..340).contains(&u) && (220..260).contains(&v) {
                    0.66
                } else {
                    0.7
                }
            })
            .collect();
        npy(&depth, &[480, 640]).unwrap()
    }

    fn request(depth: Image) -> Request {
        Request {
            depth,
            mask: None,
            intrinsics: Some(primesense()),
            t_world_camera: None,
            frame: 0,
        }
    }

    fn problem(request: &Request) -> Problem {
        decode(request, None).unwrap_err()
    }

    #[test]
    fn a_good_npy_request_decodes_to_its_pixels() {
        let d = decode(&request(Image::Npy(b64(&table_npy()))), None).unwrap();
        assert_eq!((d.width, d.height), (640, 480));
        assert_eq!(d.depth[240 * 640 + 320], 0.66);
        assert!(d.mask.is_none() && d.t_world_camera.is_none());
    }

    #[test]
    fn sixteen_bit_millimetres_become_metres() {
        let mut png_bytes = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut png_bytes, 64, 48);
            encoder.set_color(png::ColorType::Grayscale);
            encoder.set_depth(png::BitDepth::Sixteen);
            let data: Vec<u8> = (0..64 * 48).flat_map(|_| 700u16.to_be_bytes()).collect();
            encoder
                .write_header()
                .unwrap()
                .write_image_data(&data)
                .unwrap();
        }
        let mut r = request(Image::Png(b64(&png_bytes)));
        r.intrinsics = Some(Intrinsics {
            width: 64,
            height: 48,
            ..primesense()
        });
        let d = decode(&r, None).unwrap();
        assert!(d.depth.iter().all(|&x| (x - 0.7).abs() < 1e-6));
    }

    #[test]
    fn each_bad_field_is_named_with_what_was_expected() {
        let good = || request(Image::Npy(b64(&table_npy())));
        // Not base64, not an array, the wrong dtype, the wrong shape.
        assert_eq!(
            problem(&request(Image::Npy("%%%".into()))).field,
            "depth.npy"
        );
        assert!(
            problem(&request(Image::Npy(b64(b"hello"))))
                .expected
                .contains(".npy")
        );
        let doubles = npy(&vec![0.7f64; 64 * 64], &[64, 64]).unwrap();
        assert!(
            problem(&request(Image::Npy(b64(&doubles))))
                .expected
                .contains("float32")
        );
        let rgb = npy(&vec![0.7f32; 64 * 64 * 3], &[64, 64, 3]).unwrap();
        assert!(
            problem(&request(Image::Npy(b64(&rgb))))
                .expected
                .contains("single-channel")
        );
        // A NaN is a hole, as a 0 is; an infinity is no depth; all holes is nothing seen.
        let mut nan = vec![0.7f32; 480 * 640];
        nan[7] = f32::NAN;
        assert!(
            decode(
                &request(Image::Npy(b64(&npy(&nan, &[480, 640]).unwrap()))),
                None
            )
            .is_ok()
        );
        nan[8] = f32::INFINITY;
        let p = problem(&request(Image::Npy(b64(&npy(&nan, &[480, 640]).unwrap()))));
        assert_eq!(p.field, "depth");
        assert!(p.expected.contains("1 infinite"), "{p}");
        // Millimetres are no sensor's metres: refused with the fix; a few far pixels are not.
        let mm = npy(&vec![700.0f32; 480 * 640], &[480, 640]).unwrap();
        let p = problem(&request(Image::Npy(b64(&mm))));
        assert!(
            p.field == "depth"
                && p.expected.contains("median of 700 m")
                && p.expected.contains("divide them by 1000"),
            "{p}"
        );
        let mut far = vec![0.7f32; 480 * 640];
        far[..1000].fill(700.0);
        let mut r = good();
        r.depth = Image::Npy(b64(&npy(&far, &[480, 640]).unwrap()));
        assert!(decode(&r, None).is_ok());
        let zeros = npy(&vec![0.0f32; 480 * 640], &[480, 640]).unwrap();
        assert!(
            problem(&request(Image::Npy(b64(&zeros))))
                .expected
                .contains("every pixel 0")
        );
        // A mask of the wrong size.
        let mut r = good();
        r.mask = Some(Image::Npy(b64(&npy(&[1u8; 100], &[10, 10]).unwrap())));
        let p = problem(&r);
        assert_eq!(p.field, "mask");
        assert!(p.expected.contains("640 x 480"), "{p}");
        // Missing intrinsics, and intrinsics for another image.
        let mut r = good();
        r.intrinsics = None;
        assert_eq!(problem(&r).field, "intrinsics");
        let mut r = good();
        r.intrinsics = Some(Intrinsics {
            width: 320,
            ..primesense()
        });
        assert_eq!(problem(&r).field, "intrinsics.width");
        // The server's camera for an image of another size.
        let mut r = good();
        r.intrinsics = None;
        let small = Intrinsics {
            width: 320,
            height: 240,
            ..primesense()
        };
        assert!(
            decode(&r, Some(&small))
                .unwrap_err()
                .expected
                .contains("send `intrinsics`")
        );
        // A pose that is not one.
        let mut r = good();
        r.t_world_camera = Some(PoseRecord {
            position: [0.0; 3],
            quaternion_xyzw: [0.0, 0.0, 0.0, 2.0],
        });
        assert_eq!(problem(&r).field, "t_world_camera.quaternion_xyzw");
    }

    #[test]
    fn unknown_fields_are_refused_by_name() {
        let err = serde_json::from_str::<Request>(r#"{"depth": {"npy": ""}, "dpeth": 1}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("dpeth"), "{err}");
    }
}
