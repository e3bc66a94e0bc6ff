#!/usr/bin/env python3
"""Inputs for the scene_file fuzz target, derived from the scene's types in src/render/scene.rs
and src/render/tf.rs (structs with `pub` fields, and the internally tagged TF widget enum), so
they follow the schema as it changes.

  scene_inputs.py dict         prints a libFuzzer dictionary (-dict=): keys, enumerated values,
                               TOML table headers, extreme numbers
  scene_inputs.py seeds DIR    writes small scenes, each in JSON and in TOML: every field with
                               every kind of value (null, bool, numbers, strings, the field's
                               enumerated names, arrays, tables); every table complete and valid,
                               and in JSON also as a sequence; fixed-size arrays of each kind of
                               element and one too long; one scene with every field set

The seeds put every field in front of every kind of value at once, which the fuzzer otherwise
finds one at a time (serde has code of its own for each field type meeting each kind of value).
The target reads TOML when the first byte is odd, so JSON seeds start with a space and TOML
seeds with `#`. bench/fuzz_all.sh runs both at run time; nothing they write is committed.
"""
import json
import math
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
SOURCES = ("src/render/scene.rs", "src/render/tf.rs")

# Names the scene's string fields accept that are not enums of their own (Lod's `auto`, the TF
# presets and slice interpolations are matched as strings), by type or field name; the enums'
# names are read from the sources (`enums`).
STRINGS = {
    "Lod": ["auto"],
    "preset": ["ct-bone", "ct-skin", "mr", "default"],
    "interpolation": ["nearest", "linear"],
}


def enums():
    """{enum name: accepted names}: the lowercase-renamed unit enums of the sources, and Mode
    from the mode registry (src/render/modes.rs) plus `slice`."""
    out = dict(STRINGS)
    for rel in SOURCES:
        text = open(os.path.join(ROOT, rel), encoding="utf-8").read()
        pat = r'#\[serde\(rename_all = "lowercase"\)\]\npub enum (\w+) \{\n(.*?)^\}'
        for m in re.finditer(pat, text, re.S | re.M):
            names = [v.lower() for v in re.findall(r"^    (\w+),$", m.group(2), re.M)]
            if names:
                out[m.group(1)] = names
    modes = open(os.path.join(ROOT, "src/render/modes.rs"), encoding="utf-8").read()
    out["Mode"] = re.findall(r"^            (\w+) => \w+\(\w+\),$", modes, re.M) + ["slice"]
    if len(out["Mode"]) < 2 or "Projection" not in out:
        sys.exit("scene_inputs.py: the modes or the scene's enums were not found")
    return out


ENUMS = enums()

# Each kind of value, as the value of any field.
KINDS = [None, True, 0, -1, 1.5, 1e308, -0.0, 4294967296, math.nan, math.inf, "x", [], [1],
         [1, 2], [0.5, 0.5, 0.5], [1, 0, 0, 1], ["a", "b", "c"], [[1, 2, 3]], {}, [{}]]
# Each kind of element, for the elements of a fixed-size array.
ELEMENTS = [None, True, -1, 1e308, math.nan, "x", [], {}]


def schema():
    """{type name: [(tag, fields)]}: a struct has one variant with no tag; an internally tagged
    enum one per struct variant, tagged (key, lowercase name). fields: [(name, Rust type)]."""
    out = {}
    for rel in SOURCES:
        text = open(os.path.join(ROOT, rel), encoding="utf-8").read()
        for m in re.finditer(r"^pub struct (\w+) \{\n(.*?)^\}", text, re.S | re.M):
            fields = re.findall(r"^    pub (\w+): (.+),$", m.group(2), re.M)
            if fields:
                out[m.group(1)] = [(None, fields)]
        pat = r'#\[serde\(tag = "(\w+)", rename_all = "lowercase"\)\]\npub enum (\w+) \{\n(.*?)^\}'
        for m in re.finditer(pat, text, re.S | re.M):
            variants = re.findall(r"^    (\w+) \{\n(.*?)^    \},", m.group(3), re.S | re.M)
            out[m.group(2)] = [((m.group(1), v.lower()), re.findall(r"^        (\w+): (.+),$", body, re.M))
                               for v, body in variants]
    if "Scene" not in out or "ControlPoint" not in out or "Widget" not in out:
        sys.exit("scene_inputs.py: Scene, ControlPoint or Widget not found in " + ", ".join(SOURCES))
    return out


def table(types, ty):
    """The struct or tagged enum a field of type `ty` holds (directly, as an Option or a Vec)."""
    inner = re.sub(r"^Option<(.*)>$", r"\1", ty)
    inner = re.sub(r"^Vec<(\w+)>$", r"\1", inner)
    return inner if inner in types else None


def leaves(types, name="Scene", path=()):
    """(path, type) of every field reachable from `name`. A path step is (key, is_vec, tag):
    tag is the (key, value) the object holding the next step carries, or None."""
    for tag, fields in types[name]:
        for field, ty in fields:
            here = path[:-1] + ((path[-1][0], path[-1][1], tag),) if path else path
            step = (field, "Vec<" in ty, None)
            yield here + (step,), ty
            sub = table(types, ty)
            if sub:
                yield from leaves(types, sub, here + (step,))


