"""The JSON Schema of scene files (docs/scene.schema.json is generated from it: ``inertia schema``), and its
verdict on a scene as SceneErrors."""
from __future__ import annotations

import json
import re

import jsonschema

from .colliders import DETECTIONS
from .errors import SceneError
from .forces.gravity import GRAVITY_METHODS, TREE_FROM
from .forces.repulsion import LAWS
from .forces.springs import DAMPING_MODELS
from .keyframes import INTERPOLATIONS
from .solve import SOLVE_SCHEMA

NUM = {"type": "number"}
POS = {"type": "number", "exclusiveMinimum": 0}
NONNEG = {"type": "number", "minimum": 0}
VEC = {"type": "array", "items": NUM, "minItems": 2, "maxItems": 3, "description": "a 2-D or 3-D vector"}
VECS = {"type": "array", "items": VEC, "minItems": 1}
KEYFRAMES = {"type": "array", "minItems": 1, "description": "rows [t, x, y(, z)], times increasing",
             "items": {"type": "array", "items": NUM, "minItems": 3, "maxItems": 4}}
NAME = {"type": "string", "pattern": r"^(?!\.\.?$)[^/\x00-\x1f\x7f]+$",
        "description": "a name: not empty, no '/' or control characters, not '.' or '..' (it names an HDF5 "
                       "dataset and the default output folder)"}
GROUP = {"type": "string", "description": "name of a particle group (default: every particle)"}
REF = {"description": "[group, index], or a group name for all of its particles",
       "oneOf": [{"type": "string"},
                 {"type": "array", "prefixItems": [{"type": "string"}, {"type": "integer", "minimum": 0}],
                  "minItems": 2, "maxItems": 2}]}
PAIR = {"type": "array", "description": "[group_a, index_a, group_b, index_b]",
        "prefixItems": [{"type": "string"}, {"type": "integer", "minimum": 0},
                        {"type": "string"}, {"type": "integer", "minimum": 0}], "minItems": 4, "maxItems": 4}
NUM_OR_LIST = {"oneOf": [NONNEG, {"type": "array", "items": NONNEG, "minItems": 1}]}
DAMPING_MODEL = {"enum": list(DAMPING_MODELS),
                 "description": "along: -D ((v - v0) . u)/L u; simple: -D (v - v0)"}
DAMPING_RATIO = {"description": "instead of damping: 1 = critical for each spring alone (its K, L and end "
                                "masses), in either damping model"}
INDEX_LIST = {"type": "array", "items": {"type": "integer", "minimum": 0}}
INDEX = {"type": "integer", "minimum": 0}
#: a pin held at a point of its own instead of the particle's initial position (what a click in inertia live
#: writes): the body's springs take their rest lengths from its layout, then the particle starts at ``at``
PIN_AT = {"type": "object", "properties": {"index": {**INDEX, "description": "a flat index into the body"},
                                           "at": {**VEC, "description": "where it is held, m"}},
          "required": ["index", "at"], "additionalProperties": False}


def _obj(properties: dict, required=()) -> dict:
    return {"type": "object", "properties": properties, "required": list(required),
            "additionalProperties": False}


