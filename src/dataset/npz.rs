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
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut zip = zip::ZipArchive::new(file).with_context(what)?;
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(
        &mut zip.by_name("arr_0.npy").with_context(what)?,
        &mut bytes,
    )?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" || bytes[6] != 1 {
        bail!("{}: not a version-1 .npy array", what());
    }
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).with_context(what)?;
    if !header.contains(&format!("'descr': '{}'", T::DESCR))
        || header.contains("'fortran_order': True")
    {
        bail!("{}: found header {header}", what());
    }
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .with_context(what)?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>())
        .collect::<Result<_, _>>()
        .with_context(what)?;
    let data: Vec<T> = bytes[10 + len..]
        .chunks_exact(T::SIZE)
        .map(T::read_le)
        .collect();
    if data.len() != shape.iter().product::<usize>() {
        bail!("{}: shape {shape:?} but {} values", what(), data.len());
    }
    Ok((data, shape))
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
