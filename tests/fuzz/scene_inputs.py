#!/usr/bin/env python3
"""Inputs for the scene_file fuzz target, derived from the scene's structs in src/render/scene.rs
(and the TF control point in src/render/tf.rs), so they follow the schema as it changes.

  scene_inputs.py dict         prints a libFuzzer dictionary (-dict=): keys, enumerated values,
                               TOML table headers, extreme numbers
  scene_inputs.py seeds DIR    writes one small scene per field and kind of value (null, bool,
                               numbers, strings, the field's enumerated names, arrays of 0-4,
                               tables, arrays of tables), each in JSON and in TOML

The seeds put every field in front of every kind of value at once, which the fuzzer otherwise
finds one at a time (serde has code of its own for each field type meeting each kind of value).
The target reads TOML when the first byte is odd, so JSON seeds start with a space and TOML
seeds with `#`. bench/fuzz_all.sh runs both at run time; nothing they write is committed.
"""
import json
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")

# Names the scene's enums and free-text fields accept (serde's lowercase renames, the mode
# registry, the TF presets and slice interpolations); unknown names must be refused too.
ENUMS = {
    "Mode": ["dvr", "tf2d", "iso", "clearview", "mip", "slice"],
    "Projection": ["perspective", "orthographic"],
    "SliceOrientation": ["axial", "coronal", "sagittal", "arbitrary"],
    "Layout": ["single", "four"],
    "ColourValues": ["display", "linear"],
    "Lod": ["auto"],
    "preset": ["ct-bone", "ct-skin", "mr", "default"],
    "interpolation": ["nearest", "linear"],
}

# (JSON text, TOML text) of each kind of value; None where TOML has no such value.
KINDS = [
    ("null", None),
    ("true", "true"),
    ("0", "0"),
    ("-1", "-1"),
    ("1.5", "1.5"),
    ("1e308", "1e308"),
    ("-0.0", "-0.0"),
    ("4294967296", "4294967296"),
    (None, "nan"),
    (None, "inf"),
    ('"x"', '"x"'),
    ("[]", "[]"),
    ("[1]", "[1]"),
    ("[1, 2]", "[1, 2]"),
    ("[0.5, 0.5, 0.5]", "[0.5, 0.5, 0.5]"),
    ("[1, 0, 0, 1]", "[1, 0, 0, 1]"),
    ('["a", "b", "c"]', '["a", "b", "c"]'),
    ("[[1, 2, 3]]", "[[1, 2, 3]]"),
    ("{}", "{}"),
    ("[{}]", "[{}]"),
]


def structs():
    """{struct name: [(field, type)]} for the scene's structs and ControlPoint."""
    out = {}
    for rel in ("src/render/scene.rs", "src/render/tf.rs"):
        text = open(os.path.join(ROOT, rel), encoding="utf-8").read()
        for m in re.finditer(r"^pub struct (\w+) \{\n(.*?)^\}", text, re.S | re.M):
            fields = re.findall(r"^    pub (\w+): (.+),$", m.group(2), re.M)
            if fields:
                out[m.group(1)] = fields
    if "Scene" not in out or "ControlPoint" not in out:
        sys.exit("scene_inputs.py: the Scene or ControlPoint struct was not found")
    return out


def table(all_structs, ty):
    """The struct a field of type `ty` holds (directly, optionally or as a Vec), else None."""
    inner = re.sub(r"^Option<(.*)>$", r"\1", ty)
    inner = re.sub(r"^Vec<(\w+)>$", r"\1", inner)
    return inner if inner in all_structs else None


def leaves(all_structs, name="Scene", path=()):
    """(path, field type) of every field reachable from `name`; a path step is (key, is_array)."""
    for field, ty in all_structs[name]:
        step = ((field, "Vec<" in ty),)
        yield path + step, ty
        sub = table(all_structs, ty)
        if sub:
            yield from leaves(all_structs, sub, path + step)


def values(field, ty):
    """(JSON, TOML) values to try for a field of type `ty`."""
    out = list(KINDS)
    for key, names in ENUMS.items():
        if key in ty or key == field:
            out += [(json.dumps(n), json.dumps(n)) for n in names]
    return out


def json_doc(path, value):
    """A JSON scene with `value` at `path` (arrays of tables hold one table)."""
    text = value
    for depth in range(len(path) - 1, -1, -1):
        text = "{%s: %s}" % (json.dumps(path[depth][0]), text)
        if depth > 0 and path[depth - 1][1]:
            text = "[%s]" % text
    return " " + text + "\n"


def toml_doc(path, value):
    """A TOML scene with `value` at `path`: a table header for the nesting, then the key."""
    tables, key = path[:-1], path[-1][0]
    if not tables:
        return "#\n%s = %s\n" % (key, value)
    name = ".".join(k for k, _ in tables)
    header = "[[%s]]" % name if tables[-1][1] else "[%s]" % name
    return "#\n%s\n%s = %s\n" % (header, key, value)


def dictionary(all_structs):
    keys = sorted({f for fields in all_structs.values() for f, _ in fields})
    out = []
    for k in keys:
        out += ['"\\"%s\\":"' % k, '"%s = "' % k]
    for names in ENUMS.values():
        out += ['"\\"%s\\""' % n for n in names]
    for path, ty in leaves(all_structs):
        if table(all_structs, ty):
            name = ".".join(k for k, _ in path)
            out.append('"[[%s]]"' % name if path[-1][1] else '"[%s]"' % name)
    out += ['"%s"' % v for v in ("true", "false", "null", "1e308", "-0.0", "nan", "inf", "4294967296")]
    return "\n".join(dict.fromkeys(out)) + "\n"


def main():
    all_structs = structs()
    if sys.argv[1:] == ["dict"]:
        sys.stdout.write(dictionary(all_structs))
    elif len(sys.argv) == 3 and sys.argv[1] == "seeds":
        os.makedirs(sys.argv[2], exist_ok=True)
        n = 0
        for path, ty in leaves(all_structs):
            name = "_".join(k for k, _ in path)
            for i, (j, t) in enumerate(values(path[-1][0], ty)):
                for ext, doc in (("json", j and json_doc(path, j)), ("toml", t and toml_doc(path, t))):
                    if doc:
                        with open(os.path.join(sys.argv[2], "seed_%s_%02d.%s" % (name, i, ext)), "w") as f:
                            f.write(doc)
                        n += 1
        print("scene_inputs.py: %d seeds in %s" % (n, sys.argv[2]), file=sys.stderr)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