FORCE_PARAMS = {
    "gravity": _obj({"g": VEC, "group": GROUP}),
    "point_gravity": _obj({"center": VEC, "GM": POS, "softening": NONNEG, "group": GROUP}, ["center", "GM"]),
    "mutual_gravity": _obj({"G": POS, "softening": NONNEG, "group": GROUP,
                            "method": {"enum": list(GRAVITY_METHODS),
                                       "description": "direct: every pair; tree: Barnes-Hut octree (treated "
                                                      "explicitly by implicit methods); auto (default): the tree "
                                                      f"from {TREE_FROM} particles on"},
                            "theta": {"type": "number", "exclusiveMinimum": 0, "maximum": 1,
                                      "description": "the tree's opening angle (default 0.5): smaller is more "
                                                     "accurate and slower"}}),
    "drag": _obj({"D": NONNEG, "wind": {"oneOf": [VEC, KEYFRAMES]}, "cross_section": NUM_OR_LIST,
                  "mass_proportional": {"type": "boolean"}, "group": GROUP}, ["D"]),
    "aerodynamic": _obj({
        "normal_drag": {**NONNEG, "description": "C_n, N s/m^3: drag per area per speed along the normal"},
        "tangent_drag": {**NONNEG, "description": "C_t, N s/m^3: drag per area per speed in the plane (default 0)"},
        "wind": {"oneOf": [VEC, KEYFRAMES]},
        "group": {"type": "string", "description": "a grid's group (3-D: its faces) or a chain's (2-D: its "
                                                  "segments); indices of triangles / segments are local to it"},
        "triangles": {"type": "array", "minItems": 1, "description": "3-D: explicit triangles [a, b, c]",
                      "items": {**INDEX_LIST, "minItems": 3, "maxItems": 3}},
        "segments": {"type": "array", "minItems": 1, "description": "2-D: explicit segments [a, b]",
                     "items": {**INDEX_LIST, "minItems": 2, "maxItems": 2}}}, ["normal_drag"]),
    "springs": _obj({"pairs": {"type": "array", "items": PAIR, "minItems": 1}, "K": NUM_OR_LIST,
                     "rest_length": {"oneOf": [{"const": "initial"}, NUM_OR_LIST]},
                     "damping": NUM_OR_LIST, "damping_ratio": {**NUM_OR_LIST, **DAMPING_RATIO},
                     "damping_model": DAMPING_MODEL}, ["pairs", "K"]),
    "anchor": _obj({"particles": {"type": "array", "items": REF, "minItems": 1}, "K": NUM_OR_LIST,
                    "target": {"oneOf": [VEC, VECS]}, "keyframes": KEYFRAMES,
                    "interpolation": {"enum": list(INTERPOLATIONS),
                                      "description": "of keyframes: linear (default), or step (each key's "
                                                     "point holds from just after its time to the next key's)"},
                    "between": {"type": "array", "items": NUM, "minItems": 2, "maxItems": 2,
                                "description": "[t_on, t_off], s: the springs act for t_on < t <= t_off "
                                               "(default: always)"},
                    "rest_length": {"oneOf": [{"const": "initial"}, NUM_OR_LIST]},
                    "damping": NUM_OR_LIST, "damping_ratio": {**NUM_OR_LIST, **DAMPING_RATIO},
                    "damping_model": DAMPING_MODEL}, ["particles", "K"]),
    "repulsion": _obj({"collider": {"type": "integer", "minimum": 0,
                                    "description": "index into [[colliders]] (its normal and distance)"},
                       "law": {"enum": list(LAWS),
                               "description": "penalty: -K y (y < 0); linear: -K (y - y0) - D v_N; "
                                              "inverse: K (1/y - 1/y0) - D v_N (y < y0; its tangent below "
                                              "y0/100)"},
                       "K": NONNEG, "D": NONNEG, "extent": NONNEG, "group": GROUP}, ["collider", "K"]),
    "python": _obj({"class": {"type": "string", "pattern": r"^[\w.]+:\w+$",
                              "description": "module:Class of a Force subclass (module found beside the scene)"},
                    "params": {"type": "object"}}, ["class"]),
}


MATERIAL = {
    "restitution": {"type": "number", "minimum": 0, "maximum": 1,
                    "description": "eps: v_N after = -eps v_N (0 inelastic, 1 elastic)"},
    "friction": {**NONNEG, "description": "Coulomb mu (kinetic)"},
    "friction_static": {**NONNEG, "description": "mu_static >= friction (default: friction)"},
    "thickness": {**NONNEG, "description": "particles are kept this far outside the surface (m)"},
    "detection": {"enum": list(DETECTIONS),
                  "description": "continuous (default): time of impact along the path; interference: the "
                                 "end-of-step test; none: only for repulsion forces"},
    "velocity": {**VEC, "description": "constant translation velocity (m/s)"},
    "angular_velocity": {"oneOf": [NUM, {**VEC, "minItems": 3}],
                         "description": "rad/s about the collider's centre (a number in 2-D)"},
    "keyframes": {**KEYFRAMES, "description": "rows [t, dx, dy(, dz)]: the collider's translation over time"},
    "name": {"type": "string"},
}
ROTATION = {"oneOf": [NUM, {**VEC, "minItems": 3}],
            "description": "axis-angle vector in radians (3-D) or an angle (2-D)"}
