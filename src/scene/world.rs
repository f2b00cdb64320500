//! A scene: the part placed in the world among static obstacles (table, platform, fixtures).

use std::sync::Arc;

use anyhow::{Context as _, Result, bail};
use parry3d_f64::math::{Pose3, Vector};
use parry3d_f64::query::{contact, distance};
use parry3d_f64::shape::{Cuboid, Shape, SharedShape};
use serde::{Deserialize, Serialize};

use super::guard::guarded;
use super::mesh::{self, MeshSpec};
use super::solid::{Part, PoseSpec, Solid};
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
        obstacles: Vec<ObstacleSpec>,
    },
}

impl SceneSpec {
    pub fn name(&self) -> &'static str {
        match self {
            SceneSpec::Pick { .. } => "pick",
            SceneSpec::Place { .. } => "place",
        }
    }

    /// The obstacles it places besides the table.
    pub fn obstacles(&self) -> &[ObstacleSpec] {
        match self {
            SceneSpec::Pick { .. } => &[],
            SceneSpec::Place { obstacles, .. } => obstacles,
        }
    }

    /// The pick scene with the part resting as `resting` says; the place scene as it is.
    pub fn with_resting(&self, resting: Resting) -> SceneSpec {
        match self {
            SceneSpec::Pick { position, .. } => SceneSpec::Pick {
                resting,
                position: *position,
            },
            SceneSpec::Place { .. } => self.clone(),
        }
    }

    /// The place scene with the part alone in its pose: its obstacles removed (the table
    /// stays, as in every scene); the pick scene as it is.
    pub fn isolated(&self) -> Result<SceneSpec> {
        Ok(match self {
            SceneSpec::Pick { .. } => self.clone(),
            SceneSpec::Place {
                part_pose,
                relative_to,
                obstacles,
            } => SceneSpec::Place {
                part_pose: PoseSpec::from_pose(&t_world_placed(
                    part_pose,
                    relative_to.as_deref(),
                    obstacles,
                )?),
                relative_to: None,
                obstacles: Vec::new(),
            },
        })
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
            } => Scene::new(
                "place",
                t_world_placed(part_pose, relative_to.as_deref(), obstacles)?,
                obstacles,
            )?,
        };
        scene.check_part_is_free(solid)?;
        Ok(scene)
    }
}

/// A place scene's T_world_object: `part_pose` in the world, or relative to the obstacle
/// `relative_to` names.
fn t_world_placed(
    part_pose: &PoseSpec,
    relative_to: Option<&str>,
    obstacles: &[ObstacleSpec],
) -> Result<Pose3> {
    let Some(name) = relative_to else {
        return Ok(part_pose.to_pose());
    };
    let Some(fixture) = obstacles.iter().find(|o| o.name == name) else {
        let names: Vec<&str> = obstacles.iter().map(|o| o.name.as_str()).collect();
        bail!(
            "the place pose is relative to `{name}`, which is not an obstacle (there are: {})",
            names.join(", ")
        );
    };
    Ok(fixture.pose.to_pose() * part_pose.to_pose())
}

/// An obstacle as written in experiment files: a box (`size`) or a closed mesh (`mesh`), posed;
/// fixtures are several of these. A mesh enters a key by its unit only (its file by content,
/// as the stage's input).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub name: String,
    /// Edge lengths (m) of a box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 3]>,
    /// A closed STL or OBJ mesh instead of a box, in its own frame.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        serialize_with = "mesh::key_form"
    )]
    pub mesh: Option<MeshSpec>,
    /// A union of posed primitives instead of a box (an assembly's earlier part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<Vec<Part>>,
    /// T_world_obstacle (or T_fixture_obstacle inside a fixture).
    #[serde(default)]
    pub pose: PoseSpec,
}

/// What an obstacle is made of.
#[derive(Clone, Debug)]
pub enum Body {
    Box(Cuboid),
    /// A mesh fixture, or an earlier part of an assembly in its assembled pose.
    Solid(Arc<Solid>),
}

/// The table: a slab whose top is the plane z = 0 of the world.
pub const TABLE: &str = "table";

#[derive(Clone, Debug)]
pub struct Obstacle {
    pub name: String,
    pub t_world_obstacle: Pose3,
    pub body: Body,
}

impl Obstacle {
    pub fn new_box(name: &str, t_world_obstacle: Pose3, half_extents: Vector) -> Obstacle {
        Obstacle {
            name: name.to_string(),
            t_world_obstacle,
            body: Body::Box(Cuboid::new(half_extents)),
        }
    }

    /// Whether `f` holds for one of its convex pieces (a box, a solid's primitives, a mesh),
    /// each at its pose in the world.
    pub fn any_piece(&self, mut f: impl FnMut(&Pose3, &dyn Shape) -> bool) -> bool {
        match &self.body {
            Body::Box(c) => f(&self.t_world_obstacle, c),
            Body::Solid(s) => s
                .shapes()
                .iter()
                .any(|(t, shape)| f(&(self.t_world_obstacle * *t), shape.as_ref())),
        }
    }

    /// Its pieces as shared shapes, for a world that keeps them (the robot check).
    pub fn pieces(&self) -> Vec<(Pose3, SharedShape)> {
        match &self.body {
            Body::Box(c) => vec![(self.t_world_obstacle, SharedShape::new(*c))],
            Body::Solid(s) => s
                .shapes()
                .iter()
                .map(|(t, shape)| (self.t_world_obstacle * *t, shape.clone()))
                .collect(),
        }
    }

