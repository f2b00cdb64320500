//! Triangle meshes from STL (binary or ASCII) and OBJ files, checked to be closed.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use parry3d_f64::math::Vector;
use serde::{Deserialize, Serialize};

use crate::spec::FilePath;

/// A mesh file as written in experiment files.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MeshSpec {
    pub file: FilePath,
    /// The unit the file's coordinates are in.
    #[serde(default)]
    pub unit: Unit,
    /// Where the object frame's origin lies in the file's coordinates, in m (axes parallel to
    /// the file's); the file's own origin when absent. An assembly read from a CAD export sets
    /// it to each part's centre, since there every file is in the assembly's frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<[f64; 3]>,
}

impl MeshSpec {
    /// The mesh in the object frame, in metres (see [`load`]).
    pub fn load(&self) -> Result<TriangleMesh> {
        let mut mesh = load(self.file.as_path(), self.unit)?;
        if let Some(o) = self.origin {
            let origin = Vector::new(o[0], o[1], o[2]);
            for v in &mut mesh.vertices {
                *v -= origin;
            }
        }
        Ok(mesh)
    }
}

#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    #[default]
    M,
    Cm,
    Mm,
    Inch,
}

impl Unit {
    pub fn symbol(self) -> &'static str {
        match self {
            Unit::M => "m",
            Unit::Cm => "cm",
            Unit::Mm => "mm",
            Unit::Inch => "in",
        }
    }

    fn metres(self) -> f64 {
        match self {
            Unit::M => 1.0,
            Unit::Cm => 0.01,
            Unit::Mm => 0.001,
            Unit::Inch => 0.0254,
        }
    }

    /// The unit 1000 times (or as near as there is) smaller, which a file too large in this
    /// one was likely written in.
    pub fn smaller(self) -> Option<Unit> {
        match self {
            Unit::M => Some(Unit::Mm),
            Unit::Cm | Unit::Inch => Some(Unit::Mm),
            Unit::Mm => None,
        }
    }

    /// The unit 1000 times (or as near as there is) larger.
    pub fn larger(self) -> Option<Unit> {
        match self {
            Unit::Mm => Some(Unit::M),
            Unit::Cm | Unit::Inch => Some(Unit::M),
            Unit::M => None,
        }
    }
}

/// A mesh as it enters a key: its unit and origin, never where the file lies (the file enters
/// by content, as the stage's input, so moving it reruns nothing).
#[derive(Serialize)]
pub struct KeyForm {
    unit: Unit,
    #[serde(skip_serializing_if = "Option::is_none")]
    origin: Option<[f64; 3]>,
}

impl From<&MeshSpec> for KeyForm {
    fn from(m: &MeshSpec) -> Self {
        KeyForm {
            unit: m.unit,
            origin: m.origin,
        }
    }
}

/// [`KeyForm`] for an optional mesh, as `serialize_with` asks.
pub fn key_form<S: serde::Serializer>(mesh: &Option<MeshSpec>, s: S) -> Result<S::Ok, S::Error> {
    mesh.as_ref().map(KeyForm::from).serialize(s)
}

/// Welded vertices (m) and triangles wound counter-clockwise seen from outside.
#[derive(Clone, Debug, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<Vector>,
    pub triangles: Vec<[u32; 3]>,
}