PLANE = {"point": VEC, "normal": VEC}
SPHERE = ({"center": VEC, "radius": POS}, ["center", "radius"])
COLLIDER_PARAMS = {
    "plane": _obj({**PLANE, **MATERIAL}),
    "ground": _obj({**PLANE, **MATERIAL}),
    "line": _obj({**PLANE, **MATERIAL}),
    "sphere": _obj({**SPHERE[0], **MATERIAL}, SPHERE[1]),
    "circle": _obj({**SPHERE[0], **MATERIAL}, SPHERE[1]),
    "box": _obj({"center": VEC, "half_extents": {"type": "array", "items": POS, "minItems": 2, "maxItems": 3},
                 "rotation": ROTATION, **MATERIAL}, ["center", "half_extents"]),
    "capsule": _obj({"a": VEC, "b": VEC, "radius": POS, **MATERIAL}, ["a", "b", "radius"]),
    "mesh": _obj({"path": {"type": "string", "description": "OBJ / PLY / STL file, relative to the scene"},
                  "scale": {"oneOf": [POS, {"type": "array", "items": POS, "minItems": 3, "maxItems": 3}]},
                  "position": VEC, "rotation": ROTATION, **MATERIAL}, ["path"]),
}


def _typed_item(table: dict) -> dict:
    branches = []
    for name, params in table.items():
        then = dict(params)
        then["properties"] = {"type": {"const": name}, **params["properties"]}
        branches.append({"if": {"properties": {"type": {"const": name}}, "required": ["type"]}, "then": then})
    return {"type": "object", "required": ["type"],
            "properties": {"type": {"enum": list(table)}}, "allOf": branches}


SCENE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "inertia scene",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "dim": {"enum": [2, 3], "description": "dimension (default 3)"},
        "name": NAME,
        "description": {"type": "string"},
        "run": _obj({
            "integrator": {"oneOf": [{"type": "string"},
                                     {"type": "object", "required": ["name"],
                                      "properties": {"name": {"type": "string"}}}]},
            "dt": {"oneOf": [POS, {"const": "auto"}]}, "duration": POS, "fps": POS,
            **SOLVE_SCHEMA,
            "safety": {"type": "number", "exclusiveMinimum": 0, "maximum": 1,
                       "description": "fraction of the stability limit that dt = \"auto\" takes (default 0.5)"},
        }),
        "particles": {"type": "array", "items": _obj({
            "name": NAME, "x": VECS, "v": VECS,
            "mass": {"oneOf": [POS, {"type": "array", "items": POS, "minItems": 1}]},
            "pinned": {"type": "array", "items": {"oneOf": [INDEX, PIN_AT]}}}, ["name", "x"])},
        "grid": {"type": "array", "items": _obj({
            "name": NAME, "origin": VEC,
            "size": {"oneOf": [POS, {"type": "array", "items": POS, "minItems": 2, "maxItems": 2}]},
            "resolution": {"oneOf": [{"type": "integer", "minimum": 2},
                                     {"type": "array", "items": {"type": "integer", "minimum": 2},
                                      "minItems": 2, "maxItems": 2}]},
            "plane": {"enum": ["xz", "xy", "yz"]}, "mass": POS,
            "stiffness": _obj({"structural": NONNEG, "shear": NONNEG, "bending": NONNEG}),
            "damping": NONNEG, "damping_ratio": {**NONNEG, **DAMPING_RATIO}, "damping_model": DAMPING_MODEL,
            "pinned": {"type": "array", "items": {"oneOf": [INDEX, {"type": "array", "items": {"type": "integer"},
                                                                     "minItems": 2, "maxItems": 2}, PIN_AT]}},
        }, ["name", "origin", "size", "resolution"])},
        "chain": {"type": "array", "items": _obj({
            "name": NAME, "start": VEC, "end": VEC, "count": {"type": "integer", "minimum": 2},
            "mass": POS, "stiffness": NONNEG, "bending": NONNEG, "damping": NONNEG,
            "damping_ratio": {**NONNEG, **DAMPING_RATIO}, "damping_model": DAMPING_MODEL,
            "pinned": {"type": "array", "items": {"oneOf": [INDEX, PIN_AT]}}}, ["name", "start", "end", "count"])},
        "cloud": {"type": "array", "items": _obj({
            "name": NAME, "count": {"type": "integer", "minimum": 1},
            "box": _obj({"min": VEC, "max": VEC}, ["min", "max"]),
            "ball": _obj({"center": VEC, "radius": POS}, ["center", "radius"]),
            "mass": POS, "seed": {"type": "integer"}, "velocity": VEC}, ["name", "count"])},
        "forces": {"type": "array", "items": _typed_item(FORCE_PARAMS)},
        "colliders": {"type": "array", "items": _typed_item(COLLIDER_PARAMS)},
    },
}


