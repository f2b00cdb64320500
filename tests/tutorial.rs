//! The tutorial (`docs/tutorial.md`, your own part), run as written (see `common::guide`). The
//! last command, the whole experiment, runs on tiny settings (4 training frames, one epoch, 2
//! frames per set) and must write the tables.

mod common;

#[test]
fn the_tutorial_runs_as_its_guide_shows_it() {
    let dir = common::scratch("tutorial");
    let reports = common::guide::run(
        "docs/tutorial.md",
        "tutorial",
        6,
        &[
            "render.frames=4",
            "finetune.train.epochs=1",
            "evaluate.sets=[{name: same-camera, camera: train, frames: 2, first_frame: 1000}, {name: other-camera, camera: side, frames: 2, first_frame: 2000}]",
        ],
        &dir,
    );
    use orchestrate::engine::Output as _;
    assert!(
        orchestrate::stages::ReportOutput::at(&reports)
            .tables_file()
            .exists()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn times_are_masked_and_other_numbers_kept() {
    assert_eq!(
        common::guide::without_times("built   x in 0.72 s; 5 built; about 2 s expected"),
        "built   x in _ s; 5 built; about 2 s expected"
    );
}
