//! A scene: the part placed in the world among static obstacles (table, platform, fixtures).

use anyhow::{Result, bail};
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::query::{contact, distance};
use parry3d_f64::shape::{Cuboid, Shape};
use serde::{Deserialize, Serialize};

use super::guard::guarded;
use super::solid::{PoseSpec, Solid};
use super::stable::{Resting, rest_on_table};
use crate::spec::invalid::{Checked, MAX_LENGTH_M, expect};

/// Which scene, as an experiment describes it.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SceneSpec {
    /// The part resting on the empty table.
    Pick {
        resting: Resting,
        position: [f64; 2],
    },
    /// The part in its assembled pose among obstacles.
    Place {
        part_pose: PoseSpec,
        relative_to: Option<String>,
        obstacles: Vec<BoxSpec>,
    },
}

impl SceneSpec {
    pub fn name(&self) -> &'static str {
        match self {
            SceneSpec::Pick { .. } => "pick",
            SceneSpec::Place { .. } => "place",
        }
    }

    /// The scene with the part placed, checked to overlap nothing.
    pub fn build(&self, solid: &Solid) -> Result<Scene> {
        let scene = match self {
            SceneSpec::Pick { resting, position } => {
                Scene::new("pick", rest_on_table(solid, resting, *position)?, &[])?
            }
            SceneSpec::Place {
                part_pose,
                relative_to,
                obstacles,
            } => {
                let t_world_object = match relative_to {
                    None => part_pose.to_pose(),
                    Some(name) => {
                        let Some(fixture) = obstacles.iter().find(|o| o.name == *name) else {
                            let names: Vec<&str> =
                                obstacles.iter().map(|o| o.name.as_str()).collect();
                            bail!(
                                "the place pose is relative to `{name}`, which is not an obstacle (there are: {})",
                                names.join(", ")
                            );
                        };
                        fixture.pose.to_pose() * part_pose.to_pose()
                    }
                };
                Scene::new("place", t_world_object, obstacles)?
            }
        };
        scene.check_part_is_free(solid)?;
        Ok(scene)
    }
}

/// A box-shaped obstacle as written in experiment files; fixtures are several of these.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    pub name: String,
    /// Edge lengths (m).
    pub size: [f64; 3],
    /// T_world_box (or T_fixture_box inside a fixture).
    #[serde(default)]
    pub pose: PoseSpec,
}

/// The table: a slab whose top is the plane z = 0 of the world.
pub const TABLE: &str = "table";

#[derive(Clone, Debug)]
pub struct Obstacle {
    pub name: String,
    pub t_world_obstacle: Pose3,
    pub shape: Cuboid,
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub t_world_object: Pose3,
    pub obstacles: Vec<Obstacle>,
}

/// Penetration (m) beyond which two bodies count as overlapping rather than touching.
const TOUCH: f64 = 1e-4;

impl BoxSpec {
    pub fn validate(&self) -> Checked {
        expect(
            "size",
            self.size
                .iter()
                .all(|x| x.is_finite() && *x > 0.0 && *x <= MAX_LENGTH_M),
            || {
                format!(
                    "`{}`: edge lengths must be positive, at most {MAX_LENGTH_M} m, got {:?}",
                    self.name, self.size
                )
            },
        )?;
        self.pose.validate().map_err(|e| e.within("pose"))
    }

    /// The box as an obstacle, its pose taken as T_world_box.
    pub fn obstacle(&self) -> Obstacle {
        Obstacle {
            name: self.name.clone(),
            t_world_obstacle: self.pose.to_pose(),
            shape: Cuboid::new(Vector::from(self.size) / 2.0),
        }
    }
}