def key_path(path) -> str:
    """The key path of a tuple of keys and indices: ("forces", 2, "K") -> ``forces[2].K``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


# "integer" means a TOML integer: 2.0 is a float, and true is not 1
_Validator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda _, z: isinstance(z, int) and not isinstance(z, bool)))


def schema_errors(data: dict) -> list[tuple[tuple, SceneError]]:
    """Every mistake the schema finds, one per key path: (path, SceneError). Where one mistake gives several
    schema errors at the same key, the deepest, not a oneOf, is kept."""
    validator = _Validator(SCENE_SCHEMA)
    best: dict[tuple, tuple] = {}
    for err in validator.iter_errors(data):
        for path, error in _scene_errors(err):
            rank = (-len(err.absolute_path), err.validator == "oneOf")
            if path not in best or rank < best[path][0]:
                best[path] = (rank, error)
    return [(path, error) for path, (_, error) in best.items()]


def _scene_errors(err) -> list[tuple[tuple, SceneError]]:
    """The mistakes of one jsonschema error, each as (key path, SceneError): one per unknown key."""
    path = tuple(err.absolute_path)
    if err.validator == "additionalProperties":
        known = sorted(err.schema.get("properties", {}))
        return [(path + (extra,), SceneError(f"unknown key; known keys here: {', '.join(known)}",
                                             key=key_path(path + (extra,))))
                for extra in sorted(set(err.instance) - set(known))]
    if err.validator == "required":
        key = path + tuple(re.findall(r"'([^']+)' is a required property", err.message)[:1])
        return [(key, SceneError("required key is missing", key=key_path(key)))]
    if err.validator == "enum":
        message = (f"must be one of {', '.join(map(json.dumps, err.validator_value))}, got "
                   f"{json.dumps(err.instance)}")
    elif err.validator in ("exclusiveMinimum", "minimum", "maximum"):
        op = {"exclusiveMinimum": ">", "minimum": ">=", "maximum": "<="}[err.validator]
        message = f"must be {op} {err.validator_value}, got {err.instance!r}"
    elif err.validator == "type":
        message = f"must be of type {err.validator_value}, got {json.dumps(err.instance)[:60]}"
    elif err.validator == "pattern":
        rule = err.schema.get("description", f"must match {err.validator_value}")
        message = f"got {json.dumps(err.instance)[:60]}; {rule}"
    elif err.validator == "oneOf":
        message = (f"got {json.dumps(err.instance)[:60]}; expected "
                   + " or ".join(_expected(b) for b in err.validator_value))
    else:
        message = err.message
    return [(path, SceneError(message, key=key_path(path)))]


def _expected(schema: dict) -> str:
    """A short phrase for what a schema branch accepts ("a number >= 0", "an array", ...)."""
    if "const" in schema:
        return json.dumps(schema["const"])
    kind = schema.get("type", "value")
    phrase = {"array": "an array", "integer": "an integer", "object": "a table"}.get(kind, f"a {kind}")
    if "minimum" in schema:
        phrase += f" >= {schema['minimum']}"
    if "exclusiveMinimum" in schema:
        phrase += f" > {schema['exclusiveMinimum']}"
    return phrase
