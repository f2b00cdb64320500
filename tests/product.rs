//! docs/assemblies.md's tutorial: a product of your own (a plate with a hole, a pin standing in
//! it, a cap on the pin) from its CAD export to the episodes. The export's meshes are made
//! here, in the assembled frame and in mm as a CAD tool writes them, and must be the files in
//! `experiments/parts/product-export/` (`ORCHESTRATE_WRITE_PRODUCT=1` rewrites them); then the
//! guide's commands run as written (see `common::guide`).

mod common;

use orchestrate::engine::Output as _;
use orchestrate::stages::EpisodesOutput;

const EXPORT: &str = "experiments/parts/product-export";

/// A box `outer` (x, y in mm) from `z0` up to `z1` with a square hole `hole` wide along z from
/// its bottom up to `hole_top` (`z1`: through), centred on the z axis, as OBJ.
fn holed_box(comment: &str, outer: [f64; 2], z: [f64; 2], hole: Option<(f64, f64)>) -> String {
    let [sx, sy] = outer.map(|s| s / 2.0);
    let [z0, z1] = z;
    let square = |hx: f64, hy: f64, z: f64| {
        [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]].map(|[x, y]| format!("v {x} {y} {z}\n"))
    };
    let mut obj = format!("{comment}\n\n");
    obj.extend(square(sx, sy, z0));
    obj.extend(square(sx, sy, z1));
    // Outer walls, each quad counter-clockwise seen from outside.
    let mut faces = vec!["1 2 6 5", "2 3 7 6", "3 4 8 7", "4 1 5 8"];
    match hole {
        None => faces.extend(["1 4 3 2", "5 6 7 8"]),
        Some((width, top)) => {
            let h = width / 2.0;
            obj.extend(square(h, h, z0));
            obj.extend(square(h, h, top));
            // The bottom ring and the hole's walls.
            faces.extend(["1 9 10 2", "2 10 11 3", "3 11 12 4", "4 12 9 1"]);
            faces.extend(["10 9 13 14", "11 10 14 15", "12 11 15 16", "9 12 16 13"]);
            if top >= z1 {
                faces.extend(["5 6 14 13", "6 7 15 14", "7 8 16 15", "8 5 13 16"]);
            } else {
                faces.extend(["5 6 7 8", "13 16 15 14"]);
            }
        }
    }
    for f in faces {
        obj.push_str(&format!("f {f}\n"));
    }
    obj
}

/// The product, assembled on a platform whose top is at z = 100 mm.
fn product() -> Vec<(&'static str, String)> {
    vec![
        (
            "plate",
            holed_box(
                "# The plate: 70 x 40 x 10 mm with a 10.5 mm square hole through it.",
                [70.0, 40.0],
                [100.0, 110.0],
                Some((10.5, 110.0)),
            ),
        ),
        (
            "pin",
            holed_box(
                "# The pin: a 10 mm square post, 40 mm tall, standing in the plate's hole.",
                [10.0, 10.0],
                [100.0, 140.0],
                None,
            ),
        ),
        (
            "cap",
            holed_box(
                "# The cap: 20 x 20 x 12 mm with a blind 10.5 mm hole, 8 mm deep, on the pin's top.",
                [20.0, 20.0],
                [132.0, 144.0],
                Some((10.5, 140.0)),
            ),
        ),
    ]
}

#[test]
fn the_export_is_the_generated_product() {
    for (name, obj) in product() {
        let path = std::path::Path::new(EXPORT).join(format!("{name}.obj"));
        if std::env::var_os("ORCHESTRATE_WRITE_PRODUCT").is_some() {
            std::fs::create_dir_all(EXPORT).unwrap();
            std::fs::write(&path, &obj).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(
            committed,
            obj,
            "{} is not the generated mesh (ORCHESTRATE_WRITE_PRODUCT=1 rewrites it)",
            path.display()
        );
    }
}

#[test]
fn the_product_walk_through_reaches_its_episodes() {
    let dir = common::scratch("product");
    let reports = common::guide::run(
        "docs/assemblies.md",
        "product",
        5,
        &[
            "render.frames=4",
            "finetune.train.epochs=1",
            "evaluate.sets=[{name: same-camera, camera: train, frames: 2, first_frame: 1000}, {name: other-camera, camera: side, frames: 2, first_frame: 2000}]",
        ],
        &dir,
    );
    // The last run's own `--set`s make a variant, published beside the file's folder.
    let episodes = EpisodesOutput::at(&reports).table().unwrap();
    for step in ["1: plate", "2: pin", "3: cap", "**the assembly**"] {
        assert!(episodes.contains(step), "no `{step}` in:\n{episodes}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The cap lies on its top in its most probable stable pose, and none of its grasps there can
/// be placed (the hand meets the platform): `first_valid`, an export part's default, passes
/// that pose over and takes the next, where the labels, the training frames and the evaluation
/// frames are those of the pose set by hand.
#[test]
fn an_exported_part_whose_most_probable_pose_admits_nothing_takes_the_next_that_does() {
    use orchestrate::engine::Output as _;
    use orchestrate::stages::{LabelOutput, RenderOutput};
    let cache = common::scratch("product-first-valid");
    let file = std::path::Path::new("experiments/product.yaml");
    let small = [
        "render.frames=2",
        "evaluate.sets=[{name: same-camera, camera: train, frames: 2, first_frame: 1000}]",
    ];
    let targets = [
        "product@cap/label.alone",
        "product@cap/render",
        "product@cap/render.same-camera",
    ];
    let build = |resting: Option<&str>| {
        let mut sets = small.to_vec();
        sets.extend(resting);
        let (dag, outcomes) = common::run_targets(file, &sets, &cache, 2, &targets);
        assert_eq!(outcomes.failed(), 0, "{:?}", outcomes.outcomes);
        let dir = |label: &str| common::out_dir(&cache, &dag, label);
        let labels = |label: &str| LabelOutput::at(&dir(label)).labels().unwrap();
        let poses = |label: &str| -> Vec<_> {
            let frames = RenderOutput::at(&dir(label)).record().unwrap();
            frames.frames.into_iter().map(|f| f.object_pose).collect()
        };
        (
            labels("product@cap/label"),
            labels("product@cap/label.alone"),
            poses("product@cap/render"),
            poses("product@cap/render.same-camera"),
        )
    };
    let (first_valid, alone, training, evaluation) = build(None);
    let chosen = first_valid
        .resting
        .clone()
        .expect("the pose first_valid took");
    assert_eq!(chosen.stable, 1);
    let passed: Vec<usize> = chosen.passed_over.iter().map(|p| p.stable).collect();
    assert_eq!(passed, [0]);
    assert!(
        chosen.passed_over[0].reason.contains("hand - platform"),
        "{}",
        chosen.passed_over[0].reason
    );
    assert_eq!(alone.resting.as_ref().map(|c| c.stable), Some(1));
    let (by_hand, _, hand_training, hand_evaluation) =
        build(Some("assembly.export.parts.cap.pick.resting={stable: 1}"));
    assert_eq!(by_hand.resting, None);
    assert_eq!(
        (
            &first_valid.valid,
            &first_valid.invalid,
            &first_valid.counts
        ),
        (&by_hand.valid, &by_hand.invalid, &by_hand.counts)
    );
    assert_eq!(training, hand_training);
    assert_eq!(evaluation, hand_evaluation);
    let _ = std::fs::remove_dir_all(&cache);
}
