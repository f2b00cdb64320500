//! Files for NumPy, read back by NumPy itself (the project's virtual environment has it).

use orchestrate::dataset::npz::write_npz;

mod common;

#[test]
fn numpy_loads_our_npz_with_the_right_name_shape_dtype_and_values() {
    let dir = common::scratch("numpy");
    let depth: Vec<f32> = (0..480 * 640)
        .map(|i| 0.5 + (i % 640) as f32 * 1e-4)
        .collect();
    write_npz(&dir.join("depth.npz"), &depth, &[480, 640]).unwrap();
    write_npz(&dir.join("mask.npz"), &[0u8, 1, 2, 3], &[2, 2, 1]).unwrap();
    common::numpy_check("npz.py", &dir);
    let _ = std::fs::remove_dir_all(&dir);
}