/// Reads `path` (by its extension: .stl or .obj), scales it to metres and checks that it
/// encloses a volume.
pub fn load(path: &Path, unit: Unit) -> Result<TriangleMesh> {
    let bytes = std::fs::read(path).with_context(|| {
        // Where a relative path was sought: from `--set`, the current folder.
        match std::path::absolute(path) {
            Ok(at) if path.is_relative() => format!(
                "cannot read the mesh {} (looked for at {})",
                path.display(),
                at.display()
            ),
            _ => format!("cannot read the mesh {}", path.display()),
        }
    })?;
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let soup = match ext.as_str() {
        "stl" => parse_stl(&bytes),
        "obj" => parse_obj(&String::from_utf8_lossy(&bytes)),
        _ => bail!("{}: expected an .stl or .obj mesh file", path.display()),
    }
    .with_context(|| format!("mesh {}", path.display()))?;
    let scale = unit.metres();
    let mut mesh = weld(&soup, scale);
    check_closed(&mesh, unit).with_context(|| format!("mesh {}", path.display()))?;
    let (volume, _) = volume_and_centroid(&mesh);
    if volume.abs() < 1e-15 {
        bail!(
            "mesh {} encloses no volume (is it flat, or in the wrong unit?)",
            path.display()
        );
    }
    if volume < 0.0 {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    Ok(mesh)
}

type Soup = Vec<[[f64; 3]; 3]>;

fn parse_stl(bytes: &[u8]) -> Result<Soup> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
        if bytes.len() == 84 + 50 * n {
            return Ok((0..n)
                .map(|i| {
                    let rec = &bytes[84 + 50 * i..84 + 50 * (i + 1)];
                    let f = |k: usize| {
                        f32::from_le_bytes(rec[k..k + 4].try_into().expect("4 bytes")) as f64
                    };
                    // 12 bytes of normal first, then three vertices.
                    std::array::from_fn(|v| std::array::from_fn(|c| f(12 + 12 * v + 4 * c)))
                })
                .collect());
        }
    }
    let text = String::from_utf8_lossy(bytes);
    let mut vertices = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() == Some("vertex") {
            let xyz: Vec<f64> = words
                .map(|w| w.parse::<f64>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("line {}: expected `vertex x y z`", i + 1))?;
            if xyz.len() != 3 {
                bail!("line {}: expected `vertex x y z`", i + 1);
            }
            vertices.push([xyz[0], xyz[1], xyz[2]]);
        }
    }
    if vertices.is_empty() || vertices.len() % 3 != 0 {
        bail!("not an STL file: expected binary STL or ASCII `facet ... vertex x y z` records");
    }
    Ok(vertices.chunks(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn parse_obj(text: &str) -> Result<Soup> {
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut soup = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Vec<f64> = words
                    .take(3)
                    .map(|w| w.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .with_context(|| format!("line {}: expected `v x y z`", i + 1))?;
                if xyz.len() != 3 {
                    bail!("line {}: expected `v x y z`", i + 1);
                }
                vertices.push([xyz[0], xyz[1], xyz[2]]);
            }
            Some("f") => {
                let index = |w: &str| -> Result<[f64; 3]> {
                    let first = w.split('/').next().unwrap_or("");
                    let k: i64 = first
                        .parse()
                        .with_context(|| format!("line {}: bad face index `{w}`", i + 1))?;
                    // OBJ indices are 1-based; negative ones count back from the last vertex.
                    let k = if k < 0 {
                        vertices.len() as i64 + k
                    } else {
                        k - 1
                    };
                    vertices
                        .get(usize::try_from(k).unwrap_or(usize::MAX))
                        .copied()
                        .with_context(|| {
                            format!("line {}: face index `{w}` names no vertex", i + 1)
                        })
                };
                let corners: Vec<[f64; 3]> = words.map(index).collect::<Result<_>>()?;
                if corners.len() < 3 {
                    bail!("line {}: a face needs at least 3 vertices", i + 1);
                }
                for k in 1..corners.len() - 1 {
                    soup.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if soup.is_empty() {
        bail!("no faces (`f` lines) found");
    }
    Ok(soup)
}

/// Merges bitwise-equal vertices (as STL repeats them per triangle) and drops triangles with a
/// repeated corner.
fn weld(soup: &Soup, scale: f64) -> TriangleMesh {
    let mut index: HashMap<[u64; 3], u32> = HashMap::new();
    let mut vertices = Vec::new();
    let mut triangles = Vec::with_capacity(soup.len());
    for tri in soup {
        let ids: [u32; 3] = tri.map(|v| {
            *index.entry(v.map(f64::to_bits)).or_insert_with(|| {
                vertices.push(Vector::from(v) * scale);
                (vertices.len() - 1) as u32
            })
        });
        if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
            triangles.push(ids);
        }
    }
    TriangleMesh {
        vertices,
        triangles,
    }
}

/// A closed, consistently wound surface uses each directed edge exactly once and its reverse
/// exactly once. Vertices in the errors are in the file's `unit`, as its author reads them.
pub fn check_closed(mesh: &TriangleMesh, unit: Unit) -> Result<()> {
    let written = |v: Vector| {
        // Rounded, so that 10 mm reads 10, not 10.000000000000002.
        let v = (v / unit.metres() * 1e4).round() / 1e4;
        format!("({}, {}, {}) {}", v.x, v.y, v.z, unit.symbol())
    };
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    let open: Vec<&(u32, u32)> = directed
        .keys()
        .filter(|(a, b)| !directed.contains_key(&(*b, *a)))
        .collect();
    // The lowest, so that the message is the same in every run.
    if let Some((a, _)) = open.iter().min() {
        let v = mesh.vertices[*a as usize];
        bail!(
            "not closed: {} edges belong to one triangle only (one at vertex {}); grasping \
             needs a watertight surface",
            open.len(),
            written(v)
        );
    }
    if let Some((a, _)) = directed
        .iter()
        .filter(|(_, n)| **n > 1)
        .map(|(e, _)| e)
        .min()
    {
        let v = mesh.vertices[*a as usize];
        bail!(
            "not a consistently oriented surface: an edge at vertex {} is used twice in one direction",
            written(v)
        );
    }
    Ok(())
}

/// Signed volume and centroid by the divergence theorem (negative for inward winding).
pub fn volume_and_centroid(mesh: &TriangleMesh) -> (f64, Vector) {
    let mut volume = 0.0;
    let mut moment = Vector::ZERO;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        let v = a.dot(b.cross(c)) / 6.0;
        volume += v;
        moment += v * (a + b + c) / 4.0;
    }
    (
        volume,
        if volume != 0.0 {
            moment / volume
        } else {
            Vector::ZERO
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_OBJ: &str = "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nv 0 0 10\nv 10 0 10\nv 10 10 10\nv 0 10 10\n\
        f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    fn write(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("orchestrate-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn binary_stl(mesh: &TriangleMesh) -> Vec<u8> {
        let mut out = vec![0u8; 80];
        out.extend((mesh.triangles.len() as u32).to_le_bytes());
        for t in &mesh.triangles {
            out.extend([0u8; 12]);
            for &i in t {
                for c in mesh.vertices[i as usize].to_array() {
                    out.extend((c as f32).to_le_bytes());
                }
            }
            out.extend([0u8; 2]);
        }
        out
    }

    #[test]
    fn an_obj_cube_in_millimetres_has_its_volume_and_centre() {
        let mesh = load(&write("cube.obj", CUBE_OBJ.as_bytes()), Unit::Mm).unwrap();
        assert_eq!((mesh.vertices.len(), mesh.triangles.len()), (8, 12));
        let (v, c) = volume_and_centroid(&mesh);
        assert!((v - 1e-6).abs() < 1e-15, "{v}");
        assert!((c - Vector::splat(0.005)).length() < 1e-12);
    }

    #[test]
    fn binary_stl_round_trips_and_inward_winding_is_turned_outward() {
        let obj = load(&write("cube2.obj", CUBE_OBJ.as_bytes()), Unit::M).unwrap();
        let mut inward = obj.clone();
        for t in &mut inward.triangles {
            t.swap(1, 2);
        }
        let stl = load(&write("cube.stl", &binary_stl(&inward)), Unit::M).unwrap();
        let (v, _) = volume_and_centroid(&stl);
        assert!((v - 1000.0).abs() < 1e-9, "{v}");
    }

    #[test]
    fn ascii_stl_is_read() {
        let text = "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid t\n";
        let err = load(&write("open.stl", text.as_bytes()), Unit::M).unwrap_err();
        assert!(
            format!("{err:#}").contains("not closed: 3 edges"),
            "{err:#}"
        );
        // In the file's own unit, as its author reads its coordinates.
        let err = load(
            &write("open-mm.stl", text.replace(" 1 ", " 10 ").as_bytes()),
            Unit::Mm,
        )
        .unwrap_err();
        assert!(
            format!("{err:#}").contains(" mm);") && !format!("{err:#}").contains("0.01"),
            "{err:#}"
        );
    }

    #[test]
    fn bad_meshes_get_clear_errors() {
        let missing = load(Path::new("/nonexistent/part.stl"), Unit::M).unwrap_err();
        assert!(
            format!("{missing:#}").contains("cannot read the mesh /nonexistent/part.stl:"),
            "{missing:#}"
        );
        let relative = load(Path::new("nothere/part.stl"), Unit::M).unwrap_err();
        let at = std::env::current_dir().unwrap().join("nothere/part.stl");
        assert!(
            format!("{relative:#}").contains(&format!(
                "cannot read the mesh nothere/part.stl (looked for at {})",
                at.display()
            )),
            "{relative:#}"
        );
        let open = CUBE_OBJ.replace("f 5 6 7 8\n", "");
        let err = load(&write("open.obj", open.as_bytes()), Unit::M).unwrap_err();
        assert!(format!("{err:#}").contains("not closed"), "{err:#}");
        let err = load(&write("bad.obj", b"v 0 0 0\nf 1 2 3\n"), Unit::M).unwrap_err();
        assert!(
            format!("{err:#}").contains("line 2: face index `2` names no vertex"),
            "{err:#}"
        );
        let err = load(&write("part.ply", b"ply"), Unit::M).unwrap_err();
        assert!(
            err.to_string().contains("expected an .stl or .obj"),
            "{err}"
        );
    }
}