impl Scene {
    /// The table (1.5 m square, 5 cm thick, top at z = 0) and the given boxes.
    pub fn new(name: &str, t_world_object: Pose3, boxes: &[BoxSpec]) -> Result<Scene> {
        let mut obstacles = vec![Obstacle {
            name: TABLE.to_string(),
            t_world_obstacle: Pose3::from_translation(Vector::new(0.0, 0.0, -0.025)),
            shape: Cuboid::new(Vector::new(0.75, 0.75, 0.025)),
        }];
        for b in boxes {
            if b.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                bail!(
                    "obstacle `{}`: size {:?} must be positive lengths in metres",
                    b.name,
                    b.size
                );
            }
            obstacles.push(b.obstacle());
        }
        Ok(Scene {
            name: name.to_string(),
            t_world_object,
            obstacles,
        })
    }

    /// The first obstacle that `shape` at `t_world_shape` overlaps by more than a touch.
    pub fn collision(&self, t_world_shape: &Pose3, shape: &dyn Shape) -> Option<&str> {
        self.obstacles
            .iter()
            .find(|o| penetrates(t_world_shape, shape, &o.t_world_obstacle, &o.shape))
            .map(|o| o.name.as_str())
    }

    /// Rejects a scene whose part overlaps an obstacle: a place pose inside a fixture, or a
    /// part sunk into the table.
    pub fn check_part_is_free(&self, solid: &Solid) -> Result<()> {
        for (t_object_shape, shape) in solid.shapes() {
            let pose = self.t_world_object * *t_object_shape;
            for o in &self.obstacles {
                let hit = guarded(
                    || self.describe_query(o),
                    || penetrates(&pose, shape.as_ref(), &o.t_world_obstacle, &o.shape),
                )?;
                if hit {
                    bail!(
                        "scene `{}`: the part overlaps `{}` in its pose here; move the part or the obstacle",
                        self.name,
                        o.name
                    );
                }
            }
        }
        Ok(())
    }

    fn describe_query(&self, o: &Obstacle) -> String {
        format!(
            "scene `{}`: the part against obstacle `{}` (half extents {:?} m)",
            self.name,
            o.name,
            o.shape.half_extents.to_array()
        )
    }

    /// The obstacle nearest the part and how far the part is from it (0 when touching): a
    /// part placed near nothing would fall when the hand lets go.
    pub fn nearest_obstacle(&self, solid: &Solid) -> Result<Option<(&str, f64)>> {
        let mut gaps = Vec::with_capacity(self.obstacles.len());
        for o in &self.obstacles {
            let mut gap = f64::INFINITY;
            for (t_object_shape, shape) in solid.shapes() {
                let pose = self.t_world_object * *t_object_shape;
                let d = guarded(
                    || self.describe_query(o),
                    || distance(&pose, shape.as_ref(), &o.t_world_obstacle, &o.shape),
                )?;
                if let Ok(d) = d {
                    gap = gap.min(d.distance);
                }
            }
            gaps.push((o.name.as_str(), gap));
        }
        Ok(gaps.into_iter().min_by(|a, b| a.1.total_cmp(&b.1)))
    }
}

fn penetrates(p1: &Pose3, s1: &dyn Shape, p2: &Pose3, s2: &dyn Shape) -> bool {
    matches!(contact(p1, s1, p2, s2, 0.0), Ok(Some(c)) if c.dist < -TOUCH)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::solid::{Part, Primitive};

    fn cube() -> Solid {
        Solid::new(&[Part {
            shape: Primitive::Box { size: [0.04; 3] },
            pose: PoseSpec::default(),
        }])
        .unwrap()
    }

    #[test]
    fn a_part_resting_on_the_table_is_free_and_one_sunk_into_it_is_not() {
        let resting = Scene::new(
            "pick",
            Pose3::from_translation(Vector::new(0.0, 0.0, 0.02)),
            &[],
        )
        .unwrap();
        resting.check_part_is_free(&cube()).unwrap();
        let sunk = Scene::new(
            "pick",
            Pose3::from_translation(Vector::new(0.0, 0.0, 0.01)),
            &[],
        )
        .unwrap();
        let err = sunk.check_part_is_free(&cube()).unwrap_err();
        assert!(err.to_string().contains("overlaps `table`"), "{err}");
    }

    #[test]
    fn a_place_pose_inside_a_fixture_is_an_error() {
        let block = BoxSpec {
            name: "fixture".into(),
            size: [0.1, 0.1, 0.1],
            pose: PoseSpec {
                position: [0.3, 0.0, 0.05],
                rpy_deg: [0.0; 3],
            },
        };
        let scene = Scene::new(
            "place",
            Pose3::from_translation(Vector::new(0.3, 0.0, 0.05)),
            &[block],
        )
        .unwrap();
        let err = scene.check_part_is_free(&cube()).unwrap_err();
        assert!(err.to_string().contains("overlaps `fixture`"), "{err}");
    }

    #[test]
    fn the_nearest_obstacle_of_a_floating_part_is_its_gap_away() {
        let floating = Scene::new(
            "place",
            Pose3::from_translation(Vector::new(0.0, 0.0, 0.1)),
            &[],
        )
        .unwrap();
        let (name, gap) = floating.nearest_obstacle(&cube()).unwrap().unwrap();
        assert_eq!(name, TABLE);
        assert!((gap - 0.08).abs() < 1e-9, "{gap}");
    }
}
