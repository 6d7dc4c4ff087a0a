//! The JSON Schemas (2020-12) of a dataset's messages, generated from its layout so that every
//! array's length and the meaning of each number travel inside the file.

use serde_json::{json, Value};

use crate::{Layout, POSE_CONVENTION};

const DRAFT: &str = "https://json-schema.org/draft/2020-12/schema";

fn array(titles: &[impl AsRef<str>], description: &str) -> Value {
    let items: Vec<Value> = titles
        .iter()
        .map(|t| json!({"title": t.as_ref(), "type": "number"}))
        .collect();
    json!({
        "type": "array",
        "description": description,
        "prefixItems": items,
        "items": false,
        "minItems": titles.len(),
        "maxItems": titles.len(),
    })
}

fn named(names: &[String], value: &Value, description: &str) -> Value {
    let properties: serde_json::Map<String, Value> =
        names.iter().map(|n| (n.clone(), value.clone())).collect();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": names,
        "additionalProperties": false,
    })
}

/// The schema `pst.Step` of `/pst/step` messages.
pub(crate) fn step(layout: &Layout) -> Vec<u8> {
    let (pose, point) = (layout.pose.fields(), layout.pose.point_fields());
    let schema = json!({
        "$schema": DRAFT,
        "title": "pst.Step",
        "description": format!("One env step of a structured world-frame episode. {POSE_CONVENTION}"),
        "type": "object",
        "properties": {
            "episode": {"type": "integer", "minimum": 0, "description": "episode index in the dataset"},
            "step": {"type": "integer", "minimum": 0, "description": "step index in the episode"},
            "ee": array(pose, "end-effector pose, world frame"),
            "entities": named(&layout.entities, &array(pose, "pose"), "entity poses, world frame"),
            "targets": named(&layout.targets, &array(point, "point"), "fixed task points, world frame"),
            "extras": named(&layout.extras, &json!({"type": "number"}), "scalars no transform touches"),
            "action": array(&layout.actions, "world-frame action taken at this step"),
            "reward": {"type": "number", "description": "reward after this step"},
        },
        "required": ["episode", "step", "ee", "entities", "targets", "extras", "action", "reward"],
        "additionalProperties": false,
    });
    serde_json::to_vec(&schema).expect("a schema serialises")
}

/// The schema `pst.Episode` of `/pst/episode` messages.
pub(crate) fn episode(layout: &Layout) -> Vec<u8> {
    let schema = json!({
        "$schema": DRAFT,
        "title": "pst.Episode",
        "description": "Summary of one episode, logged after its last step.",
        "type": "object",
        "properties": {
            "episode": {"type": "integer", "minimum": 0},
            "length": {"type": "integer", "minimum": 1, "description": "number of steps"},
            "init": array(&layout.init, "initial object pose the episode was reset to"),
            "success": {"type": "boolean"},
            "meta": {"type": "object", "description": "free-form per-episode facts"},
        },
        "required": ["episode", "length", "init", "success", "meta"],
        "additionalProperties": false,
    });
    serde_json::to_vec(&schema).expect("a schema serialises")
}
