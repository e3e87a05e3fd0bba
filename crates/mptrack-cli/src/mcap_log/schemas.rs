//! The JSON schemas embedded in `run.mcap` (schema encoding `jsonschema`).
//!
//! The `foxglove.*` schemas are written here from Foxglove's documented message
//! definitions (field names, types and meanings), for the types this log uses and every
//! type they contain. Each object lists all of its documented fields as `required` and
//! allows no others (`additionalProperties: false`), so a message that validates against
//! these schemas carries exactly the documented fields. Nested types are written out in
//! place, without `$ref`, as Foxglove's own JSON schemas are.
//!
//! Foxglove's JSON encoding: a `time` is `{sec, nsec}` (unsigned seconds and nanoseconds
//! since the epoch), a `duration` `{sec, nsec}` with signed seconds, an enum its integer
//! value, `bytes` a base64 string.
//!
//! The `mptrack.*` schemas describe the JSON channels of the log columns
//! ([`mptrack_sim::sim::LOG_COLUMNS`]), each with its unit; a number that is not finite
//! is written as `null` (JSON has no NaN), so those fields are `number` or `null`.

use serde_json::{Map, Value, json};

/// An object type: `title`, `description` and its properties, all required, no others.
fn object(title: &str, description: &str, props: Vec<(&str, Value)>) -> Value {
    let required: Vec<&str> = props.iter().map(|(k, _)| *k).collect();
    let properties: Map<String, Value> =
        props.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn boolean(description: &str) -> Value {
    json!({"type": "boolean", "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

/// `time`: seconds and nanoseconds since the epoch, both unsigned.
fn time(description: &str) -> Value {
    json!({
        "title": "time",
        "description": description,
        "type": "object",
        "properties": {
            "sec": {"type": "integer", "minimum": 0, "maximum": u32::MAX},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
        "additionalProperties": false,
    })
}

/// `duration`: signed seconds and unsigned nanoseconds.
fn duration(description: &str) -> Value {
    json!({
        "title": "duration",
        "description": description,
        "type": "object",
        "properties": {
            "sec": {"type": "integer", "minimum": i32::MIN, "maximum": i32::MAX},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
        "additionalProperties": false,
    })
}

/// An integer enum: the values and their names in the description.
fn int_enum(title: &str, description: &str, values: &[(&str, u32)]) -> Value {
    let names: Vec<String> = values.iter().map(|(n, v)| format!("{v} = {n}")).collect();
    json!({
        "title": title,
        "description": format!("{description} ({})", names.join(", ")),
        "type": "integer",
        "enum": values.iter().map(|(_, v)| *v).collect::<Vec<_>>(),
    })
}

fn vector3(description: &str) -> Value {
    object(
        "foxglove.Vector3",
        description,
        vec![
            ("x", number("x coordinate length")),
            ("y", number("y coordinate length")),
            ("z", number("z coordinate length")),
        ],
    )
}

fn point3(description: &str) -> Value {
    object(
        "foxglove.Point3",
        description,
        vec![
            ("x", number("x coordinate position")),
            ("y", number("y coordinate position")),
            ("z", number("z coordinate position")),
        ],
    )
}

fn quaternion(description: &str) -> Value {
    object(
        "foxglove.Quaternion",
        description,
        vec![
            ("x", number("x value")),
            ("y", number("y value")),
            ("z", number("z value")),
            ("w", number("w value")),
        ],
    )
}

fn pose(description: &str) -> Value {
    object(
        "foxglove.Pose",
        description,
        vec![
            ("position", vector3("Point denoting position in 3D space")),
            (
                "orientation",
                quaternion("Quaternion denoting orientation in 3D space"),
            ),
        ],
    )
}

fn color(description: &str) -> Value {
    let c = |d: &str| json!({"type": "number", "minimum": 0, "maximum": 1, "description": d});
    object(
        "foxglove.Color",
        description,
        vec![
            ("r", c("Red value between 0 and 1")),
            ("g", c("Green value between 0 and 1")),
            ("b", c("Blue value between 0 and 1")),
            ("a", c("Alpha value between 0 and 1")),
        ],
    )
}

fn key_value_pair() -> Value {
    object(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        vec![("key", string("Key")), ("value", string("Value"))],
    )
}

fn indices(description: &str) -> Value {
    array(json!({"type": "integer", "minimum": 0}), description)
}

fn arrow_primitive() -> Value {
    object(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        vec![
            (
                "pose",
                pose(
                    "Position of the arrow's tail and orientation of the arrow. Identity orientation means the arrow points in the +x direction.",
                ),
            ),
            ("shaft_length", number("Length of the arrow shaft")),
            ("shaft_diameter", number("Diameter of the arrow shaft")),
            ("head_length", number("Length of the arrow head")),
            ("head_diameter", number("Diameter of the arrow head")),
            ("color", color("Color of the arrow")),
        ],
    )
}

/// A primitive made of a pose, a size and a color (cube, sphere).
fn sized_primitive(title: &str, description: &str, what: &str) -> Value {
    object(
        title,
        description,
        vec![
            (
                "pose",
                pose(&format!(
                    "Position of the center of the {what} and orientation of the {what}"
                )),
            ),
            (
                "size",
                vector3(&format!("Size of the {what} along each axis")),
            ),
            ("color", color(&format!("Color of the {what}"))),
        ],
    )
}

fn cylinder_primitive() -> Value {
    object(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        vec![
            (
                "pose",
                pose(
                    "Position of the center of the cylinder and orientation of the cylinder. The flat face(s) are perpendicular to the z-axis.",
                ),
            ),
            ("size", vector3("Size of the cylinder's bounding box")),
            (
                "bottom_scale",
                number(
                    "0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom of the bounding box",
                ),
            ),
            (
                "top_scale",
                number(
                    "0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the bounding box",
                ),
            ),
            ("color", color("Color of the cylinder")),
        ],
    )
}

fn line_primitive() -> Value {
    object(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        vec![
            (
                "type",
                int_enum(
                    "foxglove.LineType",
                    "Drawing primitive to use for lines",
                    &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
                ),
            ),
            ("pose", pose("Origin of lines relative to reference frame")),
            (
                "thickness",
                json!({"type": "number", "minimum": 0, "description": "Line thickness"}),
            ),
            (
                "scale_invariant",
                boolean(
                    "Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)",
                ),
            ),
            ("points", array(point3("A vertex"), "Points along the line")),
            (
                "color",
                color(
                    "Solid color to use for the whole line. One of `color` or `colors` must be provided.",
                ),
            ),
            (
                "colors",
                array(
                    color("A vertex color"),
                    "Per-point colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided.",
                ),
            ),
            (
                "indices",
                indices(
                    "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data. If omitted or empty, indexing will not be used.",
                ),
            ),
        ],
    )
}

fn triangle_list_primitive() -> Value {
    object(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        vec![
            (
                "pose",
                pose("Origin of triangles relative to reference frame"),
            ),
            (
                "points",
                array(
                    point3("A vertex"),
                    "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)",
                ),
            ),
            (
                "color",
                color(
                    "Solid color to use for the whole shape. One of `color` or `colors` must be provided.",
                ),
            ),
            (
                "colors",
                array(
                    color("A vertex color"),
                    "Per-vertex colors (if specified, must have the same length as `points`). One of `color` or `colors` must be provided.",
                ),
            ),
            (
                "indices",
                indices(
                    "Indices into the `points` and `colors` attribute arrays, which can be used to avoid duplicating attribute data. If omitted or empty, indexing will not be used.",
                ),
            ),
        ],
    )
}

fn text_primitive() -> Value {
    object(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        vec![
            (
                "pose",
                pose(
                    "Position of the center of the text box and orientation of the text. Identity orientation means the text is oriented in the xy-plane and flows from -x to +x.",
                ),
            ),
            (
                "billboard",
                boolean(
                    "Whether the text should respect `pose.orientation` (false) or always face the camera (true)",
                ),
            ),
            (
                "font_size",
                number("Font size (height of one line of text)"),
            ),
            (
                "scale_invariant",
                boolean(
                    "Indicates whether `font_size` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)",
                ),
            ),
            ("color", color("Color of the text")),
            ("text", string("Text")),
        ],
    )
}

fn model_primitive() -> Value {
    object(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        vec![
            ("pose", pose("Origin of model relative to reference frame")),
            (
                "scale",
                vector3("Scale factor to apply to the model along each axis"),
            ),
            (
                "color",
                color("Solid color to use for the whole model if `override_color` is true."),
            ),
            (
                "override_color",
                boolean(
                    "Whether to use the color specified in `color` instead of any materials embedded in the original model.",
                ),
            ),
            (
                "url",
                string("URL pointing to model file. One of `url` or `data` should be provided."),
            ),
            (
                "media_type",
                string(
                    "[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/MIME_types) of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of `url`. Overrides the inferred media type if `url` is provided.",
                ),
            ),
            (
                "data",
                json!({"type": "string", "contentEncoding": "base64", "description": "Embedded model. One of `url` or `data` should be provided. If `data` is provided, `media_type` must be set to indicate the type of the data."}),
            ),
        ],
    )
}

fn scene_entity() -> Value {
    object(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
        vec![
            ("timestamp", time("Timestamp of the entity")),
            ("frame_id", string("Frame of reference")),
            (
                "id",
                string(
                    "Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`.",
                ),
            ),
            (
                "lifetime",
                duration(
                    "Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted.",
                ),
            ),
            (
                "frame_locked",
                boolean(
                    "Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)",
                ),
            ),
            (
                "metadata",
                array(
                    key_value_pair(),
                    "Additional user-provided metadata associated with the entity. Keys must be unique.",
                ),
            ),
            ("arrows", array(arrow_primitive(), "Arrow primitives")),
            (
                "cubes",
                array(
                    sized_primitive(
                        "foxglove.CubePrimitive",
                        "A primitive representing a cube or rectangular prism",
                        "cube",
                    ),
                    "Cube primitives",
                ),
            ),
            (
                "spheres",
                array(
                    sized_primitive(
                        "foxglove.SpherePrimitive",
                        "A primitive representing a sphere or ellipsoid",
                        "sphere",
                    ),
                    "Sphere primitives",
                ),
            ),
            (
                "cylinders",
                array(cylinder_primitive(), "Cylinder primitives"),
            ),
            ("lines", array(line_primitive(), "Line primitives")),
            (
                "triangles",
                array(triangle_list_primitive(), "Triangle list primitives"),
            ),
            ("texts", array(text_primitive(), "Text primitives")),
            ("models", array(model_primitive(), "Model primitives")),
        ],
    )
}

/// `foxglove.SceneUpdate`: entities to add or replace, and deletions.
pub fn scene_update() -> Value {
    object(
        "foxglove.SceneUpdate",
        "An update to the entities displayed in a 3D scene",
        vec![
            (
                "deletions",
                array(
                    object(
                        "foxglove.SceneEntityDeletion",
                        "Command to remove previously published entities",
                        vec![
                            (
                                "timestamp",
                                time(
                                    "Timestamp of the deletion. Only matching entities earlier than this timestamp will be deleted.",
                                ),
                            ),
                            (
                                "type",
                                int_enum(
                                    "foxglove.SceneEntityDeletionType",
                                    "Type of deletion action to perform",
                                    &[("MATCHING_ID", 0), ("ALL", 1)],
                                ),
                            ),
                            (
                                "id",
                                string("Identifier which must match if `type` is `MATCHING_ID`."),
                            ),
                        ],
                    ),
                    "Scene entities to delete",
                ),
            ),
            (
                "entities",
                array(scene_entity(), "Scene entities to add or replace"),
            ),
        ],
    )
}

/// `foxglove.PosesInFrame`: an array of timestamped poses in one frame.
pub fn poses_in_frame() -> Value {
    object(
        "foxglove.PosesInFrame",
        "An array of timestamped poses for an object or reference frame in 3D space",
        vec![
            ("timestamp", time("Timestamp of pose")),
            (
                "frame_id",
                string("Frame of reference for pose position and orientation"),
            ),
            ("poses", array(pose("A pose"), "Poses in 3D space")),
        ],
    )
}

/// `foxglove.FrameTransform`: the pose of a child frame in its parent frame.
pub fn frame_transform() -> Value {
    object(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        vec![
            ("timestamp", time("Timestamp of transform")),
            ("parent_frame_id", string("Name of the parent frame")),
            ("child_frame_id", string("Name of the child frame")),
            (
                "translation",
                vector3("Translation component of the transform"),
            ),
            (
                "rotation",
                quaternion("Rotation component of the transform"),
            ),
        ],
    )
}

/// A log column's number: its unit in the description, `null` when not finite.
fn column(name: &str) -> Value {
    json!({
        "type": ["number", "null"],
        "description": format!("{name} [{}] (null when not finite)", column_unit(name)),
    })
}

/// The unit of a log column of [`mptrack_sim::sim::LOG_COLUMNS`].
pub fn column_unit(name: &str) -> &'static str {
    let base = name
        .trim_start_matches("est_")
        .trim_start_matches("nom_")
        .trim_start_matches("ref_");
    let base = ["_ff", "_fb", "_cmd"]
        .iter()
        .fold(base, |b, suffix| b.strip_suffix(suffix).unwrap_or(b));
    match base {
        "t" => "s",
        "s" | "y" | "e_lon" | "e_lat" => "m",
        "theta" | "delta" | "e_heading" => "rad",
        "v" | "e_speed" => "m/s",
        "alpha" => "m/s^2",
        _ => "?",
    }
}

/// A flat `mptrack.*` object of log columns (and extra fields), each required.
fn columns_object(
    title: &str,
    description: &str,
    names: &[&str],
    extra: Vec<(&str, Value)>,
) -> Value {
    let mut props: Vec<(&str, Value)> = names.iter().map(|n| (*n, column(n))).collect();
    props.extend(extra);
    object(title, description, props)
}

/// `mptrack.State`: `t` and the plant, filtered, nominal and reference states.
pub fn state(names: &[&str]) -> Value {
    columns_object(
        "mptrack.State",
        "The states of one feedback step, as the log.csv columns: plant (no prefix), filtered (est_), nominal (nom_) and reference (ref_), each s, y, theta, delta, v, alpha",
        names,
        vec![],
    )
}

/// `mptrack.Inputs`: `t`, the feedforward, feedback and applied inputs, and saturation.
pub fn inputs(names: &[&str]) -> Value {
    columns_object(
        "mptrack.Inputs",
        "The inputs of one feedback step, as the log.csv columns: feedforward (_ff), feedback (_fb) and applied, saturated (_cmd) steering delta [rad] and acceleration alpha [m/s^2]",
        names,
        vec![(
            "saturated",
            boolean("Whether u_ff + u_fb was clipped to the input limits"),
        )],
    )
}

/// `mptrack.Errors`: `t` and the plant's path-frame errors against the reference.
pub fn errors(names: &[&str]) -> Value {
    columns_object(
        "mptrack.Errors",
        "The plant's errors against the reference in the reference's path frame, as the log.csv columns",
        names,
        vec![],
    )
}

/// `mptrack.SolverStatus`: what the controller and the trajectory optimization did.
pub fn solver_status() -> Value {
    let or_null = |ty: &str, d: &str| json!({"type": [ty, "null"], "description": d});
    object(
        "mptrack.SolverStatus",
        "What the controller did in one feedback step, and the report of the trajectory optimization when a QP was solved in it",
        vec![
            ("t", column("t")),
            (
                "status",
                string(
                    "The step's status: tracking, solved, kept_nominal, reference_fallback, reference_too_short, optimizer_error, deadline_missed, injected_failure, reference_loaded, measurement_rejected, time_went_backwards",
                ),
            ),
            (
                "fallback",
                or_null(
                    "boolean",
                    "Whether the raw reference is tracked now, for the statuses that say so; null otherwise",
                ),
            ),
            (
                "short_by",
                or_null(
                    "number",
                    "reference_too_short: missing reference coverage [s]; null otherwise",
                ),
            ),
            (
                "qp_status",
                or_null(
                    "string",
                    "The QP's outcome when one was solved in this step (solved, max_iterations, infeasible, numerical_error); null otherwise",
                ),
            ),
            (
                "qp_iterations",
                json!({"type": ["integer", "null"], "minimum": 0, "description": "Solver iterations of the QP; null when none was solved"}),
            ),
            (
                "qp_objective",
                or_null(
                    "number",
                    "Objective 1/2 x'Px + q'x at the returned point; null when no QP was solved or it is not finite",
                ),
            ),
            (
                "solve_time_us",
                or_null(
                    "number",
                    "Build + solve time of the trajectory optimization [us] (wall clock); null when no QP was solved",
                ),
            ),
            (
                "reset",
                boolean("Whether the optimizer's initial state was reset to the measured state"),
            ),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every object in a schema requires exactly its properties and forbids others.
    fn check_objects(v: &Value, path: &str) {
        match v {
            Value::Object(m) => {
                if m.get("type") == Some(&json!("object")) {
                    let props = m["properties"].as_object().expect("properties");
                    let req: Vec<&str> = m["required"]
                        .as_array()
                        .expect("required")
                        .iter()
                        .map(|r| r.as_str().expect("a name"))
                        .collect();
                    let keys: Vec<&str> = props.keys().map(String::as_str).collect();
                    let mut sorted = req.clone();
                    sorted.sort_unstable();
                    assert_eq!(sorted, keys, "{path}");
                    assert_eq!(m["additionalProperties"], json!(false), "{path}");
                }
                for (k, c) in m {
                    check_objects(c, &format!("{path}.{k}"));
                }
            }
            Value::Array(a) => a.iter().for_each(|c| check_objects(c, path)),
            _ => {}
        }
    }

    #[test]
    fn objects_require_all_their_fields() {
        for (name, s) in [
            ("SceneUpdate", scene_update()),
            ("PosesInFrame", poses_in_frame()),
            ("FrameTransform", frame_transform()),
            ("SolverStatus", solver_status()),
        ] {
            check_objects(&s, name);
        }
    }

    #[test]
    fn every_log_column_has_a_unit() {
        for c in mptrack_sim::sim::LOG_COLUMNS {
            assert_ne!(column_unit(c), "?", "{c}");
        }
        assert_eq!(column_unit("nom_alpha"), "m/s^2");
        assert_eq!(column_unit("delta_cmd"), "rad");
        assert_eq!(column_unit("e_speed"), "m/s");
    }
}
