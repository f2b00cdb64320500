//! NumPy's `.npy` and `.npz` files, as `np.save` and `np.savez_compressed` write them: what
//! gqcnn's loader and a user's `numpy.load` read.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// An element type with its NumPy `descr`.
pub trait Element: Copy {
    const DESCR: &'static str;
    const SIZE: usize;
    fn write_le(self, out: &mut Vec<u8>);
    fn read_le(bytes: &[u8]) -> Self;
}

macro_rules! element {
    ($t:ty, $descr:literal) => {
        impl Element for $t {
            const DESCR: &'static str = $descr;
            const SIZE: usize = std::mem::size_of::<$t>();
            fn write_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn read_le(bytes: &[u8]) -> Self {
                <$t>::from_le_bytes(bytes.try_into().expect("SIZE bytes"))
            }
        }
    };
}

element!(f32, "<f4");
element!(f64, "<f8");
element!(u8, "|u1");
element!(u32, "<u4");
element!(i64, "<i8");

/// The bytes of a C-ordered `.npy` array of `shape`.
pub fn npy<T: Element>(data: &[T], shape: &[usize]) -> Result<Vec<u8>> {
    let count: usize = shape.iter().product();
    if count != data.len() {
        bail!(
            "shape {shape:?} holds {count} elements, the data has {}",
            data.len()
        );
    }
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape_text}, }}",
        T::DESCR
    );
    // Magic (6) + version (2) + length (2) + header, padded to a multiple of 64, ending in \n.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.div_ceil(64) * 64 - unpadded));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * std::mem::size_of::<T>());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for x in data {
        x.write_le(&mut out);
    }
    Ok(out)
}

/// Writes `path` as `np.savez_compressed` does for one array: `arr_0.npy`, deflated.
pub fn write_npz<T: Element>(path: &Path, data: &[T], shape: &[usize]) -> Result<()> {
    let bytes = npy(data, shape)?;
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    zip.start_file("arr_0.npy", options)?;
    zip.write_all(&bytes)?;
    zip.finish()?;
    Ok(())
}

/// Reads an array of `T` written by [`write_npz`] (or `np.savez`): its data and shape.
pub fn read_npz<T: Element>(path: &Path) -> Result<(Vec<T>, Vec<usize>)> {
    let what = || {
        format!(
            "{} (expected an .npz whose arr_0 has dtype {})",
            path.display(),
            T::DESCR
        )
    };
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let array = npz_array(&bytes, "arr_0").with_context(what)?;
    let array = Npy::parse(&array).with_context(what)?;
    Ok((array.to_vec().with_context(what)?, array.shape))
}

/// The bytes of the `.npy` member `name` of an `.npz` archive.
pub fn npz_array(npz: &[u8], name: &str) -> Result<Vec<u8>> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(npz)).context("not a zip archive")?;
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(
        &mut zip
            .by_name(&format!("{name}.npy"))
            .with_context(|| format!("no array `{name}` in the archive"))?,
        &mut bytes,
    )?;
    Ok(bytes)
}

/// A parsed `.npy` array: its dtype, shape and little-endian data, borrowed.
#[derive(Debug)]
pub struct Npy<'a> {
    pub descr: String,
    pub shape: Vec<usize>,
    pub data: &'a [u8],
}

impl<'a> Npy<'a> {
    /// A version-1 or -2, C-ordered array.
    pub fn parse(bytes: &'a [u8]) -> Result<Npy<'a>> {
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" || !matches!(bytes[6], 1 | 2) {
            bail!("not a version-1 or -2 .npy array");
        }
        let (len, start) = if bytes[6] == 1 {
            (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
        } else if bytes.len() >= 12 {
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        } else {
            bail!("a truncated .npy header");
        };
        let header = bytes
            .get(start..start + len)
            .context("a truncated .npy header")?;
        let header = std::str::from_utf8(header).context("a .npy header that is not text")?;
        if header.contains("'fortran_order': True") {
            bail!("a Fortran-ordered array; save it C-ordered (np.ascontiguousarray)");
        }
        let descr = header
            .split("'descr': '")
            .nth(1)
            .and_then(|s| s.split('\'').next())
            .with_context(|| format!("no dtype in the header {header}"))?
            .to_string();
        let shape_text = header
            .split("'shape': (")
            .nth(1)
            .and_then(|s| s.split(')').next())
            .with_context(|| format!("no shape in the header {header}"))?;
        let shape: Vec<usize> = shape_text
            .split(',')
            .map(str::trim)
            .filter(|d| !d.is_empty())
            .map(|d| d.parse::<usize>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("a shape that is not whole numbers: ({shape_text})"))?;
        Ok(Npy {
            descr,
            shape,
            data: &bytes[start + len..],
        })
    }

    /// The values as `T`, which must be the array's dtype.
    pub fn to_vec<T: Element>(&self) -> Result<Vec<T>> {
        if self.descr != T::DESCR {
            bail!("dtype {}, expected {}", self.descr, T::DESCR);
        }
        let count: usize = self.shape.iter().product();
        if self.data.len() != count * T::SIZE {
            bail!(
                "shape {:?} but {} bytes of data",
                self.shape,
                self.data.len()
            );
        }
        Ok(self.data.chunks_exact(T::SIZE).map(T::read_le).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_arrays_round_trip_through_npz() {
        let path = std::env::temp_dir().join(format!("orchestrate-npz-{}.npz", std::process::id()));
        write_npz(&path, &[1.5f32, -2.0, 3.25, 0.0, 5.0, 6.0], &[3, 2]).unwrap();
        let (data, shape) = read_npz::<f32>(&path).unwrap();
        assert_eq!(
            (data, shape),
            (vec![1.5, -2.0, 3.25, 0.0, 5.0, 6.0], vec![3, 2])
        );
        let err = read_npz::<i64>(&path).unwrap_err().to_string();
        assert!(err.contains("dtype <i8"), "{err}");
        write_npz(&path, &[3i64, -4], &[2]).unwrap();
        assert_eq!(read_npz::<i64>(&path).unwrap(), (vec![3, -4], vec![2]));
        std::fs::write(&path, b"not a zip").unwrap();
        assert!(
            read_npz::<f32>(&path)
                .unwrap_err()
                .to_string()
                .contains("expected an .npz")
        );
    }

    #[test]
    fn headers_are_padded_to_64_bytes_and_name_the_shape() {
        let bytes = npy(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0], &[2, 3]).unwrap();
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"));
        assert!(header.ends_with('\n'));
        assert_eq!(bytes.len(), 10 + len + 24);
        assert_eq!(&bytes[10 + len..10 + len + 4], &1.0f32.to_le_bytes());
        assert!(npy(&[1u8, 2], &[3]).is_err());
        let one_d = npy(&[7i64], &[1]).unwrap();
        assert!(
            std::str::from_utf8(&one_d[10..])
                .unwrap()
                .contains("'shape': (1,)")
        );
    }
}
