//! Files for NumPy, read back by NumPy itself (the project's virtual environment has it).

use std::process::Command;

use orchestrate::dataset::npz::write_npz;

#[test]
fn numpy_loads_our_npz_with_the_right_name_shape_dtype_and_values() {
    let dir = std::env::temp_dir().join(format!("orchestrate-numpy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let depth: Vec<f32> = (0..480 * 640)
        .map(|i| 0.5 + (i % 640) as f32 * 1e-4)
        .collect();
    write_npz(&dir.join("depth.npz"), &depth, &[480, 640]).unwrap();
    write_npz(&dir.join("mask.npz"), &[0u8, 1, 2, 3], &[2, 2, 1]).unwrap();
    let script = r#"
import sys, numpy as np
d = np.load(sys.argv[1] + '/depth.npz')
assert d.files == ['arr_0'], d.files
a = d['arr_0']
assert a.shape == (480, 640) and a.dtype == np.float32, (a.shape, a.dtype)
assert abs(a[3, 639] - (0.5 + 639e-4)) < 1e-6
m = np.load(sys.argv[1] + '/mask.npz')['arr_0']
assert m.shape == (2, 2, 1) and m.dtype == np.uint8 and m[1, 1, 0] == 3
print('ok')
"#;
    let python = concat!(env!("CARGO_MANIFEST_DIR"), "/.venv/bin/python");
    let out = Command::new(python)
        .args(["-c", script, dir.to_str().unwrap()])
        .output()
        .expect("the project's .venv (scripts/setup) provides numpy");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