def accepted_names(field, ty):
    """The enumerated names a field of type `ty` accepts (by its type or its name)."""
    return [n for key, names in ENUMS.items() if key in ty or key == field for n in names]


def has_null(v):
    """Whether a value holds a null anywhere (TOML has none)."""
    if isinstance(v, dict):
        return any(has_null(x) for x in v.values())
    if isinstance(v, list):
        return any(has_null(x) for x in v)
    return v is None


def valid(types, field, ty):
    """A value the field accepts."""
    inner = re.sub(r"^Option<(.*)>$", r"\1", ty)
    sub = table(types, ty)
    if sub:
        tag, fields = types[sub][0]
        obj = dict([tag] if tag else [])
        obj.update((f, valid(types, f, t)) for f, t in fields)
        return [obj] if "Vec<" in ty else obj
    names = accepted_names(field, ty)
    if names:
        return names[0]
    fixed = re.match(r"^\[(\w+); (\d+)\]$", inner)
    if fixed:
        return [valid(types, field, fixed.group(1))] * int(fixed.group(2))
    return {"bool": True, "f64": 0.5, "u32": 2, "u64": 64, "usize": 1}.get(inner, "x")


def nest(path, value):
    """The document with `value` at `path`."""
    for depth in range(len(path) - 1, -1, -1):
        obj = {}
        if depth > 0 and path[depth - 1][2]:
            obj[path[depth - 1][2][0]] = path[depth - 1][2][1]
        obj[path[depth][0]] = value
        value = [obj] if depth > 0 and path[depth - 1][1] else obj
    return value


def to_json(doc):
    return " " + json.dumps(doc) + "\n"


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (int, float, str)):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join("%s = %s" % (k, toml_value(x)) for k, x in v.items()) + "}"


def to_toml(doc):
    """TOML with inline tables, or None where it holds a null (TOML has none)."""
    if has_null(doc):
        return None
    return "#\n" + "".join("%s = %s\n" % (k, toml_value(v)) for k, v in doc.items())


def to_toml_headers(path, value):
    """TOML with a table header for the nesting, then the key; None as for to_toml."""
    if len(path) == 1 or has_null(value):
        return None
    *tables, last = path
    name = ".".join(k for k, _, _ in tables)
    lines = ["#", "[[%s]]" % name if tables[-1][1] else "[%s]" % name]
    if tables[-1][2]:
        lines.append("%s = %s" % (tables[-1][2][0], json.dumps(tables[-1][2][1])))
    return "\n".join(lines + ["%s = %s" % (last[0], toml_value(value))]) + "\n"


def seeds(types):
    """(name, text) of every seed."""
    for path, ty in leaves(types):
        name = "_".join(k + ("_" + tag[1] if tag else "") for k, _, tag in path)
        field = path[-1][0]
        tried = KINDS + accepted_names(field, ty)
        for i, v in enumerate(tried):
            yield "%s_%02d.json" % (name, i), to_json(nest(path, v))
            yield "%s_%02d.toml" % (name, i), to_toml(nest(path, v))
            yield "%s_%02d_h.toml" % (name, i), to_toml_headers(path, v)
        good = valid(types, field, ty)
        yield name + "_valid.json", to_json(nest(path, good))
        yield name + "_valid.toml", to_toml(nest(path, good))
        yield name + "_valid_h.toml", to_toml_headers(path, good)
        if isinstance(good, dict):
            yield name + "_seq.json", to_json(nest(path, list(good.values())))
        if isinstance(good, list) and good and not isinstance(good[0], dict):
            for i, e in enumerate(ELEMENTS):
                yield "%s_elem%02d.json" % (name, i), to_json(nest(path, [e] * len(good)))
                yield "%s_elem%02d.toml" % (name, i), to_toml(nest(path, [e] * len(good)))
            yield name + "_long.json", to_json(nest(path, good + good[:1]))
    full = valid(types, "", "Scene")
    yield "full.json", to_json(full)
    yield "full.toml", to_toml(full)


def dictionary(types):
    out = []
    for variants in types.values():
        for tag, fields in variants:
            if tag:
                out += ['"\\"%s\\":"' % tag[0], '"%s = "' % tag[0], '"\\"%s\\""' % tag[1]]
            for f, _ in fields:
                out += ['"\\"%s\\":"' % f, '"%s = "' % f]
    for names in ENUMS.values():
        out += ['"\\"%s\\""' % n for n in names]
    for path, ty in leaves(types):
        if table(types, ty):
            name = ".".join(k for k, _, _ in path)
            out.append('"[[%s]]"' % name if path[-1][1] else '"[%s]"' % name)
    out += ['"%s"' % v for v in ("true", "false", "null", "1e308", "-0.0", "nan", "inf", "4294967296")]
    return "\n".join(dict.fromkeys(out)) + "\n"


def main():
    types = schema()
    if sys.argv[1:] == ["dict"]:
        sys.stdout.write(dictionary(types))
    elif len(sys.argv) == 3 and sys.argv[1] == "seeds":
        os.makedirs(sys.argv[2], exist_ok=True)
        n = 0
        for name, text in seeds(types):
            if text is not None:
                with open(os.path.join(sys.argv[2], "seed_" + name), "w", encoding="utf-8") as f:
                    f.write(text)
                n += 1
        print("scene_inputs.py: %d seeds in %s" % (n, sys.argv[2]), file=sys.stderr)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