    /// Its size in words, for errors.
    fn extent(&self) -> String {
        match &self.body {
            Body::Box(c) => format!("a box of half extents {:?} m", c.half_extents.to_array()),
            Body::Solid(s) => {
                let (lo, hi) = s.aabb();
                format!("a solid {:?} m across", (hi - lo).to_array())
            }
        }
    }
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub t_world_object: Pose3,
    pub obstacles: Vec<Obstacle>,
}

/// Penetration (m) beyond which two bodies count as overlapping rather than touching.
const TOUCH: f64 = 1e-4;

impl ObstacleSpec {
    /// A box obstacle.
    pub fn new_box(name: &str, size: [f64; 3], pose: PoseSpec) -> ObstacleSpec {
        ObstacleSpec {
            name: name.to_string(),
            size: Some(size),
            mesh: None,
            parts: None,
            pose,
        }
    }

    pub fn validate(&self) -> Checked {
        match (&self.size, &self.mesh, &self.parts) {
            (Some(size), None, None) => expect(
                "size",
                size.iter()
                    .all(|x| x.is_finite() && *x > 0.0 && *x <= MAX_LENGTH_M),
                || {
                    format!(
                        "`{}`: edge lengths must be positive, at most {MAX_LENGTH_M} m, got {:?}",
                        self.name, size
                    )
                },
            )?,
            (None, Some(_), None) | (None, None, Some(_)) => {}
            _ => {
                return Err(crate::spec::Invalid::new(
                    "",
                    format!(
                        "`{}`: an obstacle is a box (`size`), a mesh (`mesh`) or primitives \
                         (`parts`), one of them",
                        self.name
                    ),
                ));
            }
        }
        self.pose.validate().map_err(|e| e.within("pose"))
    }

    /// The mesh file, which enters the stages that build this obstacle by content.
    pub fn mesh_file(&self) -> Option<&std::path::Path> {
        self.mesh.as_ref().map(|m| m.file.as_path())
    }

    /// The obstacle, its pose taken as T_world_obstacle; a mesh is read and checked closed.
    pub fn obstacle(&self) -> Result<Obstacle> {
        let body = match (&self.size, &self.mesh, &self.parts) {
            (Some(size), None, None) => {
                if size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                    bail!(
                        "obstacle `{}`: size {size:?} must be positive lengths in metres",
                        self.name
                    );
                }
                Body::Box(Cuboid::new(Vector::from(*size) / 2.0))
            }
            (None, Some(m), None) => {
                let solid = Solid::from_mesh(m.load()?)
                    .with_context(|| format!("obstacle `{}`", self.name))?;
                Body::Solid(Arc::new(solid))
            }
            (None, None, Some(parts)) => Body::Solid(Arc::new(
                Solid::new(parts).with_context(|| format!("obstacle `{}`", self.name))?,
            )),
            _ => bail!(
                "obstacle `{}`: an obstacle is a box (`size`), a mesh (`mesh`) or primitives \
                 (`parts`), one of them",
                self.name
            ),
        };
        Ok(Obstacle {
            name: self.name.clone(),
            t_world_obstacle: self.pose.to_pose(),
            body,
        })
    }
}

impl Scene {
    /// The table (1.5 m square, 5 cm thick, top at z = 0) and the given boxes.
    pub fn new(name: &str, t_world_object: Pose3, specs: &[ObstacleSpec]) -> Result<Scene> {
        let mut obstacles = vec![Obstacle::new_box(
            TABLE,
            Pose3::from_translation(Vector::new(0.0, 0.0, -0.025)),
            Vector::new(0.75, 0.75, 0.025),
        )];
        for o in specs {
            obstacles.push(o.obstacle()?);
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
            .find(|o| o.any_piece(|t, piece| penetrates(t_world_shape, shape, t, piece)))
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
                    || o.any_piece(|t, piece| penetrates(&pose, shape.as_ref(), t, piece)),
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
            "scene `{}`: the part against obstacle `{}` ({})",
            self.name,
            o.name,
            o.extent()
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
                guarded(
                    || self.describe_query(o),
                    || {
                        o.any_piece(|t, piece| {
                            if let Ok(d) = distance(&pose, shape.as_ref(), t, piece) {
                                gap = gap.min(d.distance);
                            }
                            false
                        })
                    },
                )?;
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
    fn the_isolated_place_scene_keeps_the_parts_world_pose_and_drops_the_obstacles() {
        let platform = ObstacleSpec::new_box(
            "platform",
            [0.2, 0.2, 0.1],
            PoseSpec {
                position: [0.5, 0.3, 0.05],
                ..PoseSpec::default()
            },
        );
        let place = SceneSpec::Place {
            part_pose: PoseSpec {
                position: [0.0, 0.0, 0.07],
                ..PoseSpec::default()
            },
            relative_to: Some("platform".into()),
            obstacles: vec![platform],
        };
        let SceneSpec::Place {
            part_pose,
            relative_to,
            obstacles,
        } = place.isolated().unwrap()
        else {
            panic!("a place scene stays one");
        };
        assert!(relative_to.is_none() && obstacles.is_empty());
        for (got, want) in part_pose.position.iter().zip([0.5, 0.3, 0.12]) {
            assert!((got - want).abs() < 1e-12, "{part_pose:?}");
        }
        assert!(place.build(&cube()).is_ok());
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
        let block = ObstacleSpec::new_box(
            "fixture",
            [0.1, 0.1, 0.1],
            PoseSpec {
                position: [0.3, 0.0, 0.05],
                rpy_deg: [0.0; 3],
            },
        );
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
